"""The ``-v0`` ids, kept so that code written for them runs, with a warning.

``-v0`` registered ``max_episode_steps = 2500`` (:data:`MAX_EPISODE_STEPS`,
the paper episode), so ``gym.make`` wrapped every env in a ``TimeLimit`` of 2500 steps while the
env also truncated at the end of its own reference: two owners of one horizon, which disagreed
on any episode other than 5 s at 2 ms (the env warned, and the caller had to pass
``max_episode_steps`` too). ``-v1`` registers no limit: the env alone ends its episode, at the end
of its reference. Everything else is the same env.

Each ``-v0`` id still makes what it made (the same class, the same ``TimeLimit``, the same warning
when the episode is longer than it) and warns once that it is deprecated.
"""

from __future__ import annotations

import gymnasium as gym

#: The ``-v0`` ids' registered ``max_episode_steps``: the paper scenario's episode, 5 s at 2 ms.
MAX_EPISODE_STEPS = 2500
#: Words of the ``-v0`` ids' warnings that an episode is longer than that limit (to filter them).
TIME_LIMIT_WARNING = "spec.max_episode_steps"

def legacy_id(env_id: str) -> str:
    """The deprecated id of a registered one: ``"ConstrainedArm-v1" -> "ConstrainedArm-v0"``."""
    return env_id.rsplit("-v", 1)[0] + "-v0"


def time_limit_warning(env_name: str, n_steps: int, limit: int, fix: str) -> str:
    """The warning that an episode of ``n_steps`` is longer than the TimeLimit of ``limit`` steps
    that will cut it (``fix``: how to lift it). It contains :data:`TIME_LIMIT_WARNING`."""
    return (f"{env_name}: this episode has {n_steps} steps, more than the {limit} of the TimeLimit "
            f"({TIME_LIMIT_WARNING}); {fix}")  # fmt: skip


def _deprecated(current: str) -> None:
    gym.logger.warn(f"{legacy_id(current)} is deprecated: use {current}, the same env without the registered TimeLimit "
                    f"of {MAX_EPISODE_STEPS} steps (the env ends its episode at the end of its reference itself).")  # fmt: skip


def _single(cls_name: str, current: str):
    def make(*args, **kwargs):
        from crobot_gym.envs import constrained_arm, planar_arm

        cls = getattr(constrained_arm, cls_name, None) or getattr(planar_arm, cls_name)
        _deprecated(current)
        env = cls(*args, **kwargs)
        if env.n_steps > MAX_EPISODE_STEPS:
            gym.logger.warn(time_limit_warning(
                legacy_id(current), env.n_steps, MAX_EPISODE_STEPS, f"gym.make truncates it there unless given "
                f"max_episode_steps={env.n_steps} (or -1), or use {current}, which has no TimeLimit."))  # fmt: skip
        return env

    make.__name__ = make.__qualname__ = cls_name
    make.__doc__ = f"``{legacy_id(current)}`` (deprecated): :class:`{cls_name}` under the registered TimeLimit of 2500 steps."
    return make


#: The ``-v0`` single envs, by the current class's name (the ``-v0`` ids' entry points).
ConstrainedArmEnv = _single("ConstrainedArmEnv", "ConstrainedArm-v1")
ConstrainedArmWallEnv = _single("ConstrainedArmWallEnv", "ConstrainedArmWall-v1")
ConstrainedArmOffsetCircleEnv = _single("ConstrainedArmOffsetCircleEnv", "ConstrainedArmOffsetCircle-v1")
ConstrainedArm3WallEnv = _single("ConstrainedArm3WallEnv", "ConstrainedArm3Wall-v1")


def _vector(current: str):
    def make(num_envs: int, autoreset_mode: str = "next_step", **kwargs):
        from crobot_gym.envs import make_vector_env

        _deprecated(current)
        env = make_vector_env(num_envs, autoreset_mode, **kwargs)
        limit = env.max_episode_steps
        if limit is not None and env.n_steps > limit:
            gym.logger.warn(time_limit_warning(
                legacy_id(current), env.n_steps, limit, f"the arms are truncated there unless gym.make_vec is given "
                f"max_episode_steps={env.n_steps} (or -1), or use {current}, which has no TimeLimit."))  # fmt: skip
        return env

    make.__doc__ = (f"The batched ``{legacy_id(current)}`` (deprecated): :func:`crobot_gym.envs.make_vector_env`, "
                    "given the spec's ``max_episode_steps`` by ``gym.make_vec`` as ``-v0`` was.")  # fmt: skip
    return make


#: The ``-v0`` batched envs (the ``-v0`` ids' vector entry points).
ConstrainedArmVectorEnv = _vector("ConstrainedArm-v1")
ConstrainedArmWallVectorEnv = _vector("ConstrainedArmWall-v1")
ConstrainedArmOffsetCircleVectorEnv = _vector("ConstrainedArmOffsetCircle-v1")
ConstrainedArm3WallVectorEnv = _vector("ConstrainedArm3Wall-v1")
