"""Environments and their simulation backends.

Every arm runs in :class:`ConstrainedArmEnv` (the paper's two links on Python floats, more links
on :class:`~crobot_gym.envs.analytic.PlanarBackend`) and, batched, in
:class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv` (the two links on ``(N,)`` arrays, more
on ``(N, k)``). :func:`env_id` gives the id of the arm the env's keyword arguments make, and
:func:`make_vector_env` is the batched env behind ``gym.make_vec``.
"""

from crobot_gym.envs.constrained_arm import ConstrainedArmEnv, RewardWeights
from crobot_gym.envs.task import is_planar


def env_id(**kwargs) -> str:
    """The Gymnasium id whose env runs these keyword arguments (``scenario``, ``task``,
    ``params``): ``ConstrainedArm3Wall-v1`` for an arm of more than two links, else
    ``ConstrainedArm-v1`` (whose ``task`` keyword covers the other two-link tasks)."""
    return "ConstrainedArm3Wall-v1" if is_planar(**kwargs) else "ConstrainedArm-v1"


def make_vector_env(num_envs: int, autoreset_mode: str = "next_step", **kwargs):
    """The batched env for these keyword arguments, any arm
    (:class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv`): the two-link ids' vector entry point."""
    from crobot_gym.envs.vector import ConstrainedArmVectorEnv

    return ConstrainedArmVectorEnv(num_envs, autoreset_mode, **kwargs)


__all__ = ["ConstrainedArmEnv", "RewardWeights", "env_id", "make_vector_env"]
