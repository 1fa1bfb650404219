"""Desired trajectories ``q1d(t)`` and force references ``lambda_d(t)``.

A *reference spec* has ``sample(rng, duration)`` returning a *reference*: a callable
``t -> (q1d [rad], q1d' [rad/s], q1d'' [rad/s^2], lambda_d [N/m])``. Deterministic specs (the
paper's) return themselves; random ones draw everything from ``rng`` (the env passes its
``np_random``), so the same seed gives the same reference.

- :class:`Reference` pairs a joint trajectory with a force profile (each a spec of its own);
- :class:`UserReference` wraps a callable, :class:`ArrayReference` interpolates arrays.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.model.params import is_real, quote

RefSample = tuple[float, float, float, float]
#: Draws a random trajectory makes for one waypoint before it gives up with a message.
MAX_DRAWS = 100_000


def _finite(owner: str, **values) -> None:
    for name, v in values.items():
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise ValueError(f"{owner}.{name} must be finite, got {v!r}.")


#: Largest magnitude of any number of a reference (an angle in rad, a time in s, a force in N):
#: a force of 1e308 N would give an infinite reward, and nothing physical is near this bound.
MAX_REFERENCE_VALUE = 1e6
#: A spec field's annotation -> what it must hold: a finite real number, or a sequence of them.
_NUMBER_TYPES = {"float": "number", "int": "number", "float | None": "number or None",
                 "tuple[float, float]": "pair", "tuple[float, ...]": "numbers"}  # fmt: skip


def check_fields(spec) -> None:
    """Every number field of a reference spec (by its annotation) is a finite real number (not a
    bool, a string or NaN), every pair a pair of them: a spec read from a YAML file whose
    ``frequency: x`` or ``start: 5.6e16`` (PyYAML reads that as a string) would fail only once
    episodes run is refused where it is built, with the field's name."""
    from dataclasses import fields

    owner = type(spec).__name__
    for f in fields(spec):
        kind = _NUMBER_TYPES.get(str(f.type))
        if kind is None:
            continue
        value = getattr(spec, f.name)
        if kind == "number or None" and value is None:
            continue
        if kind in ("number", "number or None"):
            ok = is_real(value) and math.isfinite(value) and abs(value) <= MAX_REFERENCE_VALUE
        else:
            ok = isinstance(value, (tuple, list)) and all(is_real(v) and math.isfinite(v) and abs(v) <= MAX_REFERENCE_VALUE
                                                          for v in value)  # fmt: skip
            ok = ok and (kind != "pair" or len(value) == 2)
            if ok:
                object.__setattr__(spec, f.name, tuple(value))
        if not ok:
            what = {"number": "a finite number", "number or None": "a finite number or null",
                    "pair": "a pair of finite numbers [low, high]", "numbers": "a list of finite numbers"}[kind]  # fmt: skip
            values = value if isinstance(value, (tuple, list)) else [value]
            if all(is_real(v) and math.isfinite(v) for v in values) and (kind != "pair" or len(values) == 2):
                raise ValueError(f"{owner}.{f.name} must be at most {MAX_REFERENCE_VALUE:g} in magnitude, got {quote(value)}.")
            hint = ""
            if isinstance(value, str):
                try:
                    float(value)
                    hint = " (YAML reads a number like 5.6e16, with no dot, as text: write 5.6e+16)"
                except ValueError:
                    pass
            raise ValueError(f"{owner}.{f.name} must be {what}, got {quote(value)}{hint}.")


# =============================================================== joint trajectories
@dataclass(frozen=True)
class PaperTrajectory:
    """The paper's (34), read as in docs/reproducing-the-paper.md (Slotine & Sastry's two-link example).

    ``q1d(t) = start + amplitude (1 - cos(omega t))`` for ``t <= switch_time``, then held at its
    final value (``-90 + 105 = 15 deg``). ``switch_time=None`` means ``pi / omega`` (about
    2.493 s, where the velocity is zero: the paper prints 2.5 s).

    Attributes:
        start: initial angle [rad] (``-90 deg``).
        amplitude: half the travel [rad] (``52.5 deg``).
        omega: angular frequency [rad/s] (``1.26``).
        switch_time: end of the cosine branch [s] (``None``: ``pi / omega``).
    """

    start: float = math.radians(-90.0)
    amplitude: float = math.radians(52.5)
    omega: float = 1.26
    switch_time: float | None = None

    def __post_init__(self) -> None:
        check_fields(self)
        _finite("PaperTrajectory", start=self.start, amplitude=self.amplitude, omega=self.omega)
        if self.omega <= 0:
            raise ValueError(f"PaperTrajectory.omega must be > 0 [rad/s], got {self.omega}.")

    def sample(self, rng: np.random.Generator, duration: float) -> PaperTrajectory:
        return self

    def _t_switch(self) -> float:
        return math.pi / self.omega if self.switch_time is None else self.switch_time

    def __call__(self, t: float) -> tuple[float, float, float]:
        ts = self._t_switch()
        tt = min(t, ts)
        a, w = self.amplitude, self.omega
        pos = self.start + a * (1.0 - math.cos(w * tt))
        if t > ts:
            return pos, 0.0, 0.0
        return pos, a * w * math.sin(w * t), a * w * w * math.cos(w * t)

    def table(self, t: np.ndarray) -> np.ndarray:
        """``(T, 3)``: position, velocity, acceleration at the times ``t``, as ``__call__`` gives them."""
        ts = self._t_switch()
        a, w = self.amplitude, self.omega
        pos = self.start + a * (1.0 - np.cos(w * np.minimum(t, ts)))
        on = t <= ts
        return np.column_stack([pos, np.where(on, a * w * np.sin(w * t), 0.0), np.where(on, a * w * w * np.cos(w * t), 0.0)])


@dataclass(frozen=True)
class WaypointTrajectory:
    """Rest-to-rest quintic (minimum-jerk) segments through waypoints, holding after the last.

    Attributes:
        times: knot times [s], strictly increasing, starting at 0.
        positions: angles at the knots [rad].
    """

    times: tuple[float, ...]
    positions: tuple[float, ...]

    def __post_init__(self) -> None:
        t, p = tuple(map(float, self.times)), tuple(map(float, self.positions))
        if len(t) != len(p) or len(t) < 1:
            raise ValueError("WaypointTrajectory needs as many times as positions (at least one).")
        _finite("WaypointTrajectory", times=t, positions=p)
        if t[0] != 0.0 or any(b <= a for a, b in zip(t, t[1:])):
            raise ValueError("WaypointTrajectory.times must start at 0 and strictly increase.")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)

    def sample(self, rng: np.random.Generator, duration: float) -> WaypointTrajectory:
        return self

    def __call__(self, t: float) -> tuple[float, float, float]:
        ts, ps = self.times, self.positions
        i = bisect.bisect_right(ts, t) - 1
        if i >= len(ts) - 1:
            return ps[-1], 0.0, 0.0
        i = max(i, 0)
        T = ts[i + 1] - ts[i]
        s = min(max((t - ts[i]) / T, 0.0), 1.0)
        d = ps[i + 1] - ps[i]
        s2, s3 = s * s, s * s * s
        pos = ps[i] + d * s3 * (10.0 - 15.0 * s + 6.0 * s2)
        vel = d * 30.0 * s2 * (1.0 - s) ** 2 / T
        acc = d * 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / (T * T)
        return pos, vel, acc

    def table(self, t: np.ndarray) -> np.ndarray:
        """``(T, 3)``: position, velocity, acceleration at the times ``t``, as ``__call__`` gives them."""
        ts, ps = np.asarray(self.times), np.asarray(self.positions)
        if len(ts) == 1:
            return np.column_stack([np.full(len(t), ps[0]), np.zeros(len(t)), np.zeros(len(t))])
        i = np.searchsorted(ts, t, side="right") - 1
        hold = i >= len(ts) - 1
        i = np.clip(i, 0, len(ts) - 2)
        T = ts[i + 1] - ts[i]
        s = np.clip((t - ts[i]) / T, 0.0, 1.0)
        d = ps[i + 1] - ps[i]
        s2, s3 = s * s, s * s * s
        pos = ps[i] + d * s3 * (10.0 - 15.0 * s + 6.0 * s2)
        vel = d * 30.0 * s2 * (1.0 - s) ** 2 / T
        acc = d * 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) / (T * T)
        return np.column_stack([np.where(hold, ps[-1], pos), np.where(hold, 0.0, vel), np.where(hold, 0.0, acc)])


@dataclass(frozen=True)
class RandomTrajectory:
    """Seeded smooth random joint trajectories: minimum-jerk moves between random waypoints.

    Each move goes from rest to rest in the time that keeps ``|q1d'| <= max_velocity`` and
    ``|q1d''| <= max_acceleration`` (peak values of a quintic: ``1.875 d/T``, ``5.774 d/T^2``),
    and may be followed by a random hold. Every waypoint lies in ``q1_range``.

    Attributes:
        q1_range: interval of angles [rad] the trajectory stays in (default: the paper's
            ``[-90, 15] deg``; any interval of the circle is reachable for a centred circle).
        max_velocity: bound on the speed [rad/s].
        max_acceleration: bound on the acceleration [rad/s^2].
        min_move: smallest travel of one move [rad].
        hold_range: interval of hold times after each move [s].
        min_duration: shortest move [s].
    """

    q1_range: tuple[float, float] = (math.radians(-90.0), math.radians(15.0))
    max_velocity: float = 1.2
    max_acceleration: float = 3.0
    min_move: float = math.radians(10.0)
    hold_range: tuple[float, float] = (0.0, 0.5)
    min_duration: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self)
        lo, hi = self.q1_range
        if not lo < hi:
            raise ValueError(f"RandomTrajectory.q1_range must be (low, high) with low < high, got {self.q1_range}.")
        if self.max_velocity <= 0 or self.max_acceleration <= 0:
            raise ValueError("RandomTrajectory.max_velocity and max_acceleration must be > 0.")
        if not 0 <= self.min_move < 0.5 * (hi - lo):
            raise ValueError(f"RandomTrajectory.min_move must be >= 0 and less than half of q1_range's width "
                             f"({0.5 * (hi - lo):.4g} rad), so that every waypoint has a next one; got {quote(self.min_move)}.")  # fmt: skip
        hold_lo, hold_hi = self.hold_range
        if not 0 <= hold_lo <= hold_hi:
            raise ValueError(f"RandomTrajectory.hold_range must be (low, high) with 0 <= low <= high, got {self.hold_range}.")

    def sample(self, rng: np.random.Generator, duration: float) -> WaypointTrajectory:
        lo, hi = self.q1_range
        times, positions = [0.0], [float(rng.uniform(lo, hi))]
        while times[-1] < duration:
            for _ in range(MAX_DRAWS):
                nxt = float(rng.uniform(lo, hi))
                if abs(nxt - positions[-1]) >= self.min_move:
                    break
            else:
                raise ValueError(f"RandomTrajectory: no waypoint {self.min_move:.4g} rad from {positions[-1]:.4g} in "
                                 f"{MAX_DRAWS} draws of q1_range {self.q1_range}; make min_move smaller.")  # fmt: skip
            d = abs(nxt - positions[-1])
            T = max(self.min_duration, 1.875 * d / self.max_velocity, math.sqrt(5.7735 * d / self.max_acceleration))
            times.append(times[-1] + T)
            positions.append(nxt)
            hold = float(rng.uniform(*self.hold_range))
            if hold > 0:
                times.append(times[-1] + hold)
                positions.append(nxt)
        return WaypointTrajectory(tuple(times), tuple(positions))


# ==================================================================== force profiles
@dataclass(frozen=True)
class ConstantForce:
    """``lambda_d(t) = value`` [N/m] (the paper: 10)."""

    value: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self)

    def sample(self, rng, duration):
        return self

    def __call__(self, t: float) -> float:
        return self.value

    def table(self, t: np.ndarray) -> np.ndarray:
        return np.full(len(t), float(self.value))


@dataclass(frozen=True)
class StepForce:
    """Piecewise-constant ``lambda_d``: ``initial`` [N/m], then ``values[i]`` from ``times[i]`` [s]."""

    initial: float = 10.0
    times: tuple[float, ...] = (2.0,)
    values: tuple[float, ...] = (15.0,)

    def __post_init__(self) -> None:
        check_fields(self)
        if len(self.times) != len(self.values):
            raise ValueError("StepForce needs as many times as values.")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError("StepForce.times must strictly increase.")

    def sample(self, rng, duration):
        return self

    def __call__(self, t: float) -> float:
        i = bisect.bisect_right(self.times, t)
        return self.initial if i == 0 else self.values[i - 1]

    def table(self, t: np.ndarray) -> np.ndarray:
        levels = np.array([self.initial, *self.values], dtype=float)
        return levels[np.searchsorted(np.asarray(self.times, float), t, side="right")]


@dataclass(frozen=True)
class RampForce:
    """``lambda_d`` ramps linearly from ``start_value`` at ``t_start`` to ``end_value`` at ``t_end``."""

    start_value: float = 5.0
    end_value: float = 15.0
    t_start: float = 1.0
    t_end: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.t_end > self.t_start:
            raise ValueError("RampForce needs t_end > t_start.")

    def sample(self, rng, duration):
        return self

    def __call__(self, t: float) -> float:
        s = min(max((t - self.t_start) / (self.t_end - self.t_start), 0.0), 1.0)
        return self.start_value + s * (self.end_value - self.start_value)

    def table(self, t: np.ndarray) -> np.ndarray:
        s = np.clip((t - self.t_start) / (self.t_end - self.t_start), 0.0, 1.0)
        return self.start_value + s * (self.end_value - self.start_value)


@dataclass(frozen=True)
class SineForce:
    """``lambda_d = mean + amplitude sin(2 pi frequency t + phase)`` [N/m]."""

    mean: float = 10.0
    amplitude: float = 3.0
    frequency: float = 0.5
    phase: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self)

    def sample(self, rng, duration):
        return self

    def __call__(self, t: float) -> float:
        return self.mean + self.amplitude * math.sin(2.0 * math.pi * self.frequency * t + self.phase)

    def table(self, t: np.ndarray) -> np.ndarray:
        return self.mean + self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)


@dataclass(frozen=True)
class RandomForce:
    """Seeded random force profile: one of ``kinds``, with levels in ``value_range`` [N/m].

    ``constant``: one level; ``steps``: up to ``max_steps`` random steps at random times;
    ``ramps``: a ramp between two levels; ``sine``: a sinusoid of frequency in
    ``frequency_range`` [Hz] that stays inside ``value_range``.
    """

    kinds: tuple[str, ...] = ("constant", "steps", "ramps", "sine")
    value_range: tuple[float, float] = (5.0, 15.0)
    max_steps: int = 3
    frequency_range: tuple[float, float] = (0.2, 1.0)

    _KINDS = ("constant", "steps", "ramps", "sine")

    def __post_init__(self) -> None:
        check_fields(self)
        bad = [k for k in self.kinds if k not in self._KINDS]
        if bad or not self.kinds:
            raise ValueError(f"RandomForce.kinds must be a non-empty subset of {self._KINDS}, got {self.kinds}.")
        lo, hi = self.value_range
        if not lo < hi:
            raise ValueError(f"RandomForce.value_range must be (low, high) with low < high, got {self.value_range}.")

    def sample(self, rng: np.random.Generator, duration: float):
        lo, hi = self.value_range
        kind = self.kinds[int(rng.integers(len(self.kinds)))]
        level = lambda: float(rng.uniform(lo, hi))  # noqa: E731
        if kind == "constant":
            return ConstantForce(level())
        if kind == "steps":
            n = int(rng.integers(1, self.max_steps + 1))
            times = tuple(sorted(float(x) for x in rng.uniform(0.1 * duration, 0.9 * duration, n)))
            return StepForce(level(), times, tuple(level() for _ in range(n)))
        if kind == "ramps":
            t0 = float(rng.uniform(0.0, 0.5 * duration))
            return RampForce(level(), level(), t0, t0 + float(rng.uniform(0.2, 0.5)) * duration)
        amp = float(rng.uniform(0.0, 0.5 * (hi - lo)))
        return SineForce(float(rng.uniform(lo + amp, hi - amp)), amp, float(rng.uniform(*self.frequency_range)), float(rng.uniform(0, 2 * math.pi)))


# ======================================================================= references
@dataclass(frozen=True)
class Reference:
    """A joint trajectory spec and a force spec; the default is the paper's (34)."""

    trajectory: object = field(default_factory=PaperTrajectory)
    force: object = field(default_factory=ConstantForce)

    def sample(self, rng: np.random.Generator, duration: float) -> _Sampled:
        return _Sampled(self.trajectory.sample(rng, duration), self.force.sample(rng, duration))


@dataclass(frozen=True)
class _Sampled:
    trajectory: Callable[[float], tuple[float, float, float]]
    force: Callable[[float], float]

    def __call__(self, t: float) -> RefSample:
        pos, vel, acc = self.trajectory(t)
        return pos, vel, acc, self.force(t)

    def table(self, t: np.ndarray) -> np.ndarray:
        traj = self.trajectory.table(t) if hasattr(self.trajectory, "table") else np.array([self.trajectory(x) for x in t])
        force = self.force.table(t) if hasattr(self.force, "table") else np.array([self.force(x) for x in t])
        return np.column_stack([traj, force])


@dataclass(frozen=True)
class JointReference:
    """A reference for ``k`` free joints (an arm of more than two links): one trajectory spec per
    free joint (any of :class:`PaperTrajectory`, :class:`RandomTrajectory`,
    :class:`WaypointTrajectory`), sampled in that order, and one force spec.

    Sampled, it gives ``(q1d_1..k, q1d'_1..k, q1d''_1..k, lambda_d)`` (``3k + 1`` values, the
    reference part of the observation); with ``k = 1`` that is :class:`Reference`'s four.
    """

    trajectories: tuple
    force: object = field(default_factory=ConstantForce)

    def __post_init__(self) -> None:
        if not (isinstance(self.trajectories, tuple) and self.trajectories
                and all(hasattr(t, "sample") for t in self.trajectories)):  # fmt: skip
            raise ValueError(f"JointReference.trajectories must be a non-empty tuple of trajectory specs (one per free "
                             f"joint), got {self.trajectories!r}.")  # fmt: skip

    @property
    def k(self) -> int:
        return len(self.trajectories)

    def sample(self, rng: np.random.Generator, duration: float) -> _SampledJoints:
        return _SampledJoints(tuple(t.sample(rng, duration) for t in self.trajectories), self.force.sample(rng, duration))


@dataclass(frozen=True)
class _SampledJoints:
    trajectories: tuple
    force: Callable[[float], float]

    def __call__(self, t: float) -> tuple[float, ...]:
        rows = [tr(t) for tr in self.trajectories]
        return (*(r[0] for r in rows), *(r[1] for r in rows), *(r[2] for r in rows), self.force(t))

    def table(self, t: np.ndarray) -> np.ndarray:
        trajs = [_Sampled(tr, self.force).table(t) for tr in self.trajectories]  # (T, 4) each
        return np.column_stack([*(x[:, 0] for x in trajs), *(x[:, 1] for x in trajs), *(x[:, 2] for x in trajs),
                                trajs[0][:, 3]])  # fmt: skip


@dataclass(frozen=True)
class UserReference:
    """A user callable ``t -> (q1d, q1d', q1d'', lambda_d)`` in rad, rad/s, rad/s^2, N/m.

    The values must be consistent (the velocity the derivative of the position...): the env
    does not differentiate for you. Non-finite values raise ``ValueError`` when evaluated.
    """

    fn: Callable[[float], Sequence[float]]

    def sample(self, rng, duration) -> UserReference:
        return self

    def __call__(self, t: float) -> RefSample:
        out = tuple(float(v) for v in self.fn(t))
        if len(out) != 4 or not all(math.isfinite(v) and abs(v) <= MAX_REFERENCE_VALUE for v in out):
            raise ValueError(
                f"UserReference callable must return 4 finite numbers (q1d, q1d', q1d'', lambda_d) of magnitude at "
                f"most {MAX_REFERENCE_VALUE:g} at t={t}, got {quote(out)}."
            )
        return out  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class ArrayReference:
    """Reference given as samples, linearly interpolated (held beyond the last time).

    Args:
        t: sample times [s], strictly increasing, shape ``(T,)``.
        q1d, qd1d, qdd1d, lambda_d: samples of the same shape (rad, rad/s, rad/s^2, N/m).
    """

    t: np.ndarray
    q1d: np.ndarray
    qd1d: np.ndarray
    qdd1d: np.ndarray
    lambda_d: np.ndarray

    def __post_init__(self) -> None:
        arrays = {k: np.asarray(getattr(self, k), dtype=float) for k in ("t", "q1d", "qd1d", "qdd1d", "lambda_d")}
        shape = arrays["t"].shape
        if len(shape) != 1 or shape[0] < 2:
            raise ValueError("ArrayReference.t must be a 1-D array of at least two times.")
        for k, a in arrays.items():
            if a.shape != shape:
                raise ValueError(f"ArrayReference.{k} has shape {a.shape}; every array must have shape {shape} like t.")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"ArrayReference.{k} contains non-finite values.")
            if np.any(np.abs(a) > MAX_REFERENCE_VALUE):
                raise ValueError(f"ArrayReference.{k} holds values of magnitude over {MAX_REFERENCE_VALUE:g}.")
            object.__setattr__(self, k, a)
        if np.any(np.diff(arrays["t"]) <= 0):
            raise ValueError("ArrayReference.t must strictly increase.")

    def sample(self, rng, duration) -> ArrayReference:
        return self

    def __call__(self, t: float) -> RefSample:
        return tuple(float(np.interp(t, self.t, getattr(self, k))) for k in ("q1d", "qd1d", "qdd1d", "lambda_d"))  # type: ignore[return-value]

    def table(self, t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, self.t, getattr(self, k)) for k in ("q1d", "qd1d", "qdd1d", "lambda_d")])


def reference_table(ref, times: np.ndarray) -> np.ndarray:
    """``(T, 4)`` (``(T, 3k + 1)`` for a :class:`JointReference`): a sampled reference at the
    times ``times`` (vectorised where the reference has a ``table`` method, else one call per
    time); row ``j`` equals ``ref(times[j])``."""
    times = np.asarray(times, dtype=float)
    if hasattr(ref, "table"):
        return np.asarray(ref.table(times), dtype=float).reshape(len(times), -1)
    return np.array([ref(x) for x in times], dtype=float).reshape(len(times), -1)


def paper_reference() -> Reference:
    """The paper's reference: (34) and ``lambda_d = 10 N/m``."""
    return Reference(PaperTrajectory(), ConstantForce(10.0))


def random_reference() -> Reference:
    """Seeded random joint trajectory and force profile (see :class:`RandomTrajectory`, :class:`RandomForce`)."""
    return Reference(RandomTrajectory(), RandomForce())


#: Named reference families.
REFERENCES = {
    "paper": paper_reference,
    "random": random_reference,
    # Slow, small moves: half the paper's peak speed, around the middle of its arc.
    "random_slow": lambda: Reference(
        RandomTrajectory(q1_range=(math.radians(-70.0), math.radians(-5.0)), max_velocity=0.6, max_acceleration=1.5),
        RandomForce(value_range=(7.0, 13.0)),
    ),
    # Fast, large moves over a wider arc: about twice the paper's peak speed.
    "random_fast": lambda: Reference(
        RandomTrajectory(q1_range=(math.radians(-120.0), math.radians(45.0)), max_velocity=2.5, max_acceleration=8.0),
        RandomForce(value_range=(4.0, 18.0)),
    ),
    "paper_force_steps": lambda: Reference(PaperTrajectory(), StepForce(10.0, (1.5, 3.0), (15.0, 7.0))),
    "paper_force_ramps": lambda: Reference(PaperTrajectory(), RampForce(5.0, 15.0, 1.0, 3.0)),
}


def as_reference_spec(ref) -> object:
    """Accept a spec (has ``sample``), a callable (wrapped in :class:`UserReference`) or a
    name of :data:`REFERENCES`."""
    if isinstance(ref, str):
        if ref not in REFERENCES:
            raise ValueError(f"Unknown reference {ref!r}; known names: {sorted(REFERENCES)}.")
        return REFERENCES[ref]()
    if hasattr(ref, "sample"):
        return ref
    if callable(ref):
        return UserReference(ref)
    raise TypeError(
        "reference must be a reference spec (with .sample(rng, duration)), a callable "
        f"t -> (q1d, q1d', q1d'', lambda_d), or 'paper'/'random'; got {type(ref).__name__}."
    )
