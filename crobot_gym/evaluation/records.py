"""Episode records: what one evaluated episode leaves, typed, with the unit of its force figures.

An :class:`EpisodeRecord` is made where the episode ran, from its scenario (so a wall loaded from
a file says ``N`` and the paper's circle ``N/m``), and everything downstream (statistics, tables,
the report, ``metrics.json``) reads the unit from it instead of looking the scenario up by name.

It is also a read-only mapping of its keys in file order (``record["cost"]``,
``record.get("force_unit")``, ``dict(record)``), the shape ``metrics.json`` and ``metrics.csv``
hold, so that code written for the records' earlier dicts reads it unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

from crobot_gym.episodes import force_unit as scenario_force_unit

#: A record's keys before its metrics, and after them (the metrics are those of
#: :data:`crobot_gym.metrics.METRICS` the episode was scored with, in their order).
HEAD = ("controller", "scenario", "seed", "backend")
TAIL = ("compute_us_per_step", "steps", "terminated", "termination", "force_unit", "off_task")
#: What a record read from a file must hold at least.
REQUIRED = (*HEAD, "cost")
#: The force unit of a record read from a ``metrics.json`` older than ``force_unit`` whose
#: scenario is not registered under its name (its surface is not known).
UNKNOWN_UNIT = "unit unknown"


@dataclass(frozen=True, eq=False)
class EpisodeRecord(Mapping):
    """One episode of one policy on one scenario, seed and backend.

    Attributes:
        controller: the policy's name.
        scenario: the scenario's name (``"wall:test_hard"``).
        seed: the episode seed.
        backend: the evaluation backend (``analytic``, ``mujoco``, ``mujoco_contact``).
        metrics: every metric of :data:`crobot_gym.metrics.METRICS`, by name (NaN where undefined).
        force_unit: the unit of ``lambda`` and of the force metrics on the scenario's surface
            (``Surface.force_unit``: ``N/m`` on a circle, ``N`` on a wall).
        compute_us_per_step: the policy's compute time per step [µs].
        steps: steps the episode lived.
        terminated: whether it ended early; ``termination`` says why (``None`` otherwise).
        force_unit: the unit of ``lambda`` and of the force metrics on the scenario's surface
            (``Surface.force_unit``: ``N/m`` on a circle, ``N`` on a wall).
        off_task: the policy ran on a task it was not trained for.
    """

    controller: str
    scenario: str
    seed: int
    backend: str
    metrics: dict
    force_unit: str
    compute_us_per_step: float = float("nan")
    steps: int = 0
    terminated: bool = False
    termination: str | None = None
    off_task: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.force_unit, str) and self.force_unit):
            raise ValueError(f"EpisodeRecord.force_unit must be a non-empty string (the surface's unit), got {self.force_unit!r}.")
        clash = set(self.metrics) & {f.name for f in fields(self)}
        if clash:
            raise ValueError(f"EpisodeRecord.metrics may not be named like the record's fields: {sorted(clash)}.")

    def __getattr__(self, name: str):  # a metric as an attribute: record.cost
        if name != "metrics" and not name.startswith("__"):
            metrics = self.__dict__.get("metrics")
            if metrics is not None and name in metrics:
                return metrics[name]
        raise AttributeError(f"EpisodeRecord has no field or metric {name!r}")

    # ------------------------------------------------------------------ the mapping of its keys
    def __getitem__(self, key: str):
        if key in self.metrics:
            return self.metrics[key]
        if key in HEAD or key in TAIL:
            return getattr(self, key)
        raise KeyError(key)

    def __iter__(self):
        yield from HEAD
        yield from self.metrics
        yield from TAIL

    def __len__(self) -> int:
        return len(HEAD) + len(self.metrics) + len(TAIL)

    def __repr__(self) -> str:
        return (f"EpisodeRecord({self.controller!r}, {self.scenario!r}, seed={self.seed}, backend={self.backend!r}, "
                f"cost={self.metrics.get('cost', float('nan')):.6g} [{self.force_unit}])")  # fmt: skip

    def to_dict(self) -> dict:
        """The record as ``metrics.json`` holds it: one flat dict in file order."""
        return dict(self.items())

    def with_off_task(self, off_task: bool) -> EpisodeRecord:
        """A copy that says whether its policy ran off its task."""
        return replace(self, off_task=bool(off_task))

    @classmethod
    def from_dict(cls, d: Mapping, source: str = "a record") -> EpisodeRecord:
        """A record from its flat dict (a line of ``metrics.json``; JSON's ``null`` for an
        undefined metric reads as NaN). ``ValueError`` names a missing key. A record written before
        records carried ``force_unit`` takes its registered scenario's (:data:`UNKNOWN_UNIT` where
        the name is not registered): the one place a unit is looked up by name."""
        if not isinstance(d, Mapping):
            raise ValueError(f"{source} is not an episode record (a dict), got {type(d).__name__}.")
        missing = [k for k in REQUIRED if k not in d]
        if missing:
            raise ValueError(f"{source} is not an episode record: it has no {', '.join(missing)}.")
        metrics = {k: (float("nan") if v is None else v) for k, v in d.items() if k not in HEAD and k not in TAIL}
        unit = d.get("force_unit")
        if not unit:
            unit = scenario_force_unit(d["scenario"], default=UNKNOWN_UNIT)
        steps = d.get("steps", 0)
        return cls(d["controller"], d["scenario"], d["seed"], d["backend"], metrics, unit,
                   compute_us_per_step=_number(d.get("compute_us_per_step")), steps=0 if steps is None else steps,
                   terminated=bool(d.get("terminated", False)), termination=d.get("termination"),
                   off_task=bool(d.get("off_task", False)))  # fmt: skip


def _number(v) -> float:
    return float("nan") if v is None else float(v)

