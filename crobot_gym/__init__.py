"""crobot-gym: a benchmark of hybrid force/motion control of a constrained two-link arm.

Importing the package registers ``ConstrainedArm-v0``::

    import gymnasium as gym
    import crobot_gym  # noqa: F401
    env = gym.make("ConstrainedArm-v0")
"""

from gymnasium.envs.registration import register, registry

from crobot_gym import suite as _suite  # noqa: F401  (registers the scenario suite)
from crobot_gym.envs import ConstrainedArmEnv, RewardWeights
from crobot_gym.envs.task import MAX_EPISODE_STEPS
from crobot_gym.model import ArmParams, Circle, ConstrainedModel
from crobot_gym.policy import ControlContext, Policy, split_observation
from crobot_gym.scenarios import Scenario, get_scenario, list_scenarios, register_scenario

__version__ = "0.1.0"

if "ConstrainedArm-v0" not in registry:
    # max_episode_steps is the paper episode's length (2500 steps), for tools that read the
    # horizon from the spec; the env also truncates at the end of its reference itself.
    register(
        id="ConstrainedArm-v0",
        entry_point="crobot_gym.envs.constrained_arm:ConstrainedArmEnv",
        vector_entry_point="crobot_gym.envs.vector:ConstrainedArmVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = [
    "ArmParams", "Circle", "ConstrainedArmEnv", "ConstrainedModel", "ControlContext", "Policy",
    "RewardWeights", "Scenario", "get_scenario", "list_scenarios", "register_scenario",
    "split_observation",
]  # fmt: skip
