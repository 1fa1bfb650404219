"""Scenarios: what the plant really is, what controllers are told, and the task.

A :class:`Scenario` bundles the plant's true parameters, the nominal parameters given to
controllers, the surface, the reference, the initial state and the timing. Names resolve
through one registry (:func:`get_scenario`), which later issues grow; users register their own
with :func:`register_scenario`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from crobot_gym.model.params import MAX_INITIAL_ANGLE, ArmParams, quote
from crobot_gym.model.surfaces import Circle, Surface
from crobot_gym.references import paper_reference, random_reference
from crobot_gym.tasks import CIRCLE, SEPARATOR, ArmTask, get_task, split_name

#: Longest episode a scenario may have [s]: an hour (1.8 M steps of 2 ms). A reference is
#: sampled for the whole episode at reset, so an unbounded duration would never finish it.
MAX_DURATION = 3600.0
#: Most control periods an episode may have (ten million: 5.6 hours of 2 ms steps).
MAX_STEPS = 10_000_000
#: Largest actuator limit a scenario may have [N m]: a million, some 7 000 times the paper's
#: 150. Past it the squared torque of the reward's regulariser and of the termination charge
#: leaves float range (3e38 gave -inf rewards; 1.4e29 drove the state to 1e207).
MAX_TORQUE_LIMIT = 1e6


@dataclass(frozen=True)
class Scenario:
    """One benchmark task.

    Attributes:
        name: registry name.
        plant: the arm's true parameters (what the simulator integrates): :class:`ArmParams`, or a
            :class:`~crobot_gym.model.planar.PlanarArmParams` for an arm of more links (the
            ``wall3`` task's).
        nominal: the parameters controllers are given (equal to ``plant`` in ``paper``).
        surface: the true constraint surface.
        nominal_surface: the surface controllers are given (``None``: the true one).
        reference: reference spec (see :mod:`crobot_gym.references`).
        initial_q1: initial free joint angle [rad]; ``None`` starts on the reference,
            ``q1(0) = q1d(0)`` (the paper starts at -90 deg, which is ``q1d(0)``).
        initial_qd1: initial free joint velocity [rad/s] (``q2`` and ``q2'`` follow from the
            constraint).
        duration: episode length [s].
        control_period: sampling period of the controller [s]; the torque is held over it.
        torque_limit: actuator limit per joint [N m]; actions are clipped to it.
        perturbations: :mod:`crobot_gym.perturbations` applied in order (plant, actuators,
            external torques, sensors).
        episode_seeds: ``(low, high)``: episodes of this scenario draw their randomness from
            ``default_rng(low + seed)`` (``seed`` the reset seed, or one drawn from the env's
            ``np_random`` when reset without one), never outside ``[low, high)``. This is how
            the ``train`` and ``test`` families are kept apart. ``None``: the env's ``np_random``.
        description: one line for tables and ``--help``.
    """

    name: str
    plant: ArmParams = field(default_factory=ArmParams.paper)
    nominal: ArmParams = field(default_factory=ArmParams.paper)
    surface: Surface = field(default_factory=Circle.paper)
    nominal_surface: Surface | None = None
    reference: object = field(default_factory=paper_reference)
    initial_q1: float | None = None
    initial_qd1: float = 0.0
    duration: float = 5.0
    control_period: float = 0.002
    torque_limit: float = 150.0
    perturbations: tuple = ()
    episode_seeds: tuple[int, int] | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"Scenario.name must be a non-empty string, got {quote(self.name)}.")
        if not isinstance(self.description, str):
            raise ValueError(f"Scenario.description must be a string, got {quote(self.description)}.")
        for key in ("initial_q1", "initial_qd1"):
            v = getattr(self, key)
            if v is None and key == "initial_q1":
                continue
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ValueError(f"Scenario.{key} must be a finite number [rad, rad/s]" + (" or None" if key == "initial_q1" else "") + f", got {quote(v)}.")
            object.__setattr__(self, key, float(v))
        if self.initial_q1 is not None and abs(self.initial_q1) > MAX_INITIAL_ANGLE:
            # an angle, not a count of turns: past a few turns the trigonometry loses its digits
            raise ValueError(f"Scenario.initial_q1 must be an angle within +-{MAX_INITIAL_ANGLE:g} rad (two turns), "
                             f"got {quote(self.initial_q1)}.")  # fmt: skip
        for key in ("duration", "control_period", "torque_limit"):
            v = getattr(self, key)
            # Any real number (NumPy scalars too), but not a bool: True is no control period.
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"Scenario.{key} must be a positive finite number, got {quote(v)}.")
            object.__setattr__(self, key, float(v))
        if self.torque_limit > MAX_TORQUE_LIMIT:
            raise ValueError(f"Scenario.torque_limit must be at most {MAX_TORQUE_LIMIT:g} N m (the paper's is 150), "
                             f"got {quote(self.torque_limit)}.")  # fmt: skip
        object.__setattr__(self, "perturbations", tuple(self.perturbations))
        steps = self.duration / self.control_period
        if not (math.isfinite(steps) and steps <= MAX_STEPS):
            raise ValueError(
                f"Scenario: {quote(self.duration)} s at a control period of {quote(self.control_period)} s is {steps:.3g} steps; "
                f"an episode may have at most {MAX_STEPS:.0e}. Use a longer control period or a shorter episode."
            )
        if self.duration > MAX_DURATION:
            raise ValueError(f"Scenario.duration must be at most {MAX_DURATION:g} s (an hour of 2 ms steps), got {quote(self.duration)}.")
        if self.episode_seeds is not None:
            lo, hi = self.episode_seeds
            if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo < hi):
                raise ValueError(f"Scenario.episode_seeds must be (low, high) integers with 0 <= low < high, got {quote(self.episode_seeds)}.")
        if self.control_period > self.duration:
            raise ValueError(
                f"Scenario.control_period ({self.control_period} s) is longer than the episode "
                f"({self.duration} s); choose a period of a few milliseconds."
            )

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def true_plant(self) -> ArmParams:
        """The plant's parameters after the perturbations (what the simulator integrates)."""
        params = self.plant
        for p in self.perturbations:
            params = p.plant(params)
        return params

    def true_surface(self) -> Surface:
        """The true surface after the perturbations."""
        surface = self.surface
        for p in self.perturbations:
            surface = p.surface(surface)
        return surface

    def episode_rng(self, seed: int | None, np_random) -> tuple[object, int | None]:
        """The generator of one episode's reference and perturbations, and its episode seed."""
        if self.episode_seeds is None:
            return np_random, None
        lo, hi = self.episode_seeds
        if seed is None:
            seed = int(np_random.integers(0, hi - lo))
        seed = int(seed)
        if seed < 0:
            raise ValueError(f"Scenario {self.name!r}: reset seeds are integers >= 0, got {seed}.")
        if seed >= hi - lo:  # any seed works: a larger one is hashed into the range (still disjoint)
            seed = int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0] % (hi - lo))
        return np.random.default_rng(lo + seed), lo + seed


_REGISTRY: dict[str, Callable[[], Scenario]] = {}


def register_scenario(name: str, factory: Callable[[], Scenario], *, overwrite: bool = False) -> None:
    """Register a scenario factory under ``name``."""
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"Scenario {name!r} is already registered; pass overwrite=True to replace it.")
    _REGISTRY[name] = factory


def list_scenarios() -> list[str]:
    """Names of the registered scenarios, sorted."""
    return sorted(_REGISTRY)


_FAMILIES: dict[str, tuple[str, ...]] = {}


def register_family(name: str, members: tuple[str, ...], *, overwrite: bool = False) -> None:
    """Register a family: a name standing for several scenarios (``train``, ``test``...)."""
    if (name in _FAMILIES or name in _REGISTRY) and not overwrite:
        raise ValueError(f"{name!r} is already registered; pass overwrite=True to replace it.")
    _FAMILIES[name] = tuple(members)


def list_families() -> dict[str, tuple[str, ...]]:
    """Registered families and their member scenarios."""
    return dict(_FAMILIES)


def _split(name):
    task, rest = split_name(name)
    if task is not None:
        get_task(task)  # an unknown task raises, naming the known ones
    return task, rest


def _join(task, name: str) -> str:
    return name if task is None else f"{task}{SEPARATOR}{name}"


def expand_names(names) -> list[str]:
    """Scenario names with families (``all``, ``train``, ``test``...) expanded to their
    members, duplicates dropped, order kept. A task prefix carries over to the members
    (``"wall:test"`` -> ``"wall:test_nominal"``, ...). Unknown names raise ``ValueError``."""
    out: list[str] = []
    for n in names:
        task, rest = _split(n)
        if rest in _FAMILIES:
            members = [_join(task, m) for m in _FAMILIES[rest]]
        else:
            get_scenario(n)
            members = [n]
        out += [m for m in members if m not in out]
    return out


def resolve_members(name) -> list[Scenario]:
    """A scenario, a scenario name, or a family name -> the list of scenarios it stands for.

    An env made with a family picks one member per episode from its ``np_random``.
    """
    if isinstance(name, Scenario):
        return [name]
    if isinstance(name, (list, tuple)):
        if not name:
            raise ValueError("scenario is an empty list; give a scenario or family name, a Scenario, or a list of them.")
        return [s for n in name for s in resolve_members(n)]
    if not isinstance(name, str):
        raise ValueError(f"scenario must be a name, a Scenario or a list of them, got a {type(name).__name__} "
                         f"({str(name)[:40]}); a scenario given as a mapping is read by crobot_gym.scenario_io.scenario_from_dict.")  # fmt: skip
    if isinstance(name, str):
        task, rest = _split(name)
        if rest in _FAMILIES:
            return [get_scenario(_join(task, m)) for m in _FAMILIES[rest]]
    return [get_scenario(name)]


def get_scenario(name: str | Scenario) -> Scenario:
    """Resolve a scenario name (a :class:`Scenario` passes through). ``"<task>:<name>"`` is the
    scenario on a task of :mod:`crobot_gym.tasks` (``"wall:test_hard"``).

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    if isinstance(name, Scenario):
        return name
    task, rest = _split(name) if isinstance(name, str) else (None, name)
    if task is not None:
        return on_task(get_scenario(rest), task)
    if name not in _REGISTRY:
        fam = f" Families: {', '.join(sorted(_FAMILIES))}." if _FAMILIES else ""
        raise ValueError(f"Unknown scenario {quote(name)}. Known scenarios: {', '.join(list_scenarios())}.{fam}")
    return _REGISTRY[name]()


# ------------------------------------------------------------ scenarios on tasks
# The one place where a task (crobot_gym.tasks: arm, surface, references) and a scenario
# (perturbations, timing, seeds) are composed, and where "task:scenario" names are read.


def put_on_task(task: ArmTask, scenario: Scenario) -> Scenario:
    """``scenario`` on ``task``: its perturbations and timing, the task's arm, surface and
    references. The paper's reference becomes the task's ``reference``, the seeded random one its
    ``random_reference``; a scenario with a reference of its own, or a surface or arm of its own,
    is refused (there is no telling what it means on another surface), and so is one on a task
    already."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"put_on_task takes a Scenario, got {type(scenario).__name__}.")
    if task.name == CIRCLE:
        return scenario
    done, _ = split_name(scenario.name)
    if done is not None:
        raise ValueError(f"Scenario {scenario.name!r} is on the {done!r} task already; name the plain scenario "
                         f"({scenario.name.split(SEPARATOR, 1)[1]!r}) to put it on {task.name!r}.")  # fmt: skip
    if scenario.surface != Circle.paper() or scenario.nominal_surface is not None:
        raise ValueError(f"Scenario {scenario.name!r} has a surface of its own; only scenarios on the paper's "
                         f"circle run on the {task.name!r} task.")  # fmt: skip
    if scenario.plant != ArmParams.paper() or scenario.nominal != ArmParams.paper():  # perturbations apply to the task's arm
        raise ValueError(f"Scenario {scenario.name!r} has an arm of its own; the {task.name!r} task sets the arm.")
    if scenario.reference == paper_reference():
        ref = task.reference
    elif scenario.reference == random_reference():
        ref = task.random_reference
    else:
        raise ValueError(
            f"Scenario {scenario.name!r} has a reference of its own, made for the paper's circle; on the "
            f"{task.name!r} task give the env reference=... (or use a scenario with the paper's or the random reference)."
        )
    return scenario.replace(name=f"{task.name}{SEPARATOR}{scenario.name}", plant=task.plant, nominal=task.plant,
                            surface=task.surface, reference=ref,
                            description=f"{task.name} task: {scenario.description}")  # fmt: skip


def force_unit(scenario, default: str | None = None) -> str:
    """The unit of ``lambda`` (and of the force metrics) on a scenario's surface: ``N/m`` on a
    circle, ``N`` on a wall; read from the scenario itself (a name is looked up, and an unknown
    one raises ``ValueError``, or gives ``default`` if one is given), so a wall loaded from a
    file says N."""
    try:
        return get_scenario(scenario).surface.force_unit
    except ValueError:
        if default is None:
            raise
        return default


def task_of(scenario) -> str | None:
    """The task a scenario (or scenario name) runs on: its name's prefix (``"wall:test_hard"`` ->
    ``"wall"``), ``"circle"`` for a plain scenario on the paper's circle and arm, and ``None``
    for a scenario with a surface or an arm of its own (a YAML file's, say): no task of the family."""
    name = scenario.name if isinstance(scenario, Scenario) else scenario
    task, _ = split_name(name)
    if task is not None:
        return task
    if not isinstance(scenario, Scenario):
        scenario = get_scenario(scenario)
    on_circle = scenario.surface == Circle.paper() and scenario.nominal_surface in (None, Circle.paper())
    return CIRCLE if on_circle and scenario.plant == ArmParams.paper() and scenario.nominal == ArmParams.paper() else None


def on_task(scenario, task):
    """``scenario`` (a :class:`~crobot_gym.scenarios.Scenario` or a name) on ``task`` (a name or
    an :class:`ArmTask`; ``None`` leaves it as it is)."""
    sc = get_scenario(scenario)
    return sc if task is None else put_on_task(get_task(task), sc)


register_scenario(
    "paper",
    lambda: Scenario(
        name="paper",
        reference=paper_reference(),
        description="Su & Stepanenko Sec. 4: exact nominal model, q1d of (34), lambda_d = 10 N/m",
    ),
)
register_scenario(
    "random_reference",
    lambda: Scenario(
        name="random_reference",
        reference=random_reference(),
        description="paper arm, seeded random smooth trajectory and force profile",
    ),
)
