"""The perturbations themselves: frozen dataclasses of their parameters (with units), the
plant-changing hooks (``plant``, ``surface``, ``mujoco``) and ``runtime``, which makes their
per-episode state (:mod:`crobot_gym.perturbations.runtime`). :data:`PERTURBATIONS` names them
for scenario files."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Surface
from crobot_gym.perturbations.runtime import (
    Runtime,
    _Delay,
    _Encoder,
    _Force,
    _Friction,
    _Impulse,
    _Lag,
    _Noise,
    _per_joint,
    _Saturation,
    _Step,
)

__all__ = [
    "Perturbation", "Payload", "MassMismatch", "LengthMismatch", "RotorInertia", "RadiusError",
    "ContactProperties", "JointFriction", "StepDisturbance", "ImpulseDisturbance", "NoiseDisturbance",
    "Saturation", "ActuatorLag", "ForceSensor", "EncoderNoise", "Delay", "PERTURBATIONS"
]  # fmt: skip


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


def _nonneg(owner: str, **values) -> None:
    for k, v in values.items():
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{owner}.{k} must be a finite number >= 0, got {v!r}.")


@dataclass(frozen=True)
class Payload(Perturbation):
    """A point mass ``mass`` [kg] held at the end-effector: the plant's ``m2`` (the last tip mass) grows by it."""

    mass: float = 0.25
    kind = "payload"

    def __post_init__(self):
        _nonneg("Payload", mass=self.mass)

    def plant(self, params):
        m = params.masses
        return params.with_links(masses=m[:-1] + (m[-1] + self.mass,))


@dataclass(frozen=True)
class MassMismatch(Perturbation):
    """The plant's point masses are ``m1_scale * m1`` and ``m2_scale * m2``."""

    m1_scale: float = 1.0
    m2_scale: float = 1.0
    kind = "mass_mismatch"

    def plant(self, params):
        m = params.masses
        scale = _per_joint((self.m1_scale, self.m2_scale), "MassMismatch scales", len(m))
        return params.with_links(masses=tuple(a * b for a, b in zip(m, scale)))


@dataclass(frozen=True)
class LengthMismatch(Perturbation):
    """The plant's links are ``l1_scale * l1`` and ``l2_scale * l2`` long (the surface stays)."""

    l1_scale: float = 1.0
    l2_scale: float = 1.0
    kind = "length_mismatch"

    def plant(self, params):
        ls = params.lengths
        scale = _per_joint((self.l1_scale, self.l2_scale), "LengthMismatch scales", len(ls))
        return params.with_links(lengths=tuple(a * b for a, b in zip(ls, scale)))


@dataclass(frozen=True)
class RotorInertia(Perturbation):
    """Rotor inertias ``(J1, J2)`` [kg m^2] on the plant's joints, unknown to the nominal model."""

    inertia: tuple[float, float] = (0.05, 0.05)
    kind = "rotor_inertia"

    def plant(self, params):
        r = tuple(params.rotor_inertia)
        j = _per_joint(self.inertia, "RotorInertia.inertia", len(r))
        return params.with_links(rotor_inertia=tuple(a + b for a, b in zip(r, j)))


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


@dataclass(frozen=True)
class StepDisturbance(Perturbation):
    """External torque ``torque`` [N m] (per joint) acting from ``t_start`` to ``t_end`` [s]."""

    torque: tuple[float, float] = (3.0, 0.0)
    t_start: float = 1.5
    t_end: float = math.inf
    kind = "step_disturbance"

    def runtime(self, n, dt, duration, joints=2):
        return _Step(self, n, dt, duration, joints)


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


#: Every perturbation type by its ``kind`` (the ``type`` in YAML files).
PERTURBATIONS: dict[str, type[Perturbation]] = {
    cls.kind: cls
    for cls in (Payload, MassMismatch, LengthMismatch, RotorInertia, RadiusError, ContactProperties,
                JointFriction, StepDisturbance, ImpulseDisturbance, NoiseDisturbance, Saturation,
                ActuatorLag, ForceSensor, EncoderNoise, Delay)  # fmt: skip
}
