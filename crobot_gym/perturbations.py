"""Perturbations: small composable pieces that make the plant differ from what controllers know.

Each perturbation is a frozen dataclass (its parameters, with units) and acts through one or
more of four hooks, all no-ops by default:

- ``plant(params)`` / ``surface(circle)`` / ``mujoco(mj)``: change the *plant* at construction
  (never the nominal model the controllers are given);
- ``start(rng, dt, duration)`` returns the episode's runtime (random draws come from ``rng``, a
  generator derived from the episode seed), whose
  - ``actuate(k, u)`` maps the commanded torque to the applied one (once per control period),
  - ``torque(t, q, qd)`` adds a torque on the plant, evaluated inside the integrator (every
    RK4 stage on the analytic backend, every physics step on MuJoCo: the same on both),
  - ``sense(k, m)`` maps the true measurement ``m = [q1, q2, q1', q2', lambda]`` to what the
    sensors report.

The env composes them in the order given. Metrics and rewards use the true signals.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields, replace

import numpy as np

from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Circle


class Runtime:
    """Per-episode state of a perturbation; the default passes everything through."""

    has_torque = False

    def actuate(self, k: int, u: np.ndarray) -> np.ndarray:
        return u

    def torque(self, t: float, q1: float, q2: float, qd1: float, qd2: float) -> tuple[float, float]:
        return 0.0, 0.0

    def sense(self, k: int, m: np.ndarray) -> np.ndarray:
        return m


_PASS = Runtime()


class Perturbation:
    """Base class; see the module docstring for the hooks."""

    kind = "perturbation"

    def plant(self, params: ArmParams) -> ArmParams:
        return params

    def surface(self, circle: Circle) -> Circle:
        return circle

    def mujoco(self, mj):
        return mj

    def start(self, rng: np.random.Generator, dt: float, duration: float) -> Runtime:
        return _PASS

    def is_static(self) -> bool:
        """True if it only changes the plant at construction (no per-step runtime)."""
        return self.start(np.random.default_rng(0), 0.002, 1.0) is _PASS

    def describe(self) -> str:
        vals = ", ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))
        return f"{self.kind}({vals})"


def _pair(value, name: str) -> tuple[float, float]:
    v = (float(value), float(value)) if np.ndim(value) == 0 else tuple(float(x) for x in value)
    if len(v) != 2 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be a number or two finite numbers (joint 1, joint 2), got {value!r}.")
    return v


def _nonneg(owner: str, **values) -> None:
    for k, v in values.items():
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{owner}.{k} must be a finite number >= 0, got {v!r}.")


# ============================================================ parametric mismatch
@dataclass(frozen=True)
class Payload(Perturbation):
    """A point mass ``mass`` [kg] held at the end-effector: the plant's ``m2`` grows by it."""

    mass: float = 0.25
    kind = "payload"

    def __post_init__(self):
        _nonneg("Payload", mass=self.mass)

    def plant(self, params):
        return params.replace(m2=params.m2 + self.mass)


@dataclass(frozen=True)
class MassMismatch(Perturbation):
    """The plant's point masses are ``m1_scale * m1`` and ``m2_scale * m2``."""

    m1_scale: float = 1.0
    m2_scale: float = 1.0
    kind = "mass_mismatch"

    def plant(self, params):
        return params.replace(m1=params.m1 * self.m1_scale, m2=params.m2 * self.m2_scale)


@dataclass(frozen=True)
class LengthMismatch(Perturbation):
    """The plant's links are ``l1_scale * l1`` and ``l2_scale * l2`` long (the surface stays)."""

    l1_scale: float = 1.0
    l2_scale: float = 1.0
    kind = "length_mismatch"

    def plant(self, params):
        return params.replace(l1=params.l1 * self.l1_scale, l2=params.l2 * self.l2_scale)


@dataclass(frozen=True)
class RotorInertia(Perturbation):
    """Rotor inertias ``(J1, J2)`` [kg m^2] on the plant's joints, unknown to the nominal model."""

    inertia: tuple[float, float] = (0.05, 0.05)
    kind = "rotor_inertia"

    def plant(self, params):
        j = _pair(self.inertia, "RotorInertia.inertia")
        return params.replace(rotor_inertia=(params.rotor_inertia[0] + j[0], params.rotor_inertia[1] + j[1]))


@dataclass(frozen=True)
class RadiusError(Perturbation):
    """The true circle's radius is ``delta`` [m] larger than the nominal one."""

    delta: float = 0.01
    kind = "radius_error"

    def surface(self, circle):
        return replace(circle, radius=circle.radius + self.delta)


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
        from crobot_gym.envs.mujoco_backend import MujocoParams

        mj = mj or MujocoParams()
        changes = {"contact_stiffness": self.stiffness, "contact_damping": self.damping, "friction": self.friction}
        return replace(mj, **{k: v for k, v in changes.items() if v is not None})


# ======================================================= torques on the plant
class _TorqueRuntime(Runtime):
    has_torque = True

    def __init__(self, fn):
        self.torque = fn  # type: ignore[method-assign]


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
        b, c = _pair(self.viscous, "JointFriction.viscous"), _pair(self.coulomb, "JointFriction.coulomb")
        _nonneg("JointFriction", viscous1=b[0], viscous2=b[1], coulomb1=c[0], coulomb2=c[1])
        if not self.smoothing > 0:
            raise ValueError("JointFriction.smoothing must be > 0 [rad/s].")

    def start(self, rng, dt, duration):
        (b1, b2), (c1, c2) = _pair(self.viscous, "viscous"), _pair(self.coulomb, "coulomb")
        v = self.smoothing

        def fn(t, q1, q2, qd1, qd2):
            return -b1 * qd1 - c1 * math.tanh(qd1 / v), -b2 * qd2 - c2 * math.tanh(qd2 / v)

        return _TorqueRuntime(fn)


@dataclass(frozen=True)
class StepDisturbance(Perturbation):
    """External torque ``torque`` [N m] (per joint) acting from ``t_start`` to ``t_end`` [s]."""

    torque: tuple[float, float] = (3.0, 0.0)
    t_start: float = 1.5
    t_end: float = math.inf
    kind = "step_disturbance"

    def start(self, rng, dt, duration):
        a, b = _pair(self.torque, "StepDisturbance.torque")
        t0, t1 = self.t_start, self.t_end

        def fn(t, q1, q2, qd1, qd2):
            return (a, b) if t0 <= t < t1 else (0.0, 0.0)

        return _TorqueRuntime(fn)


@dataclass(frozen=True)
class ImpulseDisturbance(Perturbation):
    """Short torque pulses of ``torque`` [N m] lasting ``width`` [s].

    ``times`` [s] fixes when; with ``times=None``, ``count`` pulses at times drawn from the
    episode seed in ``[0.1, 0.9] duration``, each with a random sign.
    """

    torque: tuple[float, float] = (10.0, 0.0)
    width: float = 0.02
    times: tuple[float, ...] | None = None
    count: int = 2
    kind = "impulse_disturbance"

    def start(self, rng, dt, duration):
        a, b = _pair(self.torque, "ImpulseDisturbance.torque")
        if self.times is None:
            times = np.sort(rng.uniform(0.1 * duration, 0.9 * duration, self.count))
            signs = rng.choice([-1.0, 1.0], self.count)
        else:
            times, signs = np.asarray(self.times, float), np.ones(len(self.times))
        pulses = [(float(t), float(t) + self.width, float(s)) for t, s in zip(times, signs)]

        def fn(t, q1, q2, qd1, qd2):
            for t0, t1, s in pulses:
                if t0 <= t < t1:
                    return s * a, s * b
            return 0.0, 0.0

        return _TorqueRuntime(fn)


@dataclass(frozen=True)
class NoiseDisturbance(Perturbation):
    """Band-limited random torque: white noise through a first-order low-pass of cut-off
    ``bandwidth`` [Hz], scaled to standard deviation ``std`` [N m] per joint, drawn once per
    episode from its seed and held over each control period (the same on both backends)."""

    std: tuple[float, float] = (1.0, 0.0)
    bandwidth: float = 5.0
    kind = "noise_disturbance"

    def start(self, rng, dt, duration):
        s = np.asarray(_pair(self.std, "NoiseDisturbance.std"))
        n = int(math.ceil(duration / dt)) + 2
        a = math.exp(-2 * math.pi * self.bandwidth * dt)
        w = rng.standard_normal((n, 2)) * math.sqrt(1 - a * a)  # stationary unit variance
        x = np.empty((n, 2))
        x[0] = rng.standard_normal(2)
        for i in range(1, n):
            x[i] = a * x[i - 1] + w[i]
        x *= s
        seq = x.tolist()

        def fn(t, q1, q2, qd1, qd2):
            i = min(int(t / dt + 1e-9), n - 1)
            return seq[i][0], seq[i][1]

        return _TorqueRuntime(fn)


# =================================================================== actuators
@dataclass(frozen=True)
class Saturation(Perturbation):
    """Actuators saturate at ``limit`` [N m], below the env's torque limit."""

    limit: float = 25.0
    kind = "saturation"

    def __post_init__(self):
        if not self.limit > 0:
            raise ValueError("Saturation.limit must be > 0 [N m].")

    def start(self, rng, dt, duration):
        lim = self.limit

        class _Sat(Runtime):
            def actuate(self, k, u):
                return np.clip(u, -lim, lim)

        return _Sat()


@dataclass(frozen=True)
class ActuatorLag(Perturbation):
    """First-order actuator lag of time constant ``time_constant`` [s]: the applied torque
    follows the command, ``u_k = u_{k-1} + (1 - exp(-dt/tau)) (command_k - u_{k-1})``, from 0."""

    time_constant: float = 0.01
    kind = "actuator_lag"

    def __post_init__(self):
        if not self.time_constant > 0:
            raise ValueError("ActuatorLag.time_constant must be > 0 [s].")

    def start(self, rng, dt, duration):
        alpha = 1.0 - math.exp(-dt / self.time_constant)

        class _Lag(Runtime):
            def __init__(self):
                self.state = np.zeros(2)

            def actuate(self, k, u):
                self.state = self.state + alpha * (u - self.state)
                return self.state

        return _Lag()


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

    def start(self, rng, dt, duration):
        alpha = 1.0 if self.time_constant == 0 else 1.0 - math.exp(-dt / self.time_constant)
        cfg = self

        class _Force(Runtime):
            def __init__(self):
                self.filt = 0.0

            def sense(self, k, m):
                self.filt += alpha * (m[4] - self.filt)
                m = m.copy()
                m[4] = self.filt + cfg.bias + (cfg.noise_std * rng.standard_normal() if cfg.noise_std else 0.0)
                return m

        return _Force()


@dataclass(frozen=True)
class EncoderNoise(Perturbation):
    """White noise on the joint angles (std ``angle_std`` [rad]) and velocities (``velocity_std`` [rad/s])."""

    angle_std: float = 2e-4
    velocity_std: float = 2e-3
    kind = "encoder_noise"

    def __post_init__(self):
        _nonneg("EncoderNoise", angle_std=self.angle_std, velocity_std=self.velocity_std)

    def start(self, rng, dt, duration):
        std = np.array([self.angle_std, self.angle_std, self.velocity_std, self.velocity_std, 0.0])

        class _Enc(Runtime):
            def sense(self, k, m):
                return m + std * rng.standard_normal(5)

        return _Enc()


@dataclass(frozen=True)
class Delay(Perturbation):
    """The measurements (q, q', lambda) reach the controller ``steps`` control periods late;
    until then the first measurement is repeated. References are not delayed."""

    steps: int = 1
    kind = "delay"

    def __post_init__(self):
        if not (isinstance(self.steps, int) and self.steps >= 0):
            raise ValueError(f"Delay.steps must be an integer >= 0, got {self.steps!r}.")

    def start(self, rng, dt, duration):
        n = self.steps

        class _Delay(Runtime):
            def __init__(self):
                self.buf: deque | None = None

            def sense(self, k, m):
                if self.buf is None:  # the first (reset) measurement fills the line
                    self.buf = deque([m] * (n + 1), maxlen=n + 1)
                else:
                    self.buf.append(m)
                return self.buf[0]

        return _Delay()


#: Every perturbation type by its ``kind`` (the ``type`` in YAML files).
PERTURBATIONS: dict[str, type[Perturbation]] = {
    cls.kind: cls
    for cls in (Payload, MassMismatch, LengthMismatch, RotorInertia, RadiusError, ContactProperties,
                JointFriction, StepDisturbance, ImpulseDisturbance, NoiseDisturbance, Saturation,
                ActuatorLag, ForceSensor, EncoderNoise, Delay)  # fmt: skip
}


@dataclass
class EpisodePerturbations:
    """The runtimes of one episode, composed in order."""

    runtimes: list[Runtime] = field(default_factory=list)

    @classmethod
    def start(cls, perturbations, rng: np.random.Generator, dt: float, duration: float) -> EpisodePerturbations:
        children = rng.spawn(len(perturbations)) if perturbations else []
        return cls([p.start(c, dt, duration) for p, c in zip(perturbations, children)])

    def actuate(self, k: int, u: np.ndarray) -> np.ndarray:
        for r in self.runtimes:
            u = r.actuate(k, u)
        return u

    def sense(self, k: int, m: np.ndarray) -> np.ndarray:
        for r in self.runtimes:
            m = r.sense(k, m)
        return m

    def torque_fn(self):
        """A function ``(t, q1, q2, qd1, qd2) -> (tau1, tau2)`` summing the plant torques, or None."""
        fns = [r.torque for r in self.runtimes if r.has_torque]
        if not fns:
            return None
        if len(fns) == 1:
            return fns[0]

        def total(t, q1, q2, qd1, qd2):
            a = b = 0.0
            for f in fns:
                x, y = f(t, q1, q2, qd1, qd2)
                a += x
                b += y
            return a, b

        return total
