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
        obs: observations after each step, ``(T, 9)`` (layout of ``ConstrainedArm-v1``; ``(T, 14)``
            on the three-link arm).
        u: applied torques [N m] (after clipping), ``(T, 2)`` (``(T, n)`` for ``n`` joints).
        reward: rewards, ``(T,)``.
        tracking_error: ``q1 - q1d`` [rad] (with several free joints, the norm of their errors); force_error: ``lambda - lambda_d`` [N/m].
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


def _append(rows: dict[str, list], obs, reward, info: dict) -> None:
    """Record one step (of one env, or of a batch: then each entry has the batch's rows)."""
    rows["t"].append(info["t"])
    rows["obs"].append(obs)
    rows["u"].append(np.array(info["torque"], dtype=float))
    rows["reward"].append(reward)
    for key in _INFO_KEYS:
        rows[key].append(info[key])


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
        _append(rows, obs, reward, info)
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


class _Group:
    """One policy acting on a consecutive block of arms: one batched policy for the block, or
    one policy per arm where the policy does not take batches (``policy.batched`` false)."""

    def __init__(self, make_policy, lo: int, hi: int):
        first = make_policy()
        self.block = slice(lo, hi)
        self.batched = bool(getattr(first, "batched", False))
        self.policies = [first] if self.batched else [first] + [make_policy() for _ in range(hi - lo - 1)]
        self.seconds = 0.0
        for p in self.policies:
            if hasattr(p, "reset"):
                p.reset()

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, dict]:
        t0 = time.perf_counter()
        if self.batched:
            p = self.policies[0]
            action = np.asarray(p(obs), dtype=float)
            signals = dict(getattr(p, "signals", None) or {})
        else:
            action = np.stack([np.asarray(p(o), dtype=float) for p, o in zip(self.policies, obs)])
            names = getattr(self.policies[0], "signals", None) or {}
            signals = {k: np.stack([np.asarray(p.signals[k], dtype=float) for p in self.policies]) for k in names}
        self.seconds += time.perf_counter() - t0
        return action, signals


def run_batched_episodes(venv, policies, seeds, *, keep_signals: bool = True) -> list[Rollout]:
    """Episodes on a batched env (``ConstrainedArmVectorEnv``), one per arm, all at once, and one
    :class:`Rollout` per arm, equal to what :func:`run_episode` records for that arm's scenario
    and seed on the single env (to rounding).

    Args:
        venv: the batched env; arm ``i`` is reset with ``seeds[i]``.
        policies: ``make_policy`` (a callable building one policy: it acts on every arm) or a
            list of ``(make_policy, n_arms)`` acting on consecutive blocks of arms. A policy
            that takes ``(N, 9)`` batches (``policy.batched`` is true: the scripted baselines
            and the residual policies) serves its whole block; otherwise one is built per arm.
        seeds: one reset seed per arm.
        keep_signals: record the policies' ``signals``.

    Each arm is recorded until its episode ends; the batch runs until the last one has.
    ``policy_seconds`` is its block's policy time, shared among the block's arms by steps.
    """
    seeds = [int(s) for s in seeds]
    n = len(seeds)
    if venv.num_envs != n:
        raise ValueError(f"run_batched_episodes needs an env of {n} arms (one per seed), got {venv.num_envs}.")
    spec = [(policies, n)] if callable(policies) else list(policies)
    if sum(k for _, k in spec) != n:
        raise ValueError(f"the policies' blocks cover {sum(k for _, k in spec)} arms; the env has {n}.")
    obs, _ = venv.reset(seed=seeds)
    groups, lo = [], 0
    for make_policy, k in spec:
        groups.append(_Group(make_policy, lo, lo + k))
        lo += k
    obs0 = np.array(obs, dtype=float)
    length = np.zeros(n, dtype=np.int64)
    live = np.ones(n, dtype=bool)
    rows: dict[str, list] = {k: [] for k in ("t", "obs", "u", "reward", *_INFO_KEYS)}
    signals: list[dict[str, list]] = [{} for _ in groups]
    ends: list = [None] * n
    action = np.zeros((n,) + venv.single_action_space.shape)
    while live.any():
        for g, sig in zip(groups, signals):
            a, values = g(obs[g.block])
            action[g.block] = a
            if keep_signals:
                for name, value in values.items():
                    sig.setdefault(name, []).append(np.array(value, dtype=float))
        obs, reward, terminated, truncated, info = venv.step(action)
        _append(rows, obs, reward, info)
        length[live] += 1
        done = live & (terminated | truncated)
        for i in np.flatnonzero(done):
            ends[i] = (bool(terminated[i]), bool(truncated[i]), info["termination"][i])
        live &= ~done
    arrays = {key: np.asarray(v, dtype=float) for key, v in rows.items()}
    out = []
    for g, sig in zip(groups, signals):
        sigs = {k: np.asarray(v) for k, v in sig.items()}
        steps = max(int(length[g.block].sum()), 1)
        for j, i in enumerate(range(g.block.start, g.block.stop)):
            T = length[i]
            term, trunc, why = ends[i]
            out.append(Rollout(
                **{key: a[:T, i] for key, a in arrays.items()},
                signals={k: v[:T, j] for k, v in sigs.items()},
                terminated=term, truncated=trunc, termination=why,
                policy_seconds=g.seconds * T / steps, obs0=obs0[i],
            ))  # fmt: skip
    return out
