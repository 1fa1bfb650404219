"""The per-episode side of the perturbations: :class:`Runtime` (what a perturbation does to
``n`` arms during an episode: actuate, torque, sense), each kind's runtime, and
:class:`EpisodePerturbations`, a scenario's runtimes composed in order. The specs that make them
are in :mod:`crobot_gym.perturbations.specs`."""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

from crobot_gym.model._jit import jitable, kernel, kernel_array
from crobot_gym.perturbations.batching import _summed
from crobot_gym.perturbations.compiled import noise_index, pulse_sign, step_on, typed_sequences

if TYPE_CHECKING:
    from crobot_gym.perturbations.specs import (
        ActuatorLag,
        Delay,
        EncoderNoise,
        ForceSensor,
        ImpulseDisturbance,
        JointFriction,
        NoiseDisturbance,
        Saturation,
        StepDisturbance,
    )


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

    def __init__(self, n: int, d: int, chunk: int = 256):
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
        arms = kernel_index(idx)
        out, ok = _draw_kernel(self.buf, self.pos, arms)
        if not ok:  # an arm's chunk is used up (every chunk steps): refill those, then draw
            self.refill_spent(arms)
            out, ok = _draw_kernel(self.buf, self.pos, arms)
        return out

    def refill_spent(self, arms: np.ndarray) -> None:
        """Refill the chunks of those of ``arms`` that have no draw left in theirs."""
        for i in arms[self.pos[arms] >= self.chunk]:
            self._refill(i)


def kernel_index(idx) -> np.ndarray:
    """Arm indices as the kernels here take them: a C-contiguous, writable int64 array (the batched
    env's array of all its arms is read-only, which would compile a kernel a second time)."""
    if type(idx) is np.ndarray and idx.dtype == np.int64 and idx.flags.c_contiguous and idx.flags.writeable:
        return idx
    return np.array(idx, dtype=np.int64)


@kernel
def _draw_kernel(buf, pos, idx):
    """``(buf[idx, pos[idx]], True)`` with ``pos[idx]`` advanced, in one compiled loop, or
    ``(empty, False)``, nothing drawn, when an arm of ``idx`` has no sample left in its chunk."""
    chunk, d = buf.shape[1], buf.shape[2]
    for i in idx:
        if pos[i] >= chunk:
            return np.empty((0, d)), False
    out = np.empty((idx.shape[0], d))
    for r in range(idx.shape[0]):
        i = idx[r]
        for c in range(d):
            out[r, c] = buf[i, pos[i], c]
        pos[i] += 1
    return out, True


def _per_joint(value, name: str, joints: int = 2) -> tuple[float, ...]:
    """One value per joint: a number for every joint, or values for the first joints, the last
    one holding for the joints after it (see the module docstring)."""
    v = (float(value),) if np.ndim(value) == 0 else tuple(float(x) for x in value)
    if not (1 <= len(v) <= joints) or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name} must be a number or up to {joints} finite numbers (one per joint), got {value!r}.")
    return v + (v[-1],) * (joints - len(v))


def _where(cond, a, b):
    """``a if cond else b`` for a bool or, elementwise, a bool array."""
    if isinstance(cond, (bool, np.bool_)):
        return a if cond else b
    return np.where(cond, a, b)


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
        minus_b = -b  # torque()'s -b w - c tanh(w / v), every joint in one array operation each

        def torque(t, q, qd):
            w = np.asarray(qd, dtype=np.float64)
            return minus_b * w - c * np.tanh(w / v)

        torque.plan = ("friction", minus_b, c, v)  # what crobot_gym.perturbations.compiled takes
        return torque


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
            return _step_kernel(t, a, t0, t1)  # (joints, n)

        torque.plan = ("step", a, t0, t1)
        return torque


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
            return _pulse_kernel(t, start, ends, sign, a)  # (joints, n)

        torque.plan = ("pulses", start, ends, sign, a)
        return torque


class _Noise(Runtime):
    has_torque = True
    time_only = True

    def __init__(self, p: NoiseDisturbance, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.s = np.asarray(_per_joint(p.std, "NoiseDisturbance.std", joints))
        self.len = int(math.ceil(duration / dt)) + 2
        self.a = math.exp(-2 * math.pi * p.bandwidth * dt)
        self.seq = np.zeros((n, self.len, joints))
        self.typed_sequences: dict = {}  # a stack's typed List of its members' seq (stacked), kept by its first runtime

    def reset(self, i, rng):
        n, a, d = self.len, self.a, self.joints
        w = rng.standard_normal((n, d)) * math.sqrt(1 - a * a)  # stationary unit variance
        x = np.empty((n, d))
        x[0] = rng.standard_normal(d)
        _first_order(x, a, w)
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
            k, same = _noise_index(t, dt, top, held[0] if held[0] is not None else top[:0])
            if same:  # k and held[0]: (n,) each
                return held[1]  # stages of one control period share a sample
            out = np.zeros((joints, n))
            for rt, j, idx in parts:  # each member's sequences where they are
                out[:, j] = rt.seq[idx, k[j]].T
            held[0], held[1] = k, out
            return out

        # the members' sequences as one typed List for the compiled period, kept by the first runtime
        # (the arrays are updated in place at a reset; the entry holds its runtimes, so no id is reused)
        runtimes = tuple(rt for rt, _, _ in parts)
        kept = parts[0][0].typed_sequences
        key = tuple(map(id, runtimes))
        if key not in kept:
            kept[key] = (runtimes, typed_sequences([rt.seq for rt in runtimes]))
        torque.plan = ("noise", [(j, idx) for _, j, idx in parts], dt, top, kept[key][1])
        return torque


# The stacked forms' loops over the arms, compiled: each the same comparisons and products as the
# NumPy expression it replaced (docs/speed.md), which cost a few us a call on a few arms, at every
# new stage time of the integrator (7 of the 9 stages of a control period).
@kernel
def _step_kernel(t, a, t0, t1):
    """``np.where((t0 <= t) & (t < t1), a, 0.0)``: the step's ``(joints, n)`` torques at ``t`` ``(n,)``."""
    out = np.empty(a.shape)
    for i in range(a.shape[1]):
        on = step_on(t[i], t0[i], t1[i])
        for d in range(a.shape[0]):
            out[d, i] = a[d, i] if on else 0.0
    return out


@kernel
def _pulse_kernel(t, start, ends, sign, a):
    """The pulses' ``(joints, n)`` torques at ``t`` ``(n,)``: ``a`` times the sign of the first pulse
    on (``start <= t < ends``; where pulses overlap, the first one wins, as :meth:`_Impulse.torque`),
    0 where none is (``a * 0.0``: -0.0 for a negative ``a``, as NumPy's product gave)."""
    out = np.empty(a.shape)
    for i in range(start.shape[0]):
        s = pulse_sign(t[i], start, ends, sign, i)
        for d in range(a.shape[0]):
            out[d, i] = a[d, i] * s
    return out


@kernel
def _noise_index(t, dt, top, held):
    """``(k, same)``: each arm's sample index at ``t``, ``min(int(t / dt + 1e-9), top)``, and
    whether it is ``held``, the indices of the last call (an empty ``held``: no last call)."""
    k = np.empty(t.shape[0], dtype=np.int64)
    same = held.shape[0] == t.shape[0]
    for i in range(t.shape[0]):
        k[i] = noise_index(t[i], dt, top[i])
        same = same and k[i] == held[i]
    return k, same


@kernel
def _first_order(x, a, w):
    """``x[j] = a x[j-1] + w[j]`` for ``j >= 1``, in place from ``x[0]``: the noise's first-order
    filter, compiled. The same bits as ``scipy.signal.lfilter([1], [1, -a], w[1:], zi=a x[0])``,
    which this replaced (``tests/test_scenarios.py``): that import took about 1 s of every process
    that drew a noise (``scipy.signal`` loads ``scipy.stats``), more than its episodes' filters."""
    for j in range(1, x.shape[0]):
        for k in range(x.shape[1]):
            x[j, k] = a * x[j - 1, k] + w[j, k]


class _Saturation(Runtime):
    has_actuate = True

    def __init__(self, p: Saturation, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.lim = p.limit

    def actuate(self, idx, k, u):
        return np.minimum(np.maximum(u, -self.lim), self.lim)  # np.clip's values without its wrapper's 1-2 us


class _Lag(Runtime):
    has_actuate = True

    def __init__(self, p: ActuatorLag, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.alpha = 1.0 - math.exp(-dt / p.time_constant)
        self.state = np.zeros((n, joints))

    def reset(self, i, rng):
        self.state[i] = 0.0

    def actuate(self, idx, k, u):
        if isinstance(idx, np.ndarray) and np.ndim(u) == 2:  # a batch's arms: one compiled loop, the same arithmetic
            return _lag_kernel(self.state, kernel_index(idx), kernel_array(u), self.alpha)
        s = self.state[idx]
        s = s + self.alpha * (u - s)
        self.state[idx] = s
        return s


@kernel
def _lag_kernel(state, idx, u, alpha):
    """:meth:`_Lag.actuate` on a batch's rows ``u``: each arm's ``s + alpha (u - s)``, kept in
    ``state`` and returned (a new array)."""
    out = np.empty(u.shape)
    for r in range(idx.shape[0]):
        i = idx[r]
        for d in range(u.shape[1]):
            s = state[i, d]
            s = s + alpha * (u[r, d] - s)
            state[i, d] = s
            out[r, d] = s
    return out


class _Force(Runtime):
    has_sense = True

    def __init__(self, p: ForceSensor, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.p = p
        self.alpha = 1.0 if p.time_constant == 0 else 1.0 - math.exp(-dt / p.time_constant)
        self.filt = np.zeros(n)
        self.noise = NormalStream(n, 1) if p.noise_std else None
        self._plan = sense_plan([self])

    def reset(self, i, rng):
        self.filt[i] = 0.0
        if self.noise is not None:
            self.noise.reset(i, rng)

    def sense(self, idx, k, m):
        if isinstance(idx, np.ndarray) and m.ndim == 2:  # a batch's arms: one compiled loop, the same arithmetic
            return sense_batch(self._plan, idx, k, m)
        f = self.filt[idx]
        f = f + self.alpha * (m[..., -1] - f)  # lambda, the last entry
        self.filt[idx] = f
        m = m.copy()
        m[..., -1] = f + self.p.bias + (self.p.noise_std * self.noise.draw(idx)[..., 0] if self.noise is not None else 0.0)
        return m


@jitable
def has_draws(idx, buf, pos) -> bool:
    """Whether every arm of ``idx`` has a draw left in its chunk of a :class:`NormalStream`'s
    ``buf``, ``pos``."""
    for i in idx:
        if pos[i] >= buf.shape[1]:
            return False
    return True


# The sensors' arithmetic on row ``r`` of a batch's measurements ``out`` (arm ``i``), in place: what
# the sensor chain's kernel (:func:`_sense_chain_kernel`, a member's sensors or one sensor's own) runs,
# the arithmetic of the sensor's NumPy path for one arm. A draw is the arm's next one of its stream (``buf``, ``pos``).
@jitable
def force_row(out, r, i, filt, alpha, bias, std, noisy, buf, pos):
    """:meth:`_Force.sense`: the filter on lambda (the last entry), the bias and ``std`` times a draw."""
    last = out.shape[1] - 1
    f = filt[i]
    f = f + alpha * (out[r, last] - f)
    filt[i] = f
    if noisy:
        out[r, last] = f + bias + std * buf[i, pos[i], 0]
        pos[i] += 1
    else:
        out[r, last] = f + bias + 0.0


@jitable
def encoder_row(out, r, i, std, buf, pos):
    """:meth:`_Encoder.sense`: ``m + std z``, ``z`` a draw."""
    p = pos[i]
    for c in range(out.shape[1]):
        out[r, c] = out[r, c] + std[c] * buf[i, p, c]
    pos[i] = p + 1


@jitable
def delay_row(out, r, i, kr, buf):
    """:meth:`_Delay.sense` at step ``kr``: the row written at slot ``kr mod len`` of the arm's ring
    ``buf[i]`` and the one ``len - 1`` steps behind read (slot 0 until then)."""
    n, width = buf.shape[1], buf.shape[2]
    w = kr % n
    for c in range(width):
        buf[i, w, c] = out[r, c]
    s = (kr - (n - 1)) % n if kr >= n - 1 else 0
    for c in range(width):
        out[r, c] = buf[i, s, c]


#: What :func:`sense_plan` passes for a sensor a member has not (not read): its floats, and the
#: draws and positions of its stream.
_NO_FLOATS, _NO_DRAWS, _NO_POSITIONS = np.zeros(0), np.zeros((0, 1, 1)), np.zeros(0, dtype=np.int64)


class _Encoder(Runtime):
    has_sense = True

    def __init__(self, p: EncoderNoise, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.std = np.array([p.angle_std] * joints + [p.velocity_std] * joints + [0.0])
        self.noise = NormalStream(n, 2 * joints + 1)
        self._plan = sense_plan([self])

    def reset(self, i, rng):
        self.noise.reset(i, rng)

    def sense(self, idx, k, m):
        if isinstance(idx, np.ndarray) and np.ndim(m) == 2:  # a batch's arms: the draws and the sum in one compiled loop
            return sense_batch(self._plan, idx, k, m)
        return m + self.std * self.noise.draw(idx)


class _Delay(Runtime):
    """A ring of ``steps + 1`` measurements per arm; slot ``k mod (steps + 1)`` is written at
    step ``k`` and the one ``steps`` behind is read (slot 0, the reset measurement, until then)."""

    has_sense = True

    def __init__(self, p: Delay, n, dt, duration, joints=2):
        super().__init__(n, dt, duration, joints)
        self.len = p.steps + 1
        self.buf = np.zeros((n, self.len, 2 * joints + 1))
        self._plan = sense_plan([self])

    def sense(self, idx, k, m):
        n = self.len
        if isinstance(idx, np.ndarray) and m.ndim == 2:  # a batch's arms: one compiled loop
            return sense_batch(self._plan, idx, k, m)
        self.buf[idx, k % n] = m
        return self.buf[idx, np.where(k >= n - 1, (k - (n - 1)) % n, 0)].copy()


#: The codes of the sensors in a chain's ``order`` (:func:`sense_plan`).
FORCE, ENCODER, DELAY = 1, 2, 3


def sense_plan(sensors: list) -> tuple | None:
    """The arguments of :func:`_sense_chain_kernel` after its rows for a member's sensors (or one
    sensor's: its own batch path), in their order, and the noise streams to refill: ``(plan,
    streams)``; or None where a sensor is not a built-in kind's or a kind appears twice (the
    sensors then run one by one, each its own plan). The plan holds the
    runtimes' own arrays (filters, streams, rings: each updated in place), so it stays valid for as
    long as they live."""
    kinds = [type(r) for r in sensors]
    if not sensors or len(set(kinds)) != len(kinds) or not set(kinds) <= {_Force, _Encoder, _Delay}:
        return None
    by = dict(zip(kinds, sensors))
    order = np.array([{_Force: FORCE, _Encoder: ENCODER, _Delay: DELAY}[t] for t in kinds], dtype=np.int64)
    f, e, d = by.get(_Force), by.get(_Encoder), by.get(_Delay)
    f_noise = f.noise if f is not None else None
    plan = (order,
            f.filt if f is not None else _NO_FLOATS, f.alpha if f is not None else 0.0,
            float(f.p.bias) if f is not None else 0.0, float(f.p.noise_std) if f is not None else 0.0, f_noise is not None,
            f_noise.buf if f_noise is not None else _NO_DRAWS, f_noise.pos if f_noise is not None else _NO_POSITIONS,
            e.std if e is not None else _NO_FLOATS, e.noise.buf if e is not None else _NO_DRAWS,
            e.noise.pos if e is not None else _NO_POSITIONS, d.buf if d is not None else _NO_DRAWS)  # fmt: skip
    return plan, [x.noise for x in (f, e) if x is not None and x.noise is not None]


@kernel
def _sense_chain_kernel(idx, k, m, order, f_filt, f_alpha, f_bias, f_std, f_noisy, f_buf, f_pos, e_std, e_buf, e_pos,
                        d_buf):  # fmt: skip
    """A member's sensors on a batch's rows ``m`` (arms ``idx`` at their steps ``k``) in one call, in
    ``order`` (:func:`sense_plan`): each sensor's row function on the rows the one before it gave,
    as the sensors one by one compute them; a copy. Or ``(empty, False)``, nothing changed, when a
    stream has an arm whose chunk is used up (:meth:`EpisodePerturbations.sense` refills it)."""
    for code in order:
        if (code == FORCE and f_noisy and not has_draws(idx, f_buf, f_pos)) or (
                code == ENCODER and not has_draws(idx, e_buf, e_pos)):  # fmt: skip
            return np.empty((0, m.shape[1])), False
    out = m.copy()
    for code in order:
        for r in range(idx.shape[0]):
            if code == FORCE:
                force_row(out, r, idx[r], f_filt, f_alpha, f_bias, f_std, f_noisy, f_buf, f_pos)
            elif code == ENCODER:
                encoder_row(out, r, idx[r], e_std, e_buf, e_pos)
            else:
                delay_row(out, r, idx[r], k[r], d_buf)
    return out, True


def sense_batch(plan: tuple, idx, k, m) -> np.ndarray:
    """A batch's rows ``m`` (arms ``idx`` at their steps ``k``) through the sensors of ``plan``
    (:func:`sense_plan`: a member's chain, or one sensor's own) in one compiled call, the streams
    whose chunks an arm has used up refilled first."""
    (args, streams), arms, steps, rows = plan, kernel_index(idx), kernel_index(k), kernel_array(m)
    out, ok = _sense_chain_kernel(arms, steps, rows, *args)
    if not ok:  # a stream's chunk is used up (every chunk steps): refill, then sense
        for stream in streams:
            stream.refill_spent(arms)
        out, ok = _sense_chain_kernel(arms, steps, rows, *args)
    return out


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
        self._sense_plan = sense_plan(self.sensors)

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
        if self._sense_plan is not None and isinstance(idx, np.ndarray) and np.ndim(m) == 2:  # a batch's arms: one call
            return sense_batch(self._sense_plan, idx, k, m)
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

        return _summed([functools.partial(r.torque, idx) for r in timed], [functools.partial(r.torque, idx) for r in state])
