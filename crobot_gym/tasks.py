"""The task family: one arm, one surface, the references that suit them.

A *task* is what dm_control calls a domain and a task together: the arm, the surface its
end-effector is held on, the joint trajectory and the force it must track there. A *scenario*
(:mod:`crobot_gym.scenarios`) is what is perturbed: the plant's errors, friction, disturbances,
sensors and actuators. Every scenario of the suite runs on every task: ``"wall:test_hard"`` is the
``test_hard`` scenario with the wall task's surface and references
(:func:`crobot_gym.episodes.on_task`, the one module that composes the two), and
``"wall:test"`` the whole test family on the wall. A plain name (``"test_hard"``) is the paper's
circle, as it always was.

=================  ==================================  ===============================================
task               env id                              surface, references
=================  ==================================  ===============================================
``circle``         ``ConstrainedArm-v1``               the paper's circle centred on joint 1 (q2 fixed)
``offset_circle``  ``ConstrainedArmOffsetCircle-v1``   a circle off joint 1: L(q1) varies; the paper's
                                                       references
``wall``           ``ConstrainedArmWall-v1``           a table 1.2 m below joint 1; its own references,
                                                       force in newtons
``wall3``          ``ConstrainedArm3Wall-v1``          the three-link arm on a table 1.5 m below joint
                                                       1: two free joints, their own references
=================  ==================================  ===============================================
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from crobot_gym.model import model_of
from crobot_gym.model.params import ArmParams
from crobot_gym.model.planar import PlanarArmParams
from crobot_gym.model.surfaces import Circle, Surface, Wall
from crobot_gym.references import (
    ConstantForce,
    JointReference,
    PaperTrajectory,
    RandomForce,
    RandomTrajectory,
    Reference,
    paper_reference,
    random_reference,
)

#: Separates the task from the scenario in a name: ``"wall:test_hard"`` (read by
#: :func:`crobot_gym.episodes.split_name`; a task's name may not hold it).
SEPARATOR = ":"


@dataclass(frozen=True)
class ArmTask:
    """One task of the family.

    Attributes:
        name: registry name (the prefix of ``"<task>:<scenario>"`` names).
        env_id: the Gymnasium id that makes it (``gym.make(env_id)`` runs the ``paper`` scenario on it).
        surface: the constraint surface (true and nominal: a scenario's ``RadiusError`` moves the true one).
        reference: what replaces the paper's reference (the ``paper`` scenario and the graded levels).
        random_reference: what replaces the seeded random reference (the ``train`` and ``test`` families).
        plant: the arm (what the suite's plant perturbations start from, and the nominal model).
        description: one line for tables and ``--list``.
    """

    name: str
    env_id: str
    surface: Surface
    reference: object = field(default_factory=paper_reference)
    random_reference: object = field(default_factory=random_reference)
    plant: ArmParams = field(default_factory=ArmParams.paper)
    description: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name and SEPARATOR not in self.name):
            raise ValueError(f"ArmTask.name must be a non-empty string without {SEPARATOR!r}, got {self.name!r}.")
        if not isinstance(self.surface, Surface):
            raise ValueError(f"ArmTask.surface must be a Surface (Circle, Wall, Ellipse, UserSurface), got {self.surface!r}.")
        model_of(self.plant, self.surface)  # raises if no configuration reaches the surface


CIRCLE = "circle"

#: The wall task's table depth below joint 1 [m] and its references: the free joint sweeps
#: 45 -> 100 deg (the reachable arc is 23.6 -> 156.4 deg, where link 2 stands normal to the table),
#: pressing with 20 N.
WALL_DEPTH = 1.2
WALL_TRAJECTORY = PaperTrajectory(start=math.radians(45.0), amplitude=math.radians(27.5))
WALL_FORCE = 20.0
WALL_RANDOM_RANGE = (math.radians(50.0), math.radians(110.0))
WALL_RANDOM_FORCE = (10.0, 30.0)
#: The off-centre circle: radius 0.9 m about (0.6, 0.3) m. Joint 1 is inside it, so every q1 is
#: reachable and the paper's references apply unchanged; along them L(q1) = [1, l2]^T has
#: l2 from -0.86 to +1.01.
OFFSET_CIRCLE = Circle(radius=0.9, centre=(0.6, 0.3))

#: The three-link task: the arm of PlanarArmParams.three_link() on a table 1.5 m below joint 1
#: (its links reach 2.4 m). Joints 1 and 2 are free (q3 = sigma(q1, q2)); the references move both
#: along the paper's cosine, pressing with 20 N; the families draw in the ranges below, where the
#: arm stays reachable with link 3 well away from standing normal to the table (|J3| >= 0.44 m of its
#: 0.6 m, |L| <= 4 over the whole box; a box to (50, -40) deg reaches |L| = 19.6).
WALL3_DEPTH = 1.5
WALL3_TRAJECTORIES = (PaperTrajectory(start=math.radians(55.0), amplitude=math.radians(12.5)),
                      PaperTrajectory(start=math.radians(-30.0), amplitude=math.radians(5.0)))  # fmt: skip
WALL3_RANDOM_RANGES = ((math.radians(55.0), math.radians(85.0)), (math.radians(-35.0), math.radians(-10.0)))
WALL3_RANDOM_MOVE = math.radians(5.0)  # smallest move of joint 2 (its range is 30 deg)

_TASKS: dict[str, Callable[[], ArmTask]] = {}


def register_task(name: str, factory: Callable[[], ArmTask], *, overwrite: bool = False) -> None:
    """Register a task factory under ``name`` (its env id is registered by :func:`register_env`)."""
    if name in _TASKS and not overwrite:
        raise ValueError(f"Task {name!r} is already registered; pass overwrite=True to replace it.")
    _TASKS[name] = factory


def list_tasks() -> list[str]:
    """Names of the registered tasks, the paper's first."""
    return sorted(_TASKS, key=lambda n: (n != CIRCLE, n))


def get_task(name: str | ArmTask) -> ArmTask:
    """Resolve a task name (an :class:`ArmTask` passes through); an unknown one raises ``ValueError``."""
    if isinstance(name, ArmTask):
        return name
    if name not in _TASKS:
        raise ValueError(f"Unknown task {name!r}. Known tasks: {', '.join(list_tasks())}.")
    return _TASKS[name]()


register_task(CIRCLE, lambda: ArmTask(
    CIRCLE, "ConstrainedArm-v1", Circle.paper(),
    description="the paper's Sec. 4: a circle centred on joint 1 (q2 constant, L = [1 0]^T)"))  # fmt: skip
register_task("offset_circle", lambda: ArmTask(
    "offset_circle", "ConstrainedArmOffsetCircle-v1", OFFSET_CIRCLE,
    description="a circle of radius 0.9 m about (0.6, 0.3) m: q2 = sigma(q1) and L(q1) vary; the paper's references"))  # fmt: skip
register_task("wall", lambda: ArmTask(
    "wall", "ConstrainedArmWall-v1", Wall.table(WALL_DEPTH),
    reference=Reference(WALL_TRAJECTORY, ConstantForce(WALL_FORCE)),
    random_reference=Reference(RandomTrajectory(q1_range=WALL_RANDOM_RANGE), RandomForce(value_range=WALL_RANDOM_FORCE)),
    description=f"a table {WALL_DEPTH} m below joint 1 (a straight wall): q1d 45 -> 100 deg, lambda_d = {WALL_FORCE:g} N"))  # fmt: skip
register_task("wall3", lambda: ArmTask(
    "wall3", "ConstrainedArm3Wall-v1", Wall.table(WALL3_DEPTH),
    reference=JointReference(WALL3_TRAJECTORIES, ConstantForce(WALL_FORCE)),
    random_reference=JointReference(
        (RandomTrajectory(q1_range=WALL3_RANDOM_RANGES[0]), RandomTrajectory(q1_range=WALL3_RANDOM_RANGES[1], min_move=WALL3_RANDOM_MOVE)),
        RandomForce(value_range=WALL_RANDOM_FORCE)),
    plant=PlanarArmParams.three_link(),
    description=f"the three-link arm on a table {WALL3_DEPTH} m below joint 1: q1d 55 -> 80, q2d -30 -> -20 deg, "
                f"lambda_d = {WALL_FORCE:g} N"))  # fmt: skip
