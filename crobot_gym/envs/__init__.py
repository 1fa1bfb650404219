"""Environments and their simulation backends.

Every arm runs in :class:`ConstrainedArmEnv` (the paper's two links on Python floats, more links
on :class:`~crobot_gym.envs.analytic.PlanarBackend`); batched, the two-link arm in
:class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv` and arms of more links in
:class:`~crobot_gym.envs.planar_arm.PlanarArmVectorEnv`.
:func:`env_id` and :func:`make_vector_env` pick the right one from the env's keyword arguments.
"""

from crobot_gym.envs.constrained_arm import ConstrainedArmEnv, RewardWeights
from crobot_gym.envs.task import is_planar


def env_id(**kwargs) -> str:
    """The Gymnasium id whose env runs these keyword arguments (``scenario``, ``task``,
    ``params``): ``ConstrainedArm3Wall-v1`` for an arm of more than two links, else
    ``ConstrainedArm-v1`` (whose ``task`` keyword covers the other two-link tasks)."""
    return "ConstrainedArm3Wall-v1" if is_planar(**kwargs) else "ConstrainedArm-v1"


def make_vector_env(num_envs: int, autoreset_mode: str = "next_step", **kwargs):
    """The batched env for these keyword arguments: :class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv`
    for the two-link arm, :class:`~crobot_gym.envs.planar_arm.PlanarArmVectorEnv` for more links."""
    if is_planar(**kwargs):
        from crobot_gym.envs.planar_arm import PlanarArmVectorEnv as cls
    else:
        from crobot_gym.envs.vector import ConstrainedArmVectorEnv as cls
    return cls(num_envs, autoreset_mode, **kwargs)


__all__ = ["ConstrainedArmEnv", "RewardWeights", "env_id", "make_vector_env"]
