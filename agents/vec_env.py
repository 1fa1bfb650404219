"""Stable-Baselines3 ``VecEnv`` s on the batched ``ConstrainedArm-v1``: training at array speed.

- :class:`SB3VecEnv`: the batched env as an SB3 ``VecEnv`` (torques as actions, the env's
  observations): plain RL on raw torques.
- :class:`ResidualVecEnv`: the residual RL training env, batched: the base controller, the
  residual filter and the features run on ``(N, ...)`` arrays. Step for step it equals SB3's
  ``DummyVecEnv`` of N :class:`~agents.residual.ResidualWrapper` envs made by ``make_vec_env``
  with the same seed (a test checks it to 1e-9): observations, rewards, dones,
  ``terminal_observation`` and ``TimeLimit.truncated``.

Both reset finished sub-envs at once (SB3's convention). Wrap them in SB3's ``VecMonitor`` for
episode statistics (``crobot-train`` does).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from agents.residual import FEATURE_CLIP, FEATURE_NAMES, ResidualController, _ControllerSettings, check_two_link
from crobot_gym.envs.task import arm_joints
from crobot_gym.envs.vector import ConstrainedArmVectorEnv


class _BatchedVecEnv(VecEnv):
    """What both adapters share: the batched env, seeding, and the attribute interface."""

    def __init__(self, num_envs: int, seed: int | None, env_kwargs: dict, observation_space, action_space):
        check_two_link(arm_joints(**env_kwargs))
        self.venv = ConstrainedArmVectorEnv(num_envs, autoreset_mode="same_step", **env_kwargs)
        self._seed = seed
        self._actions = None
        super().__init__(num_envs, observation_space, action_space)

    def _reset_venv(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def close(self):
        self.venv.close()

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def _indices_list(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)

    # The sub-envs are rows of one batched env: attributes are the batched env's, the same for every index.
    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name) for _ in self._indices_list(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        """Call the batched env's method once per index (as ``DummyVecEnv`` calls every sub-env)."""
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs) for _ in self._indices_list(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices_list(indices)]

    @staticmethod
    def _infos(done: np.ndarray, terminated: np.ndarray, terminal_obs: np.ndarray) -> list[dict]:
        out: list[dict] = [{} for _ in range(len(done))]
        for i in np.flatnonzero(done):
            out[i] = {"terminal_observation": terminal_obs[i], "TimeLimit.truncated": not bool(terminated[i])}
        return out


class SB3VecEnv(_BatchedVecEnv):
    """The batched env as an SB3 ``VecEnv``: raw torques in, the env's observations out.

    Args:
        num_envs: number of arms.
        seed: seed of the first reset (sub-env ``i`` gets ``seed + i``).
        **env_kwargs: the env's keyword arguments.
    """

    def __init__(self, num_envs: int, seed: int | None = None, **env_kwargs):
        check_two_link(arm_joints(**env_kwargs))
        v = ConstrainedArmVectorEnv(1, **env_kwargs)
        super().__init__(num_envs, seed, env_kwargs, v.single_observation_space, v.single_action_space)

    def reset(self):
        return self._reset_venv()

    def step_wait(self):
        obs, reward, terminated, truncated, infos = self.venv.step(self._actions)
        done = terminated | truncated
        final = np.stack(infos["final_obs"][done]) if done.any() else None
        terminal = np.zeros_like(obs)
        if final is not None:
            terminal[done] = final
        return obs, reward.astype(np.float32), done, self._infos(done, terminated, terminal)


class ResidualVecEnv(_ControllerSettings, _BatchedVecEnv):
    """Residual RL training env on the batched env (see the module docstring): one
    :class:`~agents.residual.ResidualController` for all arms.

    Args:
        num_envs: number of arms.
        seed: seed of the first reset (sub-env ``i`` gets ``seed + i``).
        base, scale, feature_scales, filter_time, gate: as :class:`~agents.residual.ResidualWrapper`.
        **env_kwargs: the env's keyword arguments (``scenario``, ``duration``...).
    """

    def __init__(self, num_envs: int, seed: int | None = None, base: str | None = "adaptive_vsc", scale=20.0,
                 feature_scales=None, filter_time: float = 0.02, gate=None, **env_kwargs):  # fmt: skip
        obs_space = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(len(FEATURE_NAMES),), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        super().__init__(num_envs, seed, env_kwargs, obs_space, act_space)
        self.controller = ResidualController(self.venv.control_context, base, scale, feature_scales, filter_time, gate)
        self._u_base = np.zeros((num_envs, 2))
        self._obs = None

    def reset(self):
        obs = self._reset_venv()
        c = self.controller
        c.reset(batch=self.num_envs)
        self._u_base = c.base_torque(obs)
        self._obs = obs
        return c.features(obs, self._u_base)

    def step_wait(self):
        c = self.controller
        r = c.residual(self._actions.reshape(self.num_envs, 2), self._obs, self._u_base)
        obs, reward, terminated, truncated, infos = self.venv.step(self._u_base + r)
        self._obs = obs
        done = terminated | truncated
        if not done.any():
            self._u_base = c.base_torque(obs)
            return c.features(obs, self._u_base), reward.astype(np.float32), done, self._infos(done, terminated, None)
        # The single wrapper computes the base and the features on the final observation, then
        # resets: base state and residual back to zero, the base on the first observation.
        ids = np.flatnonzero(done)
        final = obs.copy()
        final[ids] = np.stack(infos["final_obs"][ids])
        u_final = c.base_torque(final)
        terminal = c.features(final, u_final)
        c.reset(ids)
        u_base = u_final.copy()
        u_base[ids] = c.base_torque(obs[ids], indices=ids)
        self._u_base = u_base
        return c.features(obs, u_base), reward.astype(np.float32), done, self._infos(done, terminated, terminal)
