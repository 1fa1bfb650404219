"""Run a policy for one episode and record what happened."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.policy import Policy


@dataclass
class Rollout:
    """One recorded episode: one row per step, taken at the end of the step.

    Attributes:
        t: time [s], shape ``(T,)``.
        obs: observations after each step, ``(T, 9)`` (layout of ``ConstrainedArm-v0``).
        u: applied torques [N m] (after clipping), ``(T, 2)``.
        reward: rewards, ``(T,)``.
        tracking_error: ``q1 - q1d`` [rad]; force_error: ``lambda - lambda_d`` [N/m].
        normal_force, normal_force_d: actual and desired normal force [N].
        constraint_residual: ``psi(q)`` [m^2].
        signals: the policy's internal signals per step (``policy.signals``), ``(T, ...)`` each.
        terminated, truncated: how the episode ended; termination: ``info["termination"]``.
        policy_seconds: wall time spent inside the policy calls [s].
        obs0: the observation at reset.
    """

    t: np.ndarray
    obs: np.ndarray
    u: np.ndarray
    reward: np.ndarray
    tracking_error: np.ndarray
    force_error: np.ndarray
    normal_force: np.ndarray
    normal_force_d: np.ndarray
    constraint_residual: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    terminated: bool = False
    truncated: bool = False
    termination: str | None = None
    policy_seconds: float = 0.0
    obs0: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.t)

    @property
    def compute_us_per_step(self) -> float:
        """Mean wall time of one policy call [microseconds]."""
        return 1e6 * self.policy_seconds / max(self.steps, 1)


_INFO_KEYS = ("tracking_error", "force_error", "normal_force", "normal_force_d", "constraint_residual")


def run_episode(env, policy: Policy, *, seed: int | None = None, options: dict | None = None,
                max_steps: int | None = None) -> Rollout:
    """Run ``policy`` on ``env`` for one episode (or ``max_steps``) and return the :class:`Rollout`.

    ``policy`` is any callable from observation to action; its ``reset()`` is called first if
    it has one, and its ``signals`` dict (if any) is recorded after every call.
    """
    obs, _ = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    obs0 = np.array(obs, dtype=float)
    rows: dict[str, list] = {k: [] for k in ("t", "obs", "u", "reward", *_INFO_KEYS)}
    signals: dict[str, list] = {}
    spent = 0.0
    terminated = truncated = False
    info: dict = {}
    k = 0
    while not (terminated or truncated) and (max_steps is None or k < max_steps):
        t0 = time.perf_counter()
        action = policy(obs)
        spent += time.perf_counter() - t0
        for name, value in (getattr(policy, "signals", None) or {}).items():
            signals.setdefault(name, []).append(np.array(value, dtype=float))
        obs, reward, terminated, truncated, info = env.step(action)
        rows["t"].append(info["t"])
        rows["obs"].append(obs)
        rows["u"].append(np.array(info["torque"], dtype=float))
        rows["reward"].append(reward)
        for key in _INFO_KEYS:
            rows[key].append(info[key])
        k += 1
    arrays = {key: np.asarray(v, dtype=float) for key, v in rows.items()}
    return Rollout(
        **arrays,
        signals={k: np.asarray(v) for k, v in signals.items()},
        terminated=bool(terminated),
        truncated=bool(truncated),
        termination=info.get("termination"),
        policy_seconds=spent,
        obs0=obs0,
    )
