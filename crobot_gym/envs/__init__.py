"""Environments and their simulation backends."""

from crobot_gym.envs.constrained_arm import ConstrainedArmEnv, RewardWeights

__all__ = ["ConstrainedArmEnv", "RewardWeights"]
