"""Scenarios: what is perturbed, the timing and the seeds of an episode.

A :class:`Scenario` bundles the perturbations (the plant's errors, friction, disturbances,
sensors, actuators), the initial state, the timing and the episode seeds, over an arm, a surface
and a reference: the paper's circle's unless the scenario is put on a task
(:func:`crobot_gym.episodes.put_on_task`) or has its own (a YAML file's). This module knows
nothing of tasks (:mod:`crobot_gym.tasks`); :mod:`crobot_gym.episodes` composes the two and reads
the ``"task:scenario"`` names. Plain names resolve through one registry (:func:`registered`);
users register their own with :func:`register_scenario`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from crobot_gym.model.params import MAX_INITIAL_ANGLE, ArmParams, quote
from crobot_gym.model.surfaces import Surface

#: A scenario's ``reference`` that stands for its task's seeded random reference (the
#: ``train`` and ``test`` families'); ``None`` stands for the task's reference.
TASK_RANDOM = "random"
#: What a task gives a scenario that has none of its own (:func:`crobot_gym.episodes.put_on_task`).
TASK_PARTS = ("plant", "nominal", "surface", "nominal_surface", "reference")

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
    """One scenario: the perturbations and timing of an episode, on an arm, a surface and a reference.

    Attributes:
        name: registry name.
        plant: the arm's true parameters (what the simulator integrates, before the
            perturbations): ``None``, the task's arm (:mod:`crobot_gym.tasks`; the paper's on its
            circle), or an arm of the scenario's own (an :class:`ArmParams`, or a
            :class:`~crobot_gym.model.planar.PlanarArmParams` for more links), which keeps the
            scenario off the other tasks.
        nominal: the parameters controllers are given: ``None``, the task's arm, or its own.
        surface: the true constraint surface: ``None``, the task's, or its own.
        nominal_surface: the surface controllers are given (``None``: the true one).
        reference: ``None``, the task's reference (the paper's on its circle); :data:`TASK_RANDOM`,
            the task's seeded random one; or a reference spec of its own (see
            :mod:`crobot_gym.references`).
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
        task: the task it is on (set by :func:`crobot_gym.episodes.put_on_task`, which fills the
            task's parts in; ``None`` before, and for a scenario with parts of its own).
        variation: the scenario as it was before it was put on its task (``None`` before): what
            a scenario on the paper's circle brings to another task.

    A scenario with ``None`` parts is not yet on a task: :func:`crobot_gym.episodes.get_scenario`
    puts it on the paper's circle, ``"wall:<name>"`` on the wall, and an env puts the scenarios it
    is given on its task.
    """

    name: str
    plant: ArmParams | None = None
    nominal: ArmParams | None = None
    surface: Surface | None = None
    nominal_surface: Surface | None = None
    reference: object = None
    initial_q1: float | None = None
    initial_qd1: float = 0.0
    duration: float = 5.0
    control_period: float = 0.002
    torque_limit: float = 150.0
    perturbations: tuple = ()
    episode_seeds: tuple[int, int] | None = None
    description: str = ""
    task: str | None = None
    variation: Scenario | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"Scenario.name must be a non-empty string, got {quote(self.name)}.")
        if not isinstance(self.description, str):
            raise ValueError(f"Scenario.description must be a string, got {quote(self.description)}.")
        if not (self.task is None or isinstance(self.task, str)) or not (self.variation is None or isinstance(self.variation, Scenario)):
            raise ValueError(f"Scenario.task and Scenario.variation are set by crobot_gym.episodes.put_on_task (a task's name "
                             f"and the scenario it was), got {quote(self.task)} and a {type(self.variation).__name__}.")  # fmt: skip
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
        """A copy with some fields changed (validated again). On a scenario put on a task, a
        change of the arm, the surface or the reference makes them its own: off the task."""
        if self.variation is not None and "variation" not in changes and "task" not in changes:
            if changes.keys() & set(TASK_PARTS):
                changes = {"task": None, "variation": None, **changes}
            else:  # the same change to what it brings to another task
                kept = {k: v for k, v in changes.items() if k not in ("name", "description")}
                changes = {"variation": self.variation.replace(**kept), **changes}
        return replace(self, **changes)

    def own_parts(self) -> list[str]:
        """The parts of a task this scenario has of its own (``plant``, ``surface``...): those
        that keep it on the paper's circle, or on no task of the family."""
        own = [k for k in TASK_PARTS if getattr(self, k) is not None]
        return [k for k in own if not (k == "reference" and self.reference == TASK_RANDOM)]

    def _on_a_task(self, what: str) -> None:
        if self.plant is None or self.surface is None or self.reference is None or self.reference == TASK_RANDOM:
            raise ValueError(f"Scenario {self.name!r} is not on a task yet, so it has no {what}: "
                             f"crobot_gym.get_scenario(scenario) puts it on the paper's circle, "
                             f"crobot_gym.episodes.on_task(scenario, task) on a task of crobot_gym.tasks.")  # fmt: skip

    def true_plant(self) -> ArmParams:
        """The plant's parameters after the perturbations (what the simulator integrates)."""
        self._on_a_task("plant")
        params = self.plant
        for p in self.perturbations:
            params = p.plant(params)
        return params

    def true_surface(self) -> Surface:
        """The true surface after the perturbations."""
        self._on_a_task("surface")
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


def registered(name: str) -> Scenario:
    """The registered scenario ``name`` (a plain name: ``"test_hard"``). A name on a task
    (``"wall:test_hard"``) and a family are read by :func:`crobot_gym.episodes.get_scenario`.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    if name not in _REGISTRY:
        fam = f" Families: {', '.join(sorted(_FAMILIES))}." if _FAMILIES else ""
        raise ValueError(f"Unknown scenario {quote(name)}. Known scenarios: {', '.join(list_scenarios())}.{fam}")
    return _REGISTRY[name]()


register_scenario(
    "paper",
    lambda: Scenario(
        name="paper",
        description="Su & Stepanenko Sec. 4: exact nominal model, q1d of (34), lambda_d = 10 N/m",
    ),
)
register_scenario(
    "random_reference",
    lambda: Scenario(
        name="random_reference",
        reference=TASK_RANDOM,
        description="paper arm, seeded random smooth trajectory and force profile",
    ),
)
