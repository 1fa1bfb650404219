"""Perturbations: small composable pieces that make the plant differ from what controllers know.

Each perturbation is a frozen dataclass (its parameters, with units) and acts through one or
more of four hooks, all no-ops by default:

- ``plant(params)`` / ``surface(circle)`` / ``mujoco(mj)``: change the *plant* at construction
  (never the nominal model the controllers are given);
- ``runtime(n, dt, duration, joints=2)`` returns the per-episode state of ``n`` arms of
  ``joints`` joints (``None`` for a perturbation that only changes the plant).
  ``runtime.reset(i, rng)`` starts arm ``i``'s episode (its random draws come from ``rng``, a
  generator derived from the episode seed); then
  - ``actuate(idx, k, u)`` maps the commanded torque to the applied one (once per control period),
  - ``torque(idx, t, q, qd)`` adds a torque on the plant, evaluated inside the integrator (every
    RK4 stage on the analytic backend, every physics step on MuJoCo): ``q`` and ``qd`` are
    sequences of one value per joint, the result a tuple of one torque per joint,
  - ``sense(idx, k, m)`` maps the true measurement ``m = [q, q', lambda]`` (``[q1, q2, q1', q2',
    lambda]`` on the two-link arm) to what the sensors report.

``idx`` is one arm's index (an ``int``: values are scalars, ``u`` is ``(joints,)``, ``m`` is
``(2 joints + 1,)``) or an index array (values batched along the first axis): the single env and
the batched env run the same code. ``k`` is the arm's step count (0 at reset), ``t`` its time.

**Per-joint values on longer arms.** Values given per joint (friction, disturbance torques,
rotor inertias, mass and length scales) are written for the paper's two joints; on an arm with
more joints the last value holds for every further joint (``(5.0, 1.0)`` is ``(5.0, 1.0, 1.0)``
on three links), and a single number holds for all of them. On a
:class:`~crobot_gym.model.planar.PlanarArmParams` arm, :class:`MassMismatch`'s ``m2_scale`` (and
:class:`LengthMismatch`'s ``l2_scale``) scales every link after the first, and the
:class:`Payload` adds to the last tip's mass, the end-effector's.

The env composes them in the order given. Metrics and rewards use the true signals.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace

import numpy as np

from crobot_gym.model.params import ArmParams
from crobot_gym.model.planar import PlanarArmParams
from crobot_gym.model.surfaces import Surface


class Runtime:
    """Per-episode state of one perturbation for ``n`` arms; the default passes everything through.

    The ``has_*`` flags say which hooks do something, so the env can skip the others.
    """

    has_actuate = has_torque = has_sense = False
    time_only = False  #: its torque depends on time alone (not on the state)

    def __init__(self, n: int, dt: float, duration: float, joints: int = 2):
        self.n, self.dt, self.duration, self.joints = n, dt, duration, joints

    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Start arm ``i``'s episode."""

    def actuate(self, idx, k, u):
        return u

    def torque(self, idx, t, q, qd):
        return (0.0,) * self.joints

    def sense(self, idx, k, m):
        return m

    @classmethod
    def stacked(cls, parts: list, n: int):
        """This kind's torque on a batch of ``n`` arms drawn from several members at once, or None
        (then the members' torques run one by one). ``parts``: ``(runtime, positions, idx)`` for
        each member that has it: its runtime, where its arms sit in the batch, and their arm
        indices. Returns ``(t, q, qd) -> one (n,) torque per joint`` (``t`` one time per arm), each
        arm's values those of its member's :meth:`torque` (0 on arms of members without it)."""
        return None


class NormalStream:
    """Per-arm streams of standard normals of shape ``(d,)``, drawn from each arm's generator
    in chunks: the values are those of one ``rng.standard_normal(d)`` call per draw (numpy's
    generators give the same numbers in chunks), without a Python call per arm and step."""

    def __init__(self, n: int, d: int, chunk: int = 64):
        self.d, self.chunk = d, chunk
        self.rngs: list = [None] * n
        self.buf = np.zeros((n, chunk, d))
        self.pos = np.full(n, chunk, dtype=np.int64)

    def reset(self, i: int, rng: np.random.Generator) -> None:
        self.rngs[i] = rng
        self.pos[i] = self.chunk

    def _refill(self, i: int) -> None:
        self.buf[i] = self.rngs[i].standard_normal((self.chunk, self.d))
        self.pos[i] = 0

    def draw(self, idx) -> np.ndarray:
        """``(d,)`` for an int ``idx``, ``(len(idx), d)`` for an index array."""
        if isinstance(idx, (int, np.integer)):
            if self.pos[idx] >= self.chunk:
                self._refill(idx)
            p = self.pos[idx]
            self.pos[idx] = p + 1
            return self.buf[idx, p]
        pos = self.pos[idx]
        for i in idx[pos >= self.chunk]:
            self._refill(i)
        pos = self.pos[idx]
        self.pos[idx] = pos + 1
        return self.buf[idx, pos]


class Perturbation:
    """Base class; see the module docstring for the hooks."""

    kind = "perturbation"

    def plant(self, params: ArmParams) -> ArmParams:
        return params

    def surface(self, surface: Surface) -> Surface:
        return surface

    def mujoco(self, mj):
        """The MuJoCo parameters (a ``MujocoParams``: the env passes its own) this perturbation's
        episodes run with."""
        return mj

    def runtime(self, n: int, dt: float, duration: float, joints: int = 2) -> Runtime | None:
        """The per-episode state of ``n`` arms of ``joints`` joints, or ``None`` if it only changes the plant."""
        return None

    def is_static(self) -> bool:
        """True if it only changes the plant at construction (no per-step runtime)."""
        return self.runtime(1, 0.002, 1.0) is None

    def describe(self) -> str:
        vals = ", ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))
        return f"{self.kind}({vals})"


def _per_joint(value, name: str, joints: int = 2) -> tuple[float, ...]:
    """One value per joint: a number for every joint, or values for the first joints, the last
    one holding for the joints after it (see the module docstring)."""
    v = (float(value),) if np.ndim(value) == 0 else tuple(float(x) for x in value)
    if not (1 <= len(v) <= joints) or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be a number or up to {joints} finite numbers (one per joint), got {value!r}.")
    return v + (v[-1],) * (joints - len(v))


def _planar(params, masses=None, lengths=None, rotor=None):
    """``params`` (two-link or planar) with its masses, lengths or rotor inertias replaced."""
    if isinstance(params, ArmParams):
        ch = {}
        if masses is not None:
            ch.update(m1=masses[0], m2=masses[1])
        if lengths is not None:
            ch.update(l1=lengths[0], l2=lengths[1])
        if rotor is not None:
            ch.update(rotor_inertia=tuple(rotor))
        return params.replace(**ch)
    return PlanarArmParams(tuple(lengths or params.lengths), tuple(masses or params.masses), params.g,
                           tuple(rotor or params.rotor_inertia))  # fmt: skip


def _masses(params) -> tuple[float, ...]:
    return (params.m1, params.m2) if isinstance(params, ArmParams) else params.masses


def _lengths(params) -> tuple[float, ...]:
    return (params.l1, params.l2) if isinstance(params, ArmParams) else params.lengths


def _nonneg(owner: str, **values) -> None:
    for k, v in values.items():
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{owner}.{k} must be a finite number >= 0, got {v!r}.")


# ============================================================ parametric mismatch
@dataclass(frozen=True)
class Payload(Perturbation):
    """A point mass ``mass`` [kg] held at the end-effector: the plant's ``m2`` (the last tip mass) grows by it."""

    mass: float = 0.25
    kind = "payload"

    def __post_init__(self):
        _nonneg("Payload", mass=self.mass)

    def plant(self, params):
        m = _masses(params)
        return _planar(params, masses=m[:-1] + (m[-1] + self.mass,))


@dataclass(frozen=True)
class MassMismatch(Perturbation):
    """The plant's point masses are ``m1_scale * m1`` and ``m2_scale * m2``."""

    m1_scale: float = 1.0
    m2_scale: float = 1.0
    kind = "mass_mismatch"

    def plant(self, params):
        m = _masses(params)
        scale = _per_joint((self.m1_scale, self.m2_scale), "MassMismatch scales", len(m))
        return _planar(params, masses=tuple(a * b for a, b in zip(m, scale)))


@dataclass(frozen=True)
class LengthMismatch(Perturbation):
    """The plant's links are ``l1_scale * l1`` and ``l2_scale * l2`` long (the surface stays)."""

    l1_scale: float = 1.0
    l2_scale: float = 1.0
    kind = "length_mismatch"

    def plant(self, params):
        ls = _lengths(params)
        scale = _per_joint((self.l1_scale, self.l2_scale), "LengthMismatch scales", len(ls))
        return _planar(params, lengths=tuple(a * b for a, b in zip(ls, scale)))


@dataclass(frozen=True)
class RotorInertia(Perturbation):
    """Rotor inertias ``(J1, J2)`` [kg m^2] on the plant's joints, unknown to the nominal model."""

    inertia: tuple[float, float] = (0.05, 0.05)
    kind = "rotor_inertia"

    def plant(self, params):
        r = tuple(params.rotor_inertia)
        j = _per_joint(self.inertia, "RotorInertia.inertia", len(r))
        return _planar(params, rotor=tuple(a + b for a, b in zip(r, j)))


@dataclass(frozen=True)
class RadiusError(Perturbation):
    """The true surface lies ``delta`` [m] further out along its normal than the nominal one
    (a circle's radius is ``delta`` larger, a wall ``delta`` further from its material):
    :meth:`~crobot_gym.model.surfaces.Surface.moved`."""

    delta: float = 0.01
    kind = "radius_error"

    def surface(self, surface):
        return surface.moved(self.delta)


@dataclass(frozen=True)
class ContactProperties(Perturbation):
    """Drum contact of the MuJoCo ``contact`` surface (no effect on the other backends).

    Attributes: stiffness, damping (MuJoCo's direct solref, see ``MujocoParams``), friction
    (sliding coefficient); ``None`` keeps the backend's value.
    """

    stiffness: float | None = None
    damping: float | None = None
    friction: float | None = None
    kind = "contact_properties"

    def mujoco(self, mj):
        changes = {"contact_stiffness": self.stiffness, "contact_damping": self.damping, "friction": self.friction}
        return replace(mj, **{k: v for k, v in changes.items() if v is not None})


# ======================================================= torques on the plant
def _where(cond, a, b):
    """``a if cond else b`` for a bool or, elementwise, a bool array."""
    if isinstance(cond, (bool, np.bool_)):
        return a if cond else b
    return np.where(cond, a, b)


@dataclass(frozen=True)
class JointFriction(Perturbation):
    """Viscous and Coulomb joint friction missing from the nominal model:
    ``tau_i = -viscous_i q_i' - coulomb_i tanh(q_i' / smoothing)``.

    Attributes:
        viscous: ``b`` per joint [N m s/rad] (a number means both joints).
        coulomb: ``F_c`` per joint [N m].
        smoothing: velocity [rad/s] of the tanh that smooths the Coulomb sign (0.01).
    """

    viscous: float | tuple[float, float] = 0.2
    coulomb: float | tuple[float, float] = 0.5
    smoothing: float = 0.01
    kind = "friction"

    def __post_init__(self):
        b, c = _per_joint(self.viscous, "JointFriction.viscous", 32), _per_joint(self.coulomb, "JointFriction.coulomb", 32)
        _nonneg("JointFriction", **{f"viscous{i + 1}": v for i, v in enumerate(b) if i < np.size(self.viscous)},
                **{f"coulomb{i + 1}": v for i, v in enumerate(c) if i < np.size(self.coulomb)})  # fmt: skip
        if not self.smoothing > 0:
            raise ValueError("JointFriction.smoothing must be > 0 [rad/s].")

    def runtime(self, n, dt, duration, joints=2):
        return _Friction(self, n, dt, duration, joints)


class _Friction(Runtime):
    has_torque = True

    def __init__(self, p: JointFriction, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.bc = tuple(zip(_per_joint(p.viscous, "JointFriction.viscous", joints),
                            _per_joint(p.coulomb, "JointFriction.coulomb", joints)))  # fmt: skip
        self.v = p.smoothing

    def torque(self, idx, t, q, qd):
        tanh = math.tanh if isinstance(qd[0], float) else np.tanh
        v = self.v
        if self.joints == 2:  # the paper's arm, unrolled (inside the integrator: every RK4 stage)
            (b1, c1), (b2, c2) = self.bc
            w1, w2 = qd
            return -b1 * w1 - c1 * tanh(w1 / v), -b2 * w2 - c2 * tanh(w2 / v)
        return [-b * w - c * tanh(w / v) for (b, c), w in zip(self.bc, qd)]

    @classmethod
    def stacked(cls, parts, n):
        joints = parts[0][0].joints
        b, c, v = np.zeros((joints, n)), np.zeros((joints, n)), np.ones(n)
        for rt, j, _ in parts:
            for d, (bd, cd) in enumerate(rt.bc):
                b[d, j], c[d, j] = bd, cd
            v[j] = rt.v
        return lambda t, q, qd: [-bd * w - cd * np.tanh(w / v) for bd, cd, w in zip(b, c, qd)]


@dataclass(frozen=True)
class StepDisturbance(Perturbation):
    """External torque ``torque`` [N m] (per joint) acting from ``t_start`` to ``t_end`` [s]."""

    torque: tuple[float, float] = (3.0, 0.0)
    t_start: float = 1.5
    t_end: float = math.inf
    kind = "step_disturbance"

    def runtime(self, n, dt, duration, joints=2):
        return _Step(self, n, dt, duration, joints)


class _Step(Runtime):
    has_torque = True
    time_only = True

    def __init__(self, p: StepDisturbance, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.a = _per_joint(p.torque, "StepDisturbance.torque", joints)
        self.t0, self.t1 = p.t_start, p.t_end

    def torque(self, idx, t, q, qd):
        on = (self.t0 <= t) & (t < self.t1)
        return [_where(on, a, 0.0) for a in self.a]

    @classmethod
    def stacked(cls, parts, n):
        a, t0, t1 = np.zeros((parts[0][0].joints, n)), np.full(n, np.inf), np.full(n, np.inf)
        for rt, j, _ in parts:
            a[:, j] = np.asarray(rt.a)[:, None]
            t0[j], t1[j] = rt.t0, rt.t1

        def torque(t, q, qd):
            on = (t0 <= t) & (t < t1)
            return [np.where(on, ad, 0.0) for ad in a]

        return torque


@dataclass(frozen=True)
class ImpulseDisturbance(Perturbation):
    """Short torque pulses of ``torque`` [N m] lasting ``width`` [s].

    ``times`` [s] fixes when; with ``times=None``, ``count`` pulses at times drawn from the
    episode seed in ``[0.1, 0.9] duration``, each with a random sign. Where pulses overlap, the
    first one acts.
    """

    torque: tuple[float, float] = (10.0, 0.0)
    width: float = 0.02
    times: tuple[float, ...] | None = None
    count: int = 2
    kind = "impulse_disturbance"

    def runtime(self, n, dt, duration, joints=2):
        return _Impulse(self, n, dt, duration, joints)


class _Impulse(Runtime):
    has_torque = True
    time_only = True

    def __init__(self, p: ImpulseDisturbance, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.p = p
        self.a = _per_joint(p.torque, "ImpulseDisturbance.torque", joints)
        m = p.count if p.times is None else len(p.times)
        self.start = np.zeros((n, m))
        self.sign = np.ones((n, m))
        if p.times is not None:
            self.start[:] = np.asarray(p.times, float)

    def reset(self, i, rng):
        p = self.p
        if p.times is None:
            self.start[i] = np.sort(rng.uniform(0.1 * self.duration, 0.9 * self.duration, p.count))
            self.sign[i] = rng.choice([-1.0, 1.0], p.count)

    def torque(self, idx, t, q, qd):
        t0, s = self.start[idx], self.sign[idx]
        w = self.p.width
        sgn = np.zeros(np.shape(t))
        for j in range(t0.shape[-1] - 1, -1, -1):  # backwards: where pulses overlap, the first one wins
            start = t0[..., j]
            sgn = np.where((start <= t) & (t < start + w), s[..., j], sgn)
        return [sgn * a for a in self.a]

    @classmethod
    def stacked(cls, parts, n):
        count = max(rt.start.shape[1] for rt, _, _ in parts)
        start, sign = np.full((n, count), np.inf), np.zeros((n, count))
        a, w = np.zeros((parts[0][0].joints, n)), np.zeros(n)
        for rt, j, idx in parts:  # pulses that do not exist start at infinity
            c = rt.start.shape[1]
            start[j, :c], sign[j, :c] = rt.start[idx], rt.sign[idx]
            a[:, j] = np.asarray(rt.a)[:, None]
            w[j] = rt.p.width
        ends = start + w[:, None]

        def torque(t, q, qd):
            sgn = np.zeros(n)
            for p in range(count - 1, -1, -1):  # as torque(): where pulses overlap, the first one wins
                sgn = np.where((start[:, p] <= t) & (t < ends[:, p]), sign[:, p], sgn)
            return [sgn * ad for ad in a]

        return torque


@dataclass(frozen=True)
class NoiseDisturbance(Perturbation):
    """Band-limited random torque: white noise through a first-order low-pass of cut-off
    ``bandwidth`` [Hz], scaled to standard deviation ``std`` [N m] per joint, drawn once per
    episode from its seed and held over each control period (the same on both backends)."""

    std: tuple[float, float] = (1.0, 0.0)
    bandwidth: float = 5.0
    kind = "noise_disturbance"

    def runtime(self, n, dt, duration, joints=2):
        return _Noise(self, n, dt, duration, joints)


class _Noise(Runtime):
    has_torque = True
    time_only = True

    def __init__(self, p: NoiseDisturbance, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.s = np.asarray(_per_joint(p.std, "NoiseDisturbance.std", joints))
        self.len = int(math.ceil(duration / dt)) + 2
        self.a = math.exp(-2 * math.pi * p.bandwidth * dt)
        self.seq = np.zeros((n, self.len, joints))

    def reset(self, i, rng):
        n, a, d = self.len, self.a, self.joints
        from scipy.signal import lfilter

        w = rng.standard_normal((n, d)) * math.sqrt(1 - a * a)  # stationary unit variance
        x = np.empty((n, d))
        x[0] = rng.standard_normal(d)
        # x[j] = a x[j-1] + w[j], as a first-order recursive filter from x[0] (the same sums)
        x[1:] = lfilter([1.0], [1.0, -a], w[1:], axis=0, zi=(a * x[0])[None, :])[0]
        self.seq[i] = x * self.s

    def torque(self, idx, t, q, qd):
        if isinstance(idx, (int, np.integer)):
            j = min(int(t / self.dt + 1e-9), self.len - 1)
            return self.seq[idx, j].tolist()
        j = np.minimum((np.asarray(t) / self.dt + 1e-9).astype(np.int64), self.len - 1)
        v = self.seq[idx, j]
        return [v[..., d] for d in range(self.joints)]

    @classmethod
    def stacked(cls, parts, n):
        joints, dt = parts[0][0].joints, parts[0][0].dt
        if any(rt.dt != dt for rt, _, _ in parts):
            return None
        top = np.zeros(n, dtype=np.int64)  # each arm's last sample (0 on arms without the noise)
        for rt, j, _ in parts:
            top[j] = rt.len - 1
        held: list = [None, None]  # the last sample indices and their values

        def torque(t, q, qd):
            k = np.minimum((t / dt + 1e-9).astype(np.int64), top)
            if held[0] is not None and np.array_equal(k, held[0]):
                return held[1]  # stages of one control period share a sample
            out = np.zeros((joints, n))
            for rt, j, idx in parts:  # each member's sequences where they are
                out[:, j] = rt.seq[idx, k[j]].T
            held[0], held[1] = k, out
            return out

        return torque


# =================================================================== actuators
@dataclass(frozen=True)
class Saturation(Perturbation):
    """Actuators saturate at ``limit`` [N m], below the env's torque limit."""

    limit: float = 25.0
    kind = "saturation"

    def __post_init__(self):
        if not self.limit > 0:
            raise ValueError("Saturation.limit must be > 0 [N m].")

    def runtime(self, n, dt, duration, joints=2):
        return _Saturation(self, n, dt, duration, joints)


class _Saturation(Runtime):
    has_actuate = True

    def __init__(self, p: Saturation, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.lim = p.limit

    def actuate(self, idx, k, u):
        return np.clip(u, -self.lim, self.lim)


@dataclass(frozen=True)
class ActuatorLag(Perturbation):
    """First-order actuator lag of time constant ``time_constant`` [s]: the applied torque
    follows the command, ``u_k = u_{k-1} + (1 - exp(-dt/tau)) (command_k - u_{k-1})``, from 0."""

    time_constant: float = 0.01
    kind = "actuator_lag"

    def __post_init__(self):
        if not self.time_constant > 0:
            raise ValueError("ActuatorLag.time_constant must be > 0 [s].")

    def runtime(self, n, dt, duration, joints=2):
        return _Lag(self, n, dt, duration, joints)


class _Lag(Runtime):
    has_actuate = True

    def __init__(self, p: ActuatorLag, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.alpha = 1.0 - math.exp(-dt / p.time_constant)
        self.state = np.zeros((n, joints))

    def reset(self, i, rng):
        self.state[i] = 0.0

    def actuate(self, idx, k, u):
        s = self.state[idx]
        s = s + self.alpha * (u - s)
        self.state[idx] = s
        return s


# ===================================================================== sensors
@dataclass(frozen=True)
class ForceSensor(Perturbation):
    """Force-sensor imperfections: first-order low-pass of time constant ``time_constant``
    [s] (0: none; the filter starts at 0, like the paper's initial reading), then a constant
    ``bias`` [N/m] and white noise of std ``noise_std`` [N/m]."""

    noise_std: float = 0.5
    bias: float = 0.0
    time_constant: float = 0.0
    kind = "force_sensor"

    def __post_init__(self):
        _nonneg("ForceSensor", noise_std=self.noise_std, time_constant=self.time_constant)

    def runtime(self, n, dt, duration, joints=2):
        return _Force(self, n, dt, duration, joints)


class _Force(Runtime):
    has_sense = True

    def __init__(self, p: ForceSensor, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.p = p
        self.alpha = 1.0 if p.time_constant == 0 else 1.0 - math.exp(-dt / p.time_constant)
        self.filt = np.zeros(n)
        self.noise = NormalStream(n, 1) if p.noise_std else None

    def reset(self, i, rng):
        self.filt[i] = 0.0
        if self.noise is not None:
            self.noise.reset(i, rng)

    def sense(self, idx, k, m):
        f = self.filt[idx]
        f = f + self.alpha * (m[..., -1] - f)  # lambda, the last entry
        self.filt[idx] = f
        m = m.copy()
        m[..., -1] = f + self.p.bias + (self.p.noise_std * self.noise.draw(idx)[..., 0] if self.noise is not None else 0.0)
        return m


@dataclass(frozen=True)
class EncoderNoise(Perturbation):
    """White noise on the joint angles (std ``angle_std`` [rad]) and velocities (``velocity_std`` [rad/s])."""

    angle_std: float = 2e-4
    velocity_std: float = 2e-3
    kind = "encoder_noise"

    def __post_init__(self):
        _nonneg("EncoderNoise", angle_std=self.angle_std, velocity_std=self.velocity_std)

    def runtime(self, n, dt, duration, joints=2):
        return _Encoder(self, n, dt, duration, joints)


class _Encoder(Runtime):
    has_sense = True

    def __init__(self, p: EncoderNoise, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.std = np.array([p.angle_std] * joints + [p.velocity_std] * joints + [0.0])
        self.noise = NormalStream(n, 2 * joints + 1)

    def reset(self, i, rng):
        self.noise.reset(i, rng)

    def sense(self, idx, k, m):
        return m + self.std * self.noise.draw(idx)


@dataclass(frozen=True)
class Delay(Perturbation):
    """The measurements (q, q', lambda) reach the controller ``steps`` control periods late;
    until then the first measurement is repeated. References are not delayed."""

    steps: int = 1
    kind = "delay"

    def __post_init__(self):
        if not (isinstance(self.steps, int) and self.steps >= 0):
            raise ValueError(f"Delay.steps must be an integer >= 0, got {self.steps!r}.")

    def runtime(self, n, dt, duration, joints=2):
        return _Delay(self, n, dt, duration, joints)


class _Delay(Runtime):
    """A ring of ``steps + 1`` measurements per arm; slot ``k mod (steps + 1)`` is written at
    step ``k`` and the one ``steps`` behind is read (slot 0, the reset measurement, until then)."""

    has_sense = True

    def __init__(self, p: Delay, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.len = p.steps + 1
        self.buf = np.zeros((n, self.len, 2 * joints + 1))

    def sense(self, idx, k, m):
        n = self.len
        self.buf[idx, k % n] = m
        return self.buf[idx, np.where(k >= n - 1, (k - (n - 1)) % n, 0)].copy()


#: Every perturbation type by its ``kind`` (the ``type`` in YAML files).
PERTURBATIONS: dict[str, type[Perturbation]] = {
    cls.kind: cls
    for cls in (Payload, MassMismatch, LengthMismatch, RotorInertia, RadiusError, ContactProperties,
                JointFriction, StepDisturbance, ImpulseDisturbance, NoiseDisturbance, Saturation,
                ActuatorLag, ForceSensor, EncoderNoise, Delay)  # fmt: skip
}


class EpisodePerturbations:
    """The runtimes of a scenario's perturbations for ``n`` arms, composed in order.

    Args:
        perturbations: the scenario's perturbations.
        n: number of arms (1 for the single env).
        dt: control period [s]; duration: episode length [s].
        joints: joints of the arm (2: the paper's).
    """

    def __init__(self, perturbations=(), n: int = 1, dt: float = 0.002, duration: float = 1.0, joints: int = 2):
        self.count, self.joints = len(perturbations), joints
        runtimes = [p.runtime(n, dt, duration, joints) for p in perturbations]
        # Children are spawned for every perturbation (static ones included), so an episode's
        # draws do not depend on which of them have a runtime.
        self._slots = [(j, r) for j, r in enumerate(runtimes) if r is not None]
        self.actuators = [r for _, r in self._slots if r.has_actuate]
        self.torques = [r for _, r in self._slots if r.has_torque]
        self.sensors = [r for _, r in self._slots if r.has_sense]

    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Start arm ``i``'s episode: one child generator per perturbation, in order."""
        if not self.count:
            return
        children = rng.spawn(self.count)
        for j, r in self._slots:
            r.reset(i, children[j])

    def actuate(self, idx, k, u):
        for r in self.actuators:
            u = r.actuate(idx, k, u)
        return u

    def sense(self, idx, k, m):
        for r in self.sensors:
            m = r.sense(idx, k, m)
        return m

    def torque_fn(self, idx):
        """``(t, q, qd) -> torques`` summing the plant torques on arms ``idx`` (``q``, ``qd`` and the
        result one value per joint, a sequence), or None.

        The torques that depend on time alone are computed once per stage time: the integrator
        passes the same time object to the two midpoint stages of RK4.
        """
        rts = self.torques
        if not rts:
            return None
        if len(rts) == 1:
            r = rts[0]
            return lambda t, q, qd: r.torque(idx, t, q, qd)
        timed = [r for r in rts if r.time_only]
        state = [r for r in rts if not r.time_only]
        last: list = [None, None]  # the last time object and the time-only torques there

        if self.joints == 2:  # the paper's arm, unrolled (inside the integrator: every RK4 stage)
            def total(t, q, qd):
                if last[0] is not t:
                    a = b = 0.0
                    for r in timed:
                        x, y = r.torque(idx, t, q, qd)
                        a = a + x
                        b = b + y
                    last[0], last[1] = t, (a, b)
                a, b = last[1]
                for r in state:
                    x, y = r.torque(idx, t, q, qd)
                    a = a + x
                    b = b + y
                return a, b

            return total

        return _summed([functools.partial(r.torque, idx) for r in timed], [functools.partial(r.torque, idx) for r in state],
                       self.joints)  # fmt: skip


def _summed(timed: list, state: list, joints: int):
    """``(t, q, qd) -> torques``, the sum of the ``(t, q, qd) -> one torque per joint`` functions
    ``timed`` (time only: computed once per stage time, the integrator passing the same time
    object to the two midpoint stages of RK4) and ``state``, in that order."""
    last: list = [None, None]  # the last time object and the time-only torques there

    def total(t, q, qd):
        if last[0] is not t:
            acc = [0.0] * joints
            for fn in timed:
                acc = [a + x for a, x in zip(acc, fn(t, q, qd))]
            last[0], last[1] = t, acc
        acc = last[1]
        for fn in state:
            acc = [a + x for a, x in zip(acc, fn(t, q, qd))]
        return acc

    return total


def stacked_torque_fn(members: list, n: int):
    """The plant torques of a batch of ``n`` arms from several members, each kind of torque once
    over the whole batch (:meth:`Runtime.stacked`), or None if no member has one.

    ``members``: ``(perturbations, positions, idx)`` for each member present, its
    :class:`EpisodePerturbations`, where its arms sit in the batch and their arm indices. Each
    arm gets its member's :meth:`EpisodePerturbations.torque_fn` values: the same terms,
    summed in the same order where the members list them in one order (time-only ones first,
    each computed once per stage time); arms of members without a term add 0. A runtime
    without a stacked form (a user's perturbation) makes it run the members one by one.
    """
    slots: dict = {}  # (runtime class, its occurrence in the member) -> [(runtime, positions, idx)]
    for perts, j, idx in members:
        seen: dict = {}
        for r in perts.torques:
            occ = seen[type(r)] = seen.get(type(r), -1) + 1
            slots.setdefault((type(r), occ), []).append((r, j, idx))
    if not slots:
        return None
    fns = [(cls.time_only, cls.stacked(parts, n)) for (cls, _), parts in slots.items()]
    if any(fn is None for _, fn in fns):
        return _scattered(members, n)
    return _summed([fn for time_only, fn in fns if time_only], [fn for time_only, fn in fns if not time_only],
                   members[0][0].joints)  # fmt: skip


def _scattered(members: list, n: int):
    """The members' torque functions one by one, each on its arms (positions) of the batch."""
    parts = [(j, fn) for perts, j, idx in members if (fn := perts.torque_fn(idx)) is not None]
    last: list = [None, None]  # the last time object, and its slices (passed on as the same objects)

    def total(t, q, qd):
        if last[0] is not t:
            last[0], last[1] = t, [t[j] for j, _ in parts]
        out = [np.zeros(n) for _ in q]
        for (j, fn), tj in zip(parts, last[1]):
            for o, x in zip(out, fn(tj, [x[j] for x in q], [x[j] for x in qd])):
                o[j] = x
        return out

    return total
