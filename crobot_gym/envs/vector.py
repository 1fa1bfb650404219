"""A batched ``ConstrainedArm-v0``: N arms stepped at once in NumPy, no Python loop over envs.

``gym.make_vec("ConstrainedArm-v0", num_envs=1024)`` returns :class:`ConstrainedArmVectorEnv`
(the env's ``vector_entry_point``). It takes the single env's keyword arguments and gives the
same observations, rewards, terminations, truncations and resets as ``SyncVectorEnv`` of N single
envs (sub-env ``i`` seeded ``seed + i``; Gymnasium's next-step autoreset by default), to
floating-point rounding (a test checks it). The same model code integrates the arms: the
entry-wise formulas of :mod:`crobot_gym.model` run on ``(N,)`` arrays.

Scope: the analytic backend, one scenario, and perturbations that only change the plant
(payload, mass, length, rotor inertia, radius); per-step perturbations (friction,
disturbances, sensor and actuator models) and families raise ``ValueError``: use
``vectorization_mode="sync"`` for those. References are tabulated on the control grid at reset:
once, shared, for a deterministic reference (the paper's); per sub-env for random ones.

:class:`SB3VecEnv` adapts it to Stable-Baselines3's ``VecEnv`` (same-step autoreset with
``terminal_observation`` in ``infos``) for training plain torque policies.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from crobot_gym.envs.analytic import integrate
from crobot_gym.envs.constrained_arm import ConstrainedArmEnv


class ConstrainedArmVectorEnv(gym.vector.VectorEnv):
    """N copies of :class:`ConstrainedArmEnv` in arrays.

    Args:
        num_envs: number of arms N.
        autoreset_mode: ``"next_step"`` (Gymnasium's default: the step after an episode ends
            resets that sub-env) or ``"same_step"`` (reset at once, the final observation in
            ``info["final_obs"]``; what SB3 expects).
        **kwargs: the single env's arguments (``scenario``, ``params``, ``duration``...).
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, autoreset_mode: str = "next_step", **kwargs):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}.")
        if kwargs.get("backend", "analytic") != "analytic":
            raise ValueError("The batched env runs the analytic backend only; for MuJoCo use gym.make_vec(..., vectorization_mode='sync').")
        if kwargs.get("render_mode") is not None:
            raise ValueError("The batched env does not render; render one ConstrainedArmEnv instead.")
        if autoreset_mode not in ("next_step", "same_step"):
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}.")
        self.template = ConstrainedArmEnv(**kwargs)
        t = self.template
        if len(t.members) != 1:
            raise ValueError("The batched env takes one scenario, not a family; use vectorization_mode='sync' for families.")
        sc = t.scenario
        if not all(p.is_static() for p in sc.perturbations):
            raise ValueError(
                f"Scenario {sc.name!r} has per-step perturbations (friction, disturbances, sensors or "
                "actuators) that the batched env does not vectorise; use vectorization_mode='sync'."
            )
        self.num_envs = num_envs
        self.autoreset_mode = autoreset_mode
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP if autoreset_mode == "next_step" else gym.vector.AutoresetMode.SAME_STEP}
        self.single_observation_space = t.observation_space
        self.single_action_space = t.action_space
        self.observation_space = batch_space(t.observation_space, num_envs)
        self.action_space = batch_space(t.action_space, num_envs)
        self.plant, self.control_context = t.plant, t.control_context
        self.dt, self.n_steps, self.n_substeps = t.dt, t.n_steps, t.backend.n_substeps
        n = num_envs
        self.q1, self.qd1, self.lam = np.zeros(n), np.zeros(n), np.zeros(n)
        self.k = np.zeros(n, dtype=np.int64)
        self._rngs = [None] * n
        self._refs = np.zeros((1, self.n_steps + 1, 4))
        self._ref_index = np.zeros(n, dtype=np.int64)  # which table row each env reads
        self._shared = None
        self._autoreset = np.zeros(n, dtype=bool)

    # ------------------------------------------------------------------ resets
    def _reset_one(self, i: int, seed: int | None) -> None:
        t = self.template
        sc = t.scenario
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)
        # The single env's reset, line for line: member choice (one), episode rng, reference.
        rng, _ = sc.episode_rng(seed, self._rngs[i])
        ref = sc.reference.sample(rng, sc.duration)
        # A deterministic reference samples equal every time (its parts return themselves):
        # all such sub-envs read table row 0; others get a row of their own.
        if self._shared is None or ref == self._shared:
            row = 0
            if self._shared is None:
                self._shared = ref
                self._refs[0] = self._tabulate(ref)
        else:
            if self._refs.shape[0] == 1:
                self._refs = np.concatenate([self._refs, np.zeros((self.num_envs, self.n_steps + 1, 4))])
            row = i + 1
            self._refs[row] = self._tabulate(ref)
        self._ref_index[i] = row
        q1 = sc.initial_q1 if sc.initial_q1 is not None else self._refs[row, 0, 0]
        if not math.isfinite(float(self.plant.sigma(q1))):
            raise ValueError(f"The initial angle q1 = {math.degrees(q1):.2f} deg is out of reach of the surface.")
        self.q1[i], self.qd1[i], self.lam[i], self.k[i] = q1, sc.initial_qd1, 0.0, 0

    def _tabulate(self, ref) -> np.ndarray:
        """The reference on the control grid, as the single env evaluates it."""
        return np.array([ref(k * self.dt) for k in range(self.n_steps + 1)])

    def reset(self, *, seed=None, options=None):
        seeds = [None] * self.num_envs if seed is None else (
            [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed))  # fmt: skip
        for i, s in enumerate(seeds):
            self._reset_one(i, s)
        self._autoreset[:] = False
        return self._observe(), {}

    # -------------------------------------------------------------------- step
    def _observe(self) -> np.ndarray:
        q2 = self.plant.sigma(self.q1)
        J1, J2 = self.plant.jacobian(self.q1, q2)
        ref = self._refs[self._ref_index, self.k]
        return np.column_stack([self.q1, q2, self.qd1, -J1 / J2 * self.qd1, self.lam, ref])

    def step(self, actions):
        u = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
        if not np.all(np.isfinite(u)):
            bad = np.flatnonzero(~np.all(np.isfinite(u), axis=1)).tolist()
            raise ValueError(f"actions must be finite joint torques [N m]; sub-envs {bad} are not.")
        t = self.template
        tl = t.scenario.torque_limit
        applied = np.clip(u, -tl, tl)
        resetting = self._autoreset.copy() if self.autoreset_mode == "next_step" else np.zeros(self.num_envs, bool)
        with np.errstate(all="ignore"):
            q1, qd1, lam = integrate(self.plant, self.q1, self.qd1, applied[:, 0], applied[:, 1], self.dt, self.n_substeps)
        finite = np.isfinite(q1) & np.isfinite(qd1) & np.isfinite(lam) & np.isfinite(self.plant.sigma(q1))
        live = ~resetting
        upd = live & finite
        self.q1[upd], self.qd1[upd], self.lam[upd] = q1[upd], qd1[upd], lam[upd]
        self.k[live] += 1
        obs = self._observe()
        e_m, e_lam = obs[:, 0] - obs[:, 5], obs[:, 4] - obs[:, 8]
        w = t.reward_weights
        r_track = -self.dt * w.tracking * np.degrees(e_m) ** 2
        r_force = -self.dt * w.force * e_lam**2
        r_torque = -self.dt * w.torque * np.sum(applied * applied, axis=1)
        reward = r_track + r_force + r_torque
        terminated = ~finite | (np.abs(e_m) > t.max_tracking_error) | (np.max(np.abs(obs[:, 2:4]), axis=1) > t.max_joint_speed)
        truncated = ~terminated & (self.k >= self.n_steps)
        infos = {"t": self.k * self.dt, "tracking_error": e_m, "force_error": e_lam, "lambda": obs[:, 4].copy(),
                 "torque": applied, "reward_tracking": r_track, "reward_force": r_force, "reward_torque": r_torque}  # fmt: skip
        # Sub-envs that ended last step are reset now (their action ignored), as SyncVectorEnv does.
        for i in np.flatnonzero(resetting):
            self._reset_one(i, None)
        if resetting.any():
            obs[resetting] = self._observe()[resetting]
            reward[resetting], terminated[resetting], truncated[resetting] = 0.0, False, False
        done = terminated | truncated
        if self.autoreset_mode == "same_step" and done.any():
            infos["final_obs"], infos["_final_obs"] = obs.copy(), done.copy()
            for i in np.flatnonzero(done):
                self._reset_one(i, None)
            obs[done] = self._observe()[done]
        self._autoreset = done
        return obs, reward, terminated, truncated, infos

    def close_extras(self, **kwargs):
        self.template.close()


class SB3VecEnv:
    """Stable-Baselines3 ``VecEnv`` over :class:`ConstrainedArmVectorEnv` (same-step autoreset)."""

    def __init__(self, num_envs: int, seed: int | None = None, **env_kwargs):
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv

        self.venv = ConstrainedArmVectorEnv(num_envs, autoreset_mode="same_step", **env_kwargs)
        self._seed = seed
        VecEnv.__init__(self, num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = None

    def reset(self):
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, infos = self.venv.step(self._actions)
        done = terminated | truncated
        out = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            out[i] = {"terminal_observation": infos["final_obs"][i], "TimeLimit.truncated": bool(truncated[i] and not terminated[i])}
        return obs, reward.astype(np.float32), done, out

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self.venv, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]


def _as_vecenv_subclass():
    """Make :class:`SB3VecEnv` a real subclass of SB3's VecEnv when SB3 is installed."""
    try:
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv
    except ImportError:  # pragma: no cover - the rl extra is optional
        return SB3VecEnv
    return type("SB3VecEnv", (SB3VecEnv, VecEnv), {"__doc__": SB3VecEnv.__doc__, "__module__": __name__})


SB3VecEnv = _as_vecenv_subclass()  # noqa: F811
