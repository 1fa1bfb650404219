"""The built-in plant torques (friction, step, pulses, noise) in a compiled control period.

A family's plant torques on a batch of two-link arms (:func:`~crobot_gym.perturbations.batching.stacked_torque_fn`)
are each kind's stacked form, summed in the members' order. Where every kind is a built-in one and
appears once per member, the stacked function also carries a :class:`TorquePlan`: each kind's
per-arm constants as arrays, which :func:`torque_period` hands, with the model's constants, to one
compiled call for the whole period (:func:`~crobot_gym.model.integrator.rk4_period` of
:func:`torque_stage`, the integrator written once). The terms are the formulas below, which the
stacked forms' own loops call too (:mod:`crobot_gym.perturbations.runtime`), summed in the same
order, and the friction's ``tanh`` is NumPy's on the same ``(2, N)`` array: its own loop, called
from the kernel (:mod:`crobot_gym.model._ufunc`), or ``np.tanh`` called back in Python (numba's
``objmode``) where that loop is not had. NumPy's ``tanh`` is not the C library's, which a
compiled ``tanh`` would call. So a period gives the bits of the Python integration it replaces
(``tests/test_jit.py``), at about a tenth of its cost on a few arms (docs/speed.md).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numba
import numpy as np

from crobot_gym.model._jit import jitable, kernel, kernel_array, unsignalled
from crobot_gym.model._ufunc import call_loop, loop_of
from crobot_gym.model.constrained import _accelerate_kernel, _reduced_terms_kernel, end_state_of
from crobot_gym.model.integrator import rk4_period
from crobot_gym.model.planar import _forward_kernel, _residual_kernel, _state_kernel
from crobot_gym.model.surfaces import sigma_kernel

#: The codes of the time-only kinds in :attr:`TorquePlan.order`.
STEP, PULSES, NOISE = 1, 2, 3


# ------------------------------------------------------------------ the terms, for one arm
@jitable
def step_on(t, t0, t1):
    """Whether a step disturbance of ``[t0, t1)`` acts at ``t``."""
    return t0 <= t and t < t1


@jitable
def pulse_sign(t, start, ends, sign, i):
    """The sign of arm ``i``'s first pulse on at ``t`` (``start <= t < ends``; where pulses overlap,
    the first one wins), 0.0 where none is; ``start``, ``ends``, ``sign``: ``(arms, pulses)``, the
    arm's row read in place (a row's view, made at every stage of every arm, cost more than the
    comparisons: docs/speed.md)."""
    for p in range(start.shape[1]):
        if start[i, p] <= t and t < ends[i, p]:
            return sign[i, p]
    return 0.0


@jitable
def noise_index(t, dt, top):
    """The noise sample at ``t``: ``min(int(t / dt + 1e-9), top)``."""
    return min(np.int64(t / dt + 1e-9), top)


# ------------------------------------------------------------------ the plan
class TorquePlan(NamedTuple):
    """Each built-in kind's per-arm constants for :func:`torque_stage` and
    :func:`planar_torque_stage` (arrays over the batch's ``n`` arms and the arm's joints,
    zero-size for a kind no member has): ``order``, the time-only kinds' codes in the order they
    are summed; ``friction``, whether the friction (the one state-dependent kind) is added after
    them. The kernels take its fields in this order."""

    order: np.ndarray  #: (kinds,) int64: STEP, PULSES, NOISE in summing order
    friction: bool
    minus_b: np.ndarray  #: (joints, n) minus the viscous coefficients
    coulomb: np.ndarray  #: (joints, n)
    smoothing: np.ndarray  #: (n,)
    step_torque: np.ndarray  #: (joints, n)
    step_start: np.ndarray  #: (n,)
    step_end: np.ndarray  #: (n,)
    pulse_start: np.ndarray  #: (n, pulses)
    pulse_end: np.ndarray  #: (n, pulses)
    pulse_sign: np.ndarray  #: (n, pulses)
    pulse_torque: np.ndarray  #: (joints, n)
    noise_seqs: object  #: a numba typed List of the noise members' ``(arms, samples, joints)`` sequences
    noise_member: np.ndarray  #: (n,) int64: the arm's member in ``noise_seqs`` (-1: no noise)
    noise_row: np.ndarray  #: (n,) int64: the arm's row in its member's sequences
    noise_top: np.ndarray  #: (n,) int64: the arm's last sample
    noise_dt: float


def plan_of(kinds: list, n: int, joints: int = 2) -> TorquePlan | None:
    """The plan of a stacked function's kinds, ``[(time_only, stacked torque)]`` in their summing
    order (time-only ones first), or None where one is not a built-in kind's or a kind appears twice."""
    plans = [getattr(fn, "plan", None) for _, fn in kinds]
    names = [p[0] for p in plans if p is not None]
    if len(names) != len(plans) or len(set(names)) != len(names):
        return None
    given = {p[0]: p[1:] for p in plans}
    empty2, empty1, emptyp = np.zeros((joints, 0)), np.zeros(0), np.zeros((0, 0))
    minus_b, coulomb, smoothing = given.get("friction", (empty2, empty2, empty1))
    sa, s0, s1 = given.get("step", (empty2, empty1, empty1))
    ps, pe, psg, pa = given.get("pulses", (emptyp, emptyp, emptyp, empty2))
    seqs = _no_sequences()
    member, row, top = np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    dt = 1.0
    if "noise" in given:
        parts, dt, top, seqs = given["noise"]
        for m, (j, idx) in enumerate(parts):  # each member's arms: where they sit, their rows
            member[j], row[j] = m, idx
    codes = {"step": STEP, "pulses": PULSES, "noise": NOISE}
    order = np.array([codes[p[0]] for p in plans if p[0] in codes], dtype=np.int64)
    f = [kernel_array(np.asarray(x, dtype=np.float64))
         for x in (minus_b, coulomb, smoothing, sa, s0, s1, ps, pe, psg, pa)]  # fmt: skip
    return TorquePlan(order, "friction" in given, *f, seqs, member, row, np.array(top, dtype=np.int64), float(dt))


def typed_sequences(arrays) -> object:
    """The noise members' sequences as the kernels take them, a numba typed List (each array as it
    is: C-contiguous float64, updated in place at an arm's reset, so a list stays valid for as
    long as its arrays live; building one costs about 5 us and 2-3 us an array). The list is made and filled
    by two cached kernels: numba's own ``List.empty_list`` and ``append`` compile the list's
    methods in every process that makes its first list (0.5-0.6 s)."""
    out = _empty_sequences()
    for a in arrays:
        _append_sequence(out, a)
    return out


@kernel
def _empty_sequences():
    """An empty typed List of the noise's sequences (see :func:`typed_sequences`)."""
    return numba.typed.List.empty_list(numba.types.float64[:, :, ::1])


@kernel
def _append_sequence(seqs, a):
    """``seqs.append(a)`` in a kernel (see :func:`typed_sequences`)."""
    seqs.append(a)


@functools.cache
def _no_sequences() -> object:
    """The empty typed List of a plan without noise, made at its first use, not at import."""
    return typed_sequences([])


# ------------------------------------------------------------------ the period
@jitable
def timed_torques(t, joints, order, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt):
    """The time-only plant torques ``(joints, N)`` at the stage times ``t`` ``(N,)``, summed kind by
    kind in ``order`` from 0.0 (a kind an arm's member lacks adds its exact 0.0), as
    :func:`~crobot_gym.perturbations.batching.stacked_torque_fn` sums them."""
    n = t.shape[0]
    tau = np.zeros((joints, n))
    held, seq = -1, seqs[0] if len(seqs) > 0 else np.zeros((0, 0, 0))
    for code in order:
        for i in range(n):
            if code == STEP:
                on = step_on(t[i], s0[i], s1[i])
                for d in range(joints):
                    tau[d, i] = tau[d, i] + (sa[d, i] if on else 0.0)
            elif code == PULSES:
                s = pulse_sign(t[i], ps, pe, psg, i)
                for d in range(joints):
                    tau[d, i] = tau[d, i] + pa[d, i] * s
            elif member[i] < 0:  # NOISE, on an arm of a member without it
                for d in range(joints):
                    tau[d, i] = tau[d, i] + 0.0
            else:
                if member[i] != held:  # a member's arms are consecutive: its sequences taken once
                    held, seq = member[i], seqs[member[i]]
                k = noise_index(t[i], ndt, top[i])
                for d in range(joints):
                    tau[d, i] = tau[d, i] + seq[row[i], k, d]
    return tau


@jitable
def add_friction(tau, w, minus_b, coulomb, smoothing, tanh):
    """``tau += -b w - c tanh(w / smoothing)`` at the joint velocities ``w`` ``(joints, N)``, the
    ``tanh`` NumPy's on the ``(joints, N)`` array the friction's stacked form takes it of: its
    loop at the address ``tanh`` (:func:`tanh_loop`), or, where that is 0, ``np.tanh`` called
    back in Python (numba's ``objmode``: the same bits, about 3 us a call)."""
    joints, n = w.shape
    x = np.empty((joints, n))
    for d in range(joints):
        for i in range(n):
            x[d, i] = w[d, i] / smoothing[i]
    th = np.empty((joints, n))
    if tanh != 0:
        call_loop(tanh, x, th)
    else:
        with numba.objmode(back="float64[:, ::1]"):
            back = np.ascontiguousarray(np.tanh(x))
        for d in range(joints):
            for i in range(n):
                th[d, i] = back[d, i]
    for d in range(joints):
        for i in range(n):
            tau[d, i] = tau[d, i] + (minus_b[d, i] * w[d, i] - coulomb[d, i] * th[d, i])


@jitable
def torque_stage(data, t, q1, qd1, cache, cached):
    """One stage of :func:`~crobot_gym.model.integrator.rk4_period` for a batch of two-link arms
    (``q1, qd1, t`` of shape ``(N,)``) under the held torques and the plan's plant torques: the
    model's reduced terms (:func:`~crobot_gym.model.constrained.reduce_entries`, the cache), the
    time-only torques summed in the plan's order from 0.0, the friction at ``(q1', q2')`` added,
    and :func:`~crobot_gym.model.constrained.accelerate` under ``u + tau``."""
    (constants, q2, kind, surface_constants, sigma_kind, sigma_rows, u1, u2, tanh, order, friction, minus_b, coulomb,
     smoothing, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt) = data  # fmt: skip
    n = q1.shape[0]
    if cached:
        terms = cache
    else:
        q2n = sigma_kernel(q1, sigma_kind, sigma_rows) if sigma_kind >= 0 else q2
        terms = _reduced_terms_kernel(q1, q2n, qd1, constants, kind, surface_constants)
    tau = timed_torques(t, 2, order, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt)
    if friction:
        w = np.empty((2, n))
        for i in range(n):
            w[0, i], w[1, i] = qd1[i], -terms[0, i] / terms[1, i] * qd1[i]  # q2' = -(J1 / J2) q1'
        add_friction(tau, w, minus_b, coulomb, smoothing, tanh)
    a, b = np.empty(n), np.empty(n)
    for i in range(n):
        a[i], b[i] = u1[i] + tau[0, i], u2[i] + tau[1, i]
    out = _accelerate_kernel(terms, a, b)
    return out[0], out[1], terms


@kernel
def _torque_period_kernel(q1, qd1, u1, u2, dt, n_substeps, t0, constants, q2, kind, surface_constants, sigma_kind,
                          sigma_rows, level, terms0, cached, tanh, order, friction, minus_b, coulomb, smoothing, sa,
                          s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt):  # fmt: skip
    """:func:`~crobot_gym.model.integrator.rk4_period` of :func:`torque_stage` for a batch: the
    ``(7, N)`` end state of :func:`~crobot_gym.model.constrained.end_state_of` and the ``(7, N)``
    terms there, as the model's period kernel gives them."""
    data = (constants, q2, kind, surface_constants, sigma_kind, sigma_rows, u1, u2, tanh, order, friction, minus_b,
            coulomb, smoothing, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt)  # fmt: skip
    q, v, lam, terms = rk4_period(torque_stage, data, q1, qd1, dt, n_substeps, t0, terms0, cached)
    n = q.shape[0]
    out = np.empty((7, n))
    per_arm, q2_each = constants.shape[0] > 1, q2.shape[0] > 1
    sigma_each, level_each = sigma_rows.shape[0] > 1, level.shape[0] > 1
    for i in range(n):
        end_state_of(out, i, q[i], v[i], lam[i], terms[2, i], constants[i if per_arm else 0], (kind, surface_constants),
                     sigma_kind, sigma_rows[i if sigma_each else 0], q2[i if q2_each else 0],
                     level[i if level_each else 0])  # fmt: skip
    return out, terms


def torque_period(plan: TorquePlan, model, q1, qd1, u1, u2, dt, n_substeps, t0, terms0):
    """One control period of ``model`` (a two-link :class:`~crobot_gym.model.constrained.ConstrainedModel`
    or :class:`~crobot_gym.model.constrained.StackedModel` on a kernel's surface) under ``plan``'s
    plant torques in one compiled call: ``(end state, terms)`` as ``model._period_end`` gives them,
    or None where the arguments are not a batch's arrays the kernel takes (the caller then
    integrates in Python)."""
    args = model._period_args
    n = plan.noise_member.shape[0]
    if args is None or model._constants.shape[0] not in (1, n):  # (a stacked model has one row per arm)
        return None
    for x in (q1, qd1, u1, u2, t0):
        if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (n,)):
            return None
    cached, tanh = terms0 is not None, tanh_loop()
    return unsignalled(_torque_period_kernel, kernel_array(q1), kernel_array(qd1), kernel_array(u1), kernel_array(u2),
                       float(dt), int(n_substeps), kernel_array(t0), model._constants, *args,
                       kernel_array(terms0) if cached else _NO_TERMS, cached, np.uint64(tanh), *plan)  # fmt: skip


def tanh_loop() -> int:
    """The address of NumPy's float64 ``tanh`` loop for the kernels (:func:`crobot_gym.model._ufunc.loop_of`:
    checked to give ``np.tanh``'s bits), or 0 (they then call ``np.tanh`` back in Python)."""
    return loop_of(np.tanh)


#: The terms the kernel reads when it has none (not read: ``cached`` is False).
_NO_TERMS = np.zeros((7, 1))


@jitable
def planar_torque_stage(data, t, q1, qd1, cache, cached):
    """:func:`torque_stage` for a batch of ``n``-joint arms (``q1, qd1`` of shape ``(N, k)``):
    every joint's state (:func:`~crobot_gym.model.planar.manifold_state`), the plant torques
    there, and :func:`~crobot_gym.model.planar.forward_of` under ``u + tau`` (no cache: the
    ``n``-joint model has none)."""
    (l, mass, rotor, g, surface, u, tanh, order, friction, minus_b, coulomb, smoothing, sa, s0, s1, ps, pe, psg, pa,
     seqs, member, row, top, ndt) = data  # fmt: skip
    n, joints = u.shape
    q, qd = _state_kernel(l, surface, q1, qd1)
    tau = timed_torques(t, joints, order, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top, ndt)
    if friction:
        w = np.empty((joints, n))
        for d in range(joints):
            for i in range(n):
                w[d, i] = qd[i, d]
        add_friction(tau, w, minus_b, coulomb, smoothing, tanh)
    uu = np.empty((n, joints))
    for i in range(n):
        for d in range(joints):
            uu[i, d] = u[i, d] + tau[d, i]
    qdd1, lam = _forward_kernel(l, mass, rotor, g, surface, q1, qd1, uu)
    return qdd1, lam, cache


@kernel
def _planar_torque_period_kernel(l, mass, rotor, g, surface, q1, qd1, u, dt, n_substeps, t0, tanh, order, friction,
                                 minus_b, coulomb, smoothing, sa, s0, s1, ps, pe, psg, pa, seqs, member, row, top,
                                 ndt):  # fmt: skip
    """:func:`~crobot_gym.model.integrator.rk4_period` of :func:`planar_torque_stage` for a batch,
    and what an env reads at the end, as the ``n``-joint period kernel gives it: ``(q1, q1',
    lambda, q, q', (psi, |grad phi|))``."""
    data = (l, mass, rotor, g, surface, u, tanh, order, friction, minus_b, coulomb, smoothing, sa, s0, s1, ps, pe, psg,
            pa, seqs, member, row, top, ndt)  # fmt: skip
    q1, qd1, lam, _ = rk4_period(planar_torque_stage, data, q1, qd1, dt, n_substeps, t0, _NO_CACHE, False)
    q, qd = _state_kernel(l, surface, q1, qd1)
    return q1, qd1, lam, q, qd, _residual_kernel(l, surface, q)


def planar_torque_period(plan: TorquePlan, model, q1, qd1, u, dt, n_substeps, t0):
    """One control period of an ``n``-joint ``model`` (a :class:`~crobot_gym.model.planar.PlanarConstrainedModel`
    or :class:`~crobot_gym.model.planar.StackedPlanarModel` on a kernel's surface) under ``plan``'s
    plant torques in one compiled call: ``(q1, q1', lambda, q, q', (psi, |grad phi|))``, or None
    where the arguments are not the ``(N, k)``, ``(N, n)`` and ``(N,)`` rows the kernel takes."""
    n = plan.noise_member.shape[0]
    if not (isinstance(u, np.ndarray) and u.shape == (n, model.n) and isinstance(t0, np.ndarray) and t0.shape == (n,)):
        return None
    if not (isinstance(q1, np.ndarray) and q1.shape == qd1.shape == (n, model.k)):
        return None
    return unsignalled(_planar_torque_period_kernel, *model._arm_args, kernel_array(q1), kernel_array(qd1),
                       kernel_array(u), float(dt), int(n_substeps), kernel_array(t0), np.uint64(tanh_loop()),
                       *plan)  # fmt: skip


#: What the ``n``-joint stage passes on as its cache (none: not read).
_NO_CACHE = np.zeros((1, 1))

