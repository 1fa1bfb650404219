"""Residual RL on top of a scripted controller.

The applied torque is ``u = u_base(obs) + r`` where the residual ``r`` follows
``scale * a`` (``a in [-1, 1]^2`` from the policy, clipped) through a first-order filter of time
constant ``filter_time`` (0 disables it): ``r_k = r_{k-1} + alpha (scale a_k - r_{k-1})``, from 0.
A convex combination of bounded targets, so ``|u - u_base| <= scale`` always holds. The filter
keeps a policy that reacts to noisy measurements from chattering at the 500 Hz control rate; its
state ``r`` is part of the policy's input, so the problem stays Markov. ``base=None`` gives plain
RL (``u = r``) for reference. The policy sees :func:`residual_features`, a
normalised vector of errors, references, state and the base torque, without absolute time, so it
carries over to references it did not see in training.

:class:`ResidualController` is that controller, written once. Three adapters use it:
:class:`ResidualWrapper`, the training env (a Gymnasium wrapper, usable from SB3 and rl-zoo3);
:class:`ResidualPolicy`, the same thing at evaluation time, behind the project's one
:class:`~crobot_gym.policy.Policy` interface; and :class:`agents.vec_env.ResidualVecEnv`, the
batched training env. So a trained model acts identically in all three.
"""

from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crobot_gym.evaluation import get_policy_factory
from crobot_gym.policy import ControlContext

MAX_SCALE = 50.0  #: [N m] largest residual magnitude allowed (a third of the env's torque limit)
FEATURE_CLIP = 10.0


@dataclass(frozen=True)
class FeatureScales:
    """Normalising scales of the features (each feature is a signal divided by its scale).

    Attributes:
        angle_error: [rad] for ``e_m = q1 - q1d`` (0.05 rad ~ 3 deg).
        velocity_error: [rad/s] for ``e_m'``.
        force_error: [N/m] for ``lambda - lambda_d``.
        velocity: [rad/s] for ``q1'`` and ``q1d'``.
        acceleration: [rad/s^2] for ``q1d''``.
        force: [N/m] for ``lambda_d``.
        torque: [N m] for the base torque.
    """

    angle_error: float = 0.05
    velocity_error: float = 0.5
    force_error: float = 2.0
    velocity: float = 1.0
    acceleration: float = 3.0
    force: float = 10.0
    torque: float = 20.0


FEATURE_NAMES = ("e_m", "e_m_dot", "e_lambda", "sin_q1", "cos_q1", "qd1", "qd1d", "qdd1d", "lambda_d",
                 "u_base1", "u_base2", "residual1", "residual2")  # fmt: skip


_ERRORS_OF, _ERRORS_FROM = np.array([0, 2, 4]), np.array([5, 6, 8])  # q1 - q1d, q1' - q1d', lambda - lambda_d
_PLAIN = np.array([2, 6, 7, 8])  # q1', q1d', q1d'', lambda_d: columns of the observation


def residual_features(obs: np.ndarray, u_base: np.ndarray, residual: np.ndarray,
                      scale: np.ndarray, scales: FeatureScales = FeatureScales()) -> np.ndarray:  # fmt: skip
    """The policy's input, shape ``(13,)`` float32 (``(N, 13)`` for a batch of ``(N, 9)``
    observations), each entry clipped to ``[-10, 10]``: ``e_m, e_m', e_lambda`` (errors),
    ``sin q1, cos q1, q1'`` (state: the gravity direction and speed), ``q1d', q1d'', lambda_d``
    (references), the base torque and the current (filtered) residual over its scale. No
    absolute time."""
    obs = np.asarray(obs, float)
    batch = obs.shape[:-1] + (2,)
    u_base, residual = (x if np.shape(x) == batch else np.broadcast_to(np.asarray(x, float), batch) for x in (u_base, residual))
    # every feature as a signal over its scale (sin and cos over 1), in one division: a dozen
    # NumPy calls where one per feature took 80 us on one arm
    signals = np.concatenate([obs.take(_ERRORS_OF, -1) - obs.take(_ERRORS_FROM, -1), np.sin(obs[..., :1]),
                              np.cos(obs[..., :1]), obs.take(_PLAIN, -1), u_base, residual], axis=-1)  # fmt: skip
    f = signals / _divisors(scales, float(scale[0]), float(scale[1]))
    return np.minimum(np.maximum(f, -FEATURE_CLIP), FEATURE_CLIP).astype(np.float32)


@functools.lru_cache(maxsize=64)
def _divisors(s: FeatureScales, scale1: float, scale2: float) -> np.ndarray:
    """The features' scales in their order (read-only: cached)."""
    out = np.array([s.angle_error, s.velocity_error, s.force_error, 1.0, 1.0, s.velocity, s.velocity, s.acceleration,
                    s.force, s.torque, s.torque, scale1, scale2])  # fmt: skip
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class ResidualGate:
    """Gating the residual by what the base already gets right ("do no harm"): the filtered
    residual ``r`` is applied as ``g r`` with

        g = min(1, max(|e_m| / angle, |lambda - lambda_d| / force))

    from the current observation. Where the base tracks within ``angle`` and holds the force
    within ``force``, the residual shrinks in proportion (to nothing on a perfect base); where
    either error is past its threshold, it acts in full. ``g`` is a function of the observation
    (whose errors are among the policy's features) and acts after the filter, so the problem
    stays Markov and ``|u - u_base| <= scale`` still holds.

    Attributes:
        angle_deg: tracking error [deg] from which the residual acts in full.
        force: force error [unit of lambda: N/m, N on a wall] from which it acts in full.
    """

    angle_deg: float = 0.5
    force: float = 0.5

    def __post_init__(self) -> None:
        for k in ("angle_deg", "force"):
            v = getattr(self, k)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"ResidualGate.{k} must be a positive number, got {v!r}.")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``g`` per arm: shape ``(1,)`` for one observation, ``(N, 1)`` for a batch."""
        obs = np.asarray(obs, float)
        e_m = np.abs(obs[..., 0] - obs[..., 5]) / math.radians(self.angle_deg)
        e_f = np.abs(obs[..., 4] - obs[..., 8]) / self.force
        return np.minimum(1.0, np.maximum(e_m, e_f))[..., None]


@dataclass(frozen=True)
class ObserverGate:
    """Gating the residual by whether the nominal model (what the base relies on) is right: a
    one-step disturbance observer. At every step the nominal model predicts, from the last
    observation and the torque then commanded (clipped to the torque limit), the free joint's
    velocity and ``lambda`` now, by the analytic backend's rule (RK4, two substeps); the
    innovations

        nu = (q1'_measured - q1'_predicted) / dt  [rad/s^2],   mu = lambda_measured - lambda_predicted

    are low-passed with ``time_constant`` and the residual is applied as ``g r`` with

        g = clip(max(|nu_f| / accel, |mu_f| / force) - 1, 0, 1)

    zero while the innovations stay below their thresholds, in full from twice them. On a plant
    that the nominal model describes (``paper``, ``test_nominal``) the innovations are zero to
    rounding whatever the residual does, so the residual is off and the policy is its base,
    exactly: the gate does not depend on the tracking error the residual itself causes (the
    error gate's equilibrium, :class:`ResidualGate`). Payloads, friction, disturbances, sensor
    bias, lags and delays all show in the innovations. ``g`` is not among the policy's features
    (it depends on the last step too).

    Attributes:
        accel: acceleration innovation [rad/s^2] from which the residual starts to act.
        force: force innovation [unit of lambda] from which it starts to act.
        time_constant: low-pass of the innovations [s].
    """

    accel: float = 0.3
    force: float = 0.3
    time_constant: float = 0.05
    kind = "observer"

    def __post_init__(self) -> None:
        for k in ("accel", "force", "time_constant"):
            v = getattr(self, k)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"ObserverGate.{k} must be a positive number, got {v!r}.")

    def runtime(self, context: ControlContext) -> _ObserverState:
        return _ObserverState(self, context)


def _finite_or_zero(x: float) -> float:
    """``np.nan_to_num(x, nan=0.0)`` of one float: NaN to 0, +-inf to the largest floats."""
    if math.isnan(x):
        return 0.0
    return x if math.isfinite(x) else math.copysign(sys.float_info.max, x)


class _ObserverState:
    """:class:`ObserverGate`'s per-arm state: the last observation and torque, the filtered innovations."""

    def __init__(self, gate: ObserverGate, context: ControlContext):
        self.gate, self.model = gate, context.nominal
        self.dt, self.limit = context.control_period, context.torque_limit
        self.alpha = 1.0 - math.exp(-self.dt / gate.time_constant)
        self.prev = None  # (q1, q1', u) of the last step, (N,), (N,), (N, 2)
        self.nu = self.mu = None
        self.g = None

    def reset(self, indices=None) -> None:
        if indices is None or self.prev is None:
            self.prev = self.nu = self.mu = self.g = None
        else:
            self.prev[3][indices] = False
            self.nu[indices] = self.mu[indices] = 0.0

    def __call__(self, obs) -> np.ndarray:
        o = np.atleast_2d(np.asarray(obs, float))
        n = len(o)
        if self.prev is None:
            self.nu, self.mu = np.zeros(n), np.zeros(n)
            self.g = np.zeros(n)
        elif n == 1:  # one arm: the same arithmetic on Python floats (NumPy on 1-element arrays costs 5x)
            self._update_one(o[0])
        else:
            q1, qd1, u, ok = self.prev
            with np.errstate(all="ignore"):
                _, v, lam, _ = self.model.integrate(q1, qd1, u[:, 0], u[:, 1], self.dt, 2)
            nu = np.where(ok, (o[:, 2] - v) / self.dt, 0.0)
            mu = np.where(ok, o[:, 4] - lam, 0.0)
            nu, mu = np.nan_to_num(nu, nan=0.0), np.nan_to_num(mu, nan=0.0)
            a = np.where(ok, self.alpha, 0.0)
            self.nu, self.mu = self.nu + a * (nu - self.nu), self.mu + a * (mu - self.mu)
            m = np.maximum(np.abs(self.nu) / self.gate.accel, np.abs(self.mu) / self.gate.force)
            self.g = np.clip(m - 1.0, 0.0, 1.0)
        self._obs = o
        g = self.g[:, None]
        return g if np.ndim(obs) > 1 else g[0]

    def _update_one(self, o: np.ndarray) -> None:
        """The batch rule of :meth:`__call__` for one arm, value for value."""
        q1, qd1, u, ok = self.prev
        if ok[0]:
            v, lam = self._predict_one(float(q1[0]), float(qd1[0]), float(u[0, 0]), float(u[0, 1]))
            nu, mu, a = _finite_or_zero((float(o[2]) - v) / self.dt), _finite_or_zero(float(o[4]) - lam), self.alpha
        else:
            nu = mu = a = 0.0
        nu_f, mu_f = float(self.nu[0]), float(self.mu[0])
        nu_f, mu_f = nu_f + a * (nu - nu_f), mu_f + a * (mu - mu_f)
        m = max(abs(nu_f) / self.gate.accel, abs(mu_f) / self.gate.force)
        self.nu[0], self.mu[0], self.g[0] = nu_f, mu_f, min(max(m - 1.0, 0.0), 1.0)

    def _predict_one(self, q1: float, qd1: float, u1: float, u2: float) -> tuple[float, float]:
        """One arm's predicted ``(q1', lambda)``; NaN where the float arithmetic overflows (arrays
        give inf or NaN there, floats raise)."""
        try:
            _, v, lam, _ = self.model.integrate(q1, qd1, u1, u2, self.dt, 2)
        except (ZeroDivisionError, OverflowError, ValueError):
            return math.nan, math.nan
        return v, lam

    def applied(self, u) -> None:
        """Record the torque commanded with the observation of the last call."""
        u = np.minimum(np.maximum(np.atleast_2d(np.asarray(u, float)), -self.limit), self.limit)  # np.clip's wrapper costs 5 us
        self.prev = (self._obs[:, 0].copy(), self._obs[:, 2].copy(), u, np.ones(len(u), bool))


class _Stateless:
    """A stateless gate (:class:`ResidualGate`) behind the runtime interface."""

    def __init__(self, gate):
        self.gate = gate

    def reset(self, indices=None) -> None:
        pass

    def __call__(self, obs):
        return self.gate(obs)

    def applied(self, u) -> None:
        pass


def gate_runtime(gate, context: ControlContext):
    """The per-episode state of a gate (``None`` for no gate): ``reset(indices)``, ``g = rt(obs)``
    and ``rt.applied(u)`` after the torque is sent."""
    if gate is None:
        return None
    return gate.runtime(context) if isinstance(gate, ObserverGate) else _Stateless(gate)


def check_two_link(n_joints: int) -> None:
    """Residual RL's features, gate and bound are the two-link arm's (one free joint, two torques):
    a clear error on an arm of more joints."""
    if n_joints != 2:
        raise ValueError(f"Residual RL runs on the two-link tasks (circle, offset_circle, wall); this arm has {n_joints} "
                         "joints, and its features (one free joint, two torques) have no n-joint form yet. Evaluate "
                         "the scripted baselines on it with crobot-eval -t wall3.")  # fmt: skip


GATES = {"error": ResidualGate, "observer": ObserverGate}


def as_gate(gate) -> ResidualGate | ObserverGate | None:
    """``None``, a gate, or a mapping of its fields (from YAML) with an optional ``kind``
    (``error``, the default: :class:`ResidualGate`; ``observer``: :class:`ObserverGate`)."""
    if gate is None or isinstance(gate, (ResidualGate, ObserverGate)):
        return gate
    if isinstance(gate, dict):
        fields = dict(gate)
        kind = fields.pop("kind", "error")
        if kind not in GATES:
            raise ValueError(f"gate kind must be one of {', '.join(GATES)}, got {kind!r}.")
        return GATES[kind](**fields)
    raise ValueError(f"gate must be a mapping {{angle_deg: ..., force: ...}} (or {{kind: observer, accel: ..., force: ...}}) "
                     f"or None, got {gate!r}.")  # fmt: skip


def gate_config(gate) -> dict | None:
    """A gate as the mapping ``residual.yml`` records (``as_gate``'s inverse)."""
    if gate is None:
        return None
    fields = {k: getattr(gate, k) for k in gate.__dataclass_fields__}
    return {"kind": "observer", **fields} if isinstance(gate, ObserverGate) else fields


def gated(runtime, obs, r: np.ndarray, u_base: np.ndarray) -> np.ndarray:
    """The residual torque applied: ``r``, or ``g r`` with a gate's runtime (:func:`gate_runtime`),
    which then records the torque sent, ``u_base + g r``."""
    if runtime is None:
        return r
    out = runtime(obs) * r
    runtime.applied(u_base + out)
    return out


class ResidualFilter:
    """The residual torque's first-order filter (see the module docstring), for one arm
    (``r`` of shape ``(2,)``) or a batch (``(N, 2)``, set by the first call's actions)."""

    def __init__(self, scale: np.ndarray, filter_time: float, dt: float):
        if not (math.isfinite(filter_time) and filter_time >= 0):
            raise ValueError(f"filter_time must be >= 0 [s], got {filter_time!r}.")
        self.scale = scale
        self.alpha = 1.0 if filter_time == 0 else 1.0 - math.exp(-dt / filter_time)
        self.r = np.zeros(2)

    def reset(self, indices=None) -> None:
        """Zero the residual of every arm (back to one arm's shape), or of the arms ``indices``."""
        if indices is None:
            self.r = np.zeros(2)
        else:
            self.r[indices] = 0.0

    def __call__(self, action: np.ndarray) -> np.ndarray:
        target = self.scale * np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        if self.r.shape != target.shape:  # the first call of a batch: one residual per arm
            self.r = np.broadcast_to(self.r, np.broadcast_shapes(self.r.shape, target.shape)).copy()
        self.r = self.r + self.alpha * (target - self.r)
        return self.r


def _check_scale(scale) -> np.ndarray:
    message = f"residual scale must be a number or two numbers in (0, {MAX_SCALE}] N m per joint, got {repr(scale)[:40]}."
    values = scale if isinstance(scale, (list, tuple, np.ndarray)) else [scale]
    if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)) for v in np.ravel(values)):
        raise ValueError(message)
    try:
        s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,)).copy()
    except ValueError:
        raise ValueError(message) from None
    if not (np.all(np.isfinite(s)) and np.all(s > 0) and np.all(s <= MAX_SCALE)):
        raise ValueError(message)
    return s


def as_feature_scales(fs) -> FeatureScales:
    """``None`` (the defaults), a :class:`FeatureScales`, or a mapping of its fields."""
    if fs is None:
        return FeatureScales()
    if isinstance(fs, FeatureScales):
        return fs
    if not isinstance(fs, dict):
        raise ValueError(f"feature_scales must be a mapping of {', '.join(FeatureScales.__dataclass_fields__)} or null, got {repr(fs)[:40]}.")
    unknown = sorted(set(fs) - set(FeatureScales.__dataclass_fields__))
    if unknown:
        raise ValueError(f"feature_scales: unknown key(s) {', '.join(map(str, unknown))}; known: {', '.join(FeatureScales.__dataclass_fields__)}.")
    bad = [k for k, v in fs.items() if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0)]
    if bad:
        raise ValueError(f"feature_scales.{bad[0]} must be a positive finite number, got {repr(fs[bad[0]])[:40]}.")
    return FeatureScales(**fs)


class _ZeroBase:
    """``base=None``: plain RL."""

    def __call__(self, obs, indices=None):
        return np.zeros(np.shape(obs)[:-1] + (2,))

    def reset(self, indices=None):
        pass


def make_base(base: str | None, context: ControlContext):
    """The base controller by name (any registered baseline), or zero torque for ``None``/``"none"``."""
    if base is None or base == "none":
        return _ZeroBase()
    return get_policy_factory(base)(context)


class ResidualController:
    """The residual controller, written once: ``u = u_base(obs) + g r``, ``r`` the filtered,
    bounded residual of the network's action ``a`` (see the module docstring), ``g`` the gate's
    weight (1 without one), and the features the network reads. One arm (``obs`` of shape
    ``(9,)``) or a batch (``(N, 9)``: base, filter and gate batched). The training wrapper, the
    evaluation policy and the batched training env are three adapters of it.

    Args:
        context: the scenario's control context (the base is built from its nominal model).
        base: name of the base controller (``adaptive_vsc``, ``computed_torque``...) or ``None``.
        scale: residual torque bound [N m], a number or one per joint, at most :data:`MAX_SCALE`.
        feature_scales: :class:`FeatureScales` (a mapping of its fields from YAML).
        filter_time: the residual filter's time constant [s] (0: no filter).
        gate: :class:`ResidualGate` or :class:`ObserverGate` (or a mapping of its fields), or None: the
            residual always in full.
    """

    def __init__(self, context: ControlContext, base: str | None = "adaptive_vsc", scale=20.0, feature_scales=None,
                 filter_time: float = 0.02, gate=None):  # fmt: skip
        check_two_link(context.nominal.n)
        self.base_name = base
        self.gate = as_gate(gate)
        self.scale = _check_scale(scale)
        self.feature_scales = as_feature_scales(feature_scales)
        self.filter_time = float(filter_time)
        self.base = make_base(base, context)
        self.filter = ResidualFilter(self.scale, self.filter_time, context.control_period)
        self._gate = gate_runtime(self.gate, context)

    def reset(self, indices=None, batch: int | None = None) -> None:
        """A new episode for every arm (``batch`` arms, else one or the last batch's size) or for
        the arms ``indices`` of a batch: base state, residual and gate back to their start."""
        if indices is None:
            self.base.reset()
            self.filter.reset()
            if batch is not None:
                self.filter.r = np.zeros((batch, 2))
        else:
            self.base.reset(indices)
            self.filter.reset(indices)
        if self._gate is not None:
            self._gate.reset(indices)

    def base_torque(self, obs, indices=None) -> np.ndarray:
        """The base controller's torque on ``obs`` (of the arms ``indices`` of a batch)."""
        return np.asarray(self.base(obs) if indices is None else self.base(obs, indices=indices), dtype=np.float64)

    def features(self, obs, u_base) -> np.ndarray:
        """What the network reads: :func:`residual_features` of ``obs``, the base torque and the residual."""
        return residual_features(obs, u_base, self.filter.r, self.scale, self.feature_scales)

    def residual(self, action, obs, u_base) -> np.ndarray:
        """The residual torque applied for the network's ``action`` on ``obs``: filtered, bounded
        by ``scale``, weighted by the gate (which records ``u_base + r`` as sent)."""
        return gated(self._gate, obs, self.filter(action), u_base)


class _ControllerSettings:
    """The settings of an adapter's :class:`ResidualController`, read as its own attributes."""

    controller: ResidualController
    base_name = property(lambda self: self.controller.base_name)
    scale = property(lambda self: self.controller.scale)
    feature_scales = property(lambda self: self.controller.feature_scales)
    filter_time = property(lambda self: self.controller.filter_time)
    gate = property(lambda self: self.controller.gate)
    base = property(lambda self: self.controller.base)
    filter = property(lambda self: self.controller.filter)


class ResidualWrapper(_ControllerSettings, gym.Wrapper):
    """Training env of a residual policy on ``ConstrainedArm-v1``: its :class:`ResidualController`
    between the agent and the env.

    Args:
        env: a ``ConstrainedArm-v1`` env.
        base, scale, feature_scales, filter_time, gate: the :class:`ResidualController`'s.

    ``info`` gains ``base_torque`` and ``residual_torque`` (what is applied, after the gate); the
    reward is the env's.
    """

    def __init__(self, env: gym.Env, base: str | None = "adaptive_vsc", scale=20.0, feature_scales=None,
                 filter_time: float = 0.02, gate=None):  # fmt: skip
        super().__init__(env)
        self.controller = ResidualController(env.unwrapped.control_context, base, scale, feature_scales, filter_time, gate)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(len(FEATURE_NAMES),), dtype=np.float32)
        self._u_base = np.zeros(2)
        self._obs = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.controller.reset()
        self._u_base = self.controller.base_torque(obs)
        self._obs = obs
        return self.controller.features(obs, self._u_base), info

    def step(self, action):
        r = self.controller.residual(action, self._obs, self._u_base)
        obs, reward, terminated, truncated, info = self.env.step(self._u_base + r)
        info["base_torque"], info["residual_torque"] = self._u_base, r.copy()
        self._u_base = self.controller.base_torque(obs)
        self._obs = obs
        return self.controller.features(obs, self._u_base), reward, terminated, truncated, info


def _actor_shape(model) -> tuple[int | None, int | None]:
    """``(inputs, outputs)`` of an actor read from a file (:class:`agents.actor.MlpActor`, bare or
    behind an observation normalisation), or ``(None, None)`` for any other model."""
    actor = getattr(model, "actor", model)
    weights = getattr(actor, "weights", None)
    if not weights:
        return None, None
    return weights[0].shape[1], weights[-1].shape[0]


class ResidualPolicy(_ControllerSettings):
    """A trained residual policy behind the project's Policy interface (for ``crobot-eval``):
    its :class:`ResidualController` around the network, for one arm, ``(9,) -> (2,)``, or a
    batch, ``(N, 9) -> (N, 2)``.

    Args:
        model: anything with SB3's ``predict(obs, deterministic=True)``.
        context: the scenario's control context (the base is built from its nominal model).
        base, scale, feature_scales, filter_time, gate: as the :class:`ResidualWrapper` it was trained in.

    Signals: ``residual_torque`` and the base's own signals.
    """

    batched = True

    def __init__(self, model, context: ControlContext, base: str | None, scale, feature_scales=None,
                 filter_time: float = 0.02, gate=None):  # fmt: skip
        self.controller = ResidualController(context, base, scale, feature_scales, filter_time, gate)  # checks the arm first
        inputs, outputs = _actor_shape(model)
        if (inputs, outputs) not in ((None, None), (len(FEATURE_NAMES), 2)):
            raise ValueError(f"The residual actor maps {inputs} inputs to {outputs} outputs; residual RL's are "
                             f"{len(FEATURE_NAMES)} features to 2 torques (a file of another policy or task?).")  # fmt: skip
        self.model = model
        self.signals: dict = {}

    def reset(self) -> None:
        self.controller.reset()
        self.signals = {}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        c = self.controller
        u_base = c.base_torque(obs)
        action, _ = self.model.predict(c.features(obs, u_base), deterministic=True)
        r = c.residual(action, obs, u_base)
        self.signals = {**getattr(c.base, "signals", {}), "residual_torque": r.copy()}
        return u_base + r
