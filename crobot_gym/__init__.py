"""crobot-gym: a benchmark of hybrid force/motion control of a constrained two-link arm.

Importing the package registers ``ConstrainedArm-v1`` (the paper's task) and the other tasks'
ids (``ConstrainedArmWall-v1``, ``ConstrainedArmOffsetCircle-v1``, the three-link
``ConstrainedArm3Wall-v1``; :mod:`crobot_gym.tasks`)::

    import gymnasium as gym
    import crobot_gym  # noqa: F401
    env = gym.make("ConstrainedArm-v1")

**The same numbers on every CPU.** OpenBLAS picks its kernels by the CPU, and the n-link model's
small matrix products and solves (``@``, ``numpy.linalg.solve``) round differently on an
AVX-512 machine (its SkylakeX kernels) than on the others (Haswell's, which AMD's Zen uses too):
a switching controller's episode on the three-link arm amplifies that into its cost. So, when
NumPy is not loaded yet, importing the package sets ``OPENBLAS_CORETYPE=Haswell`` (unless it is
set already), the kernels every published table was measured with (docs/testing.md, "The pinned
tables hold on every CPU"). Import ``crobot_gym`` before NumPy, or set the variable yourself, to
get them in your own scripts; ``crobot-eval`` and the test suite do.
"""

from crobot_gym import _blas  # noqa: F401  (first: it must run before NumPy loads OpenBLAS)
from gymnasium.envs.registration import register, registry

from crobot_gym import suite as _suite  # noqa: F401  (registers the scenario suite)
from crobot_gym.envs import ConstrainedArmEnv, RewardWeights
from crobot_gym.envs.legacy import MAX_EPISODE_STEPS, legacy_id
from crobot_gym.episodes import get_scenario
from crobot_gym.model import ArmParams, Circle, ConstrainedModel, Ellipse, UserSurface, Wall
from crobot_gym.policy import ControlContext, Policy, split_observation
from crobot_gym.scenarios import Scenario, list_scenarios, register_scenario

__version__ = "0.1.0"

# One single env and one batched env run every arm: gym.make_vec("ConstrainedArm-v1", task="wall3") is
# the three-link batched env; the wall3 id's classes only default the task.
_TWO_LINK = ("crobot_gym.envs.constrained_arm", "crobot_gym.envs:make_vector_env")
_PLANAR = ("crobot_gym.envs.planar_arm", "crobot_gym.envs.planar_arm:ConstrainedArm3WallVectorEnv")


def _env_ids() -> dict:
    """The registered ids, made from the task table (:mod:`crobot_gym.tasks`): each task's
    ``env_id`` -> (its env class, named after the id: ``ConstrainedArmWall-v1`` ->
    ``ConstrainedArmWallEnv``; the task, None for the paper's; the modules of the single and the
    batched env, by its arm)."""
    from crobot_gym.model.planar import PlanarArmParams
    from crobot_gym.tasks import CIRCLE, get_task, list_tasks

    out = {}
    for name in list_tasks():
        task = get_task(name)
        cls = task.env_id.rsplit("-v", 1)[0] + "Env"
        out[task.env_id] = (cls, None if name == CIRCLE else name, _PLANAR if isinstance(task.plant, PlanarArmParams) else _TWO_LINK)
    return out


#: The registered ids: the paper's task and the other tasks of crobot_gym.tasks (id -> env class,
#: its task, and the modules of the single and the batched env).
ENV_IDS = _env_ids()
for _id, (_cls, _task, (_module, _vector)) in ENV_IDS.items():
    _kwargs = {} if _task is None else {"task": _task}
    if _id not in registry:
        # No max_episode_steps: the env alone owns its horizon, truncating at the end of its
        # reference (gym.make's max_episode_steps= still adds a TimeLimit where a caller wants one).
        register(id=_id, entry_point=f"{_module}:{_cls}", vector_entry_point=_vector, kwargs=_kwargs)
    if legacy_id(_id) not in registry:  # the deprecated -v0: the same env under a TimeLimit of 2500 steps
        register(id=legacy_id(_id), entry_point=f"crobot_gym.envs.legacy:{_cls}",
                 vector_entry_point=f"crobot_gym.envs.legacy:{_cls[:-3]}VectorEnv", max_episode_steps=MAX_EPISODE_STEPS,
                 kwargs=_kwargs)  # fmt: skip

__all__ = [
    "ArmParams", "Circle", "ConstrainedArmEnv", "ConstrainedModel", "ControlContext", "ENV_IDS", "Ellipse",
    "Policy", "RewardWeights", "Scenario", "UserSurface", "Wall", "get_scenario", "list_scenarios",
    "register_scenario", "split_observation",
]  # fmt: skip
