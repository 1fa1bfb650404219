"""The constrained robot: arm + surface, and its reduced-order model (6).

Generalised coordinates are split as ``q = (q1, q2)``: ``q1`` the ``k = n - m`` free joints and
``q2 = sigma(q1)`` the rest (here ``n = 2``, ``m = 1``). From the constraint Jacobian
``J = [J1 J2]`` (``J2 != 0``) the implicit function theorem gives ``d sigma/d q1 = -J1/J2``, so

    L(q1)   = [1 ; -J1/J2]                (5)
    L'(q1)  = [0 ; -(J' L)/J2]            (from J L = 0, differentiated)
    B1      = D L' + B L
    D L q1'' + B1 q1' + G = u + J^T lambda     (6)

Nothing assumes ``L = [1 0]^T``: that is what the paper's circle happens to give, and an
off-centre circle gives another ``L``. Projecting (6) with ``L^T`` removes lambda (Property 5,
``J L = 0``):

    A q1'' = L^T (u - B1 q1' - G),   A = L^T D L > 0   (Property 3)

and lambda is the rest of (6): ``lambda = (J J^T)^{-1} J (D L q1'' + B1 q1' + G - u)``.

As in :mod:`crobot_gym.model.arm`, the core is written entry by entry, once (:func:`entries_of`
and the functions after it), and runs on floats or on arrays of any shape (one arm or a batch);
:meth:`ConstrainedModel.terms_at` returns the same terms as matrices for matrix-form controllers.
On the built-in surfaces the model's methods call kernels that numba compiles from those same
functions (:mod:`crobot_gym.model._jit`): one call for one arm or a whole batch, with the bits of
the Python run (``tests/test_jit.py``); a :class:`~crobot_gym.model.surfaces.UserSurface` runs
them in Python.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crobot_gym.model import _scalar as xp
from crobot_gym.model._jit import jitable, kernel, kernel_array
from crobot_gym.model.arm import (TwoLinkArm, _cols, ee_jacobian_dot_of, ee_jacobian_of, forward_kinematics_of,
                                  float_trig, gravity_of, inertia_of, trig)  # fmt: skip
from crobot_gym.model.integrator import PeriodEnd, rk4_period
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import (CIRCLE, WALL, Circle, Surface, circle_phi, kernel_sigma, kernel_surface, sigma_kernel,
                                       sigma_of, sigma_one, surface_grad, surface_hess_times, wall_phi)  # fmt: skip


# ---------------------------------------------------------------------- the core
# Plain functions of floats or arrays, which the batched kernels compile too
# (crobot_gym.model._jit): the model's one source.
@jitable
def entries_of(k, tr, surface, qd1, qd2, on_manifold):
    """The entries of (6) in the order of :class:`_Entries`, and ``q2'``.

    Args:
        k: the arm's constant groups ``(a, b, c, g1, g2, l1, l2, j1, j2)`` (:class:`TwoLinkArm`).
        tr: :func:`~crobot_gym.model.arm.trig` at ``(q1, q2)``.
        surface: the surface (a kernel gets its :func:`~crobot_gym.model.surfaces.kernel_surface`).
        qd1, qd2: the joint velocities; with ``on_manifold``, ``q2' = L q1'`` instead of ``qd2``.
    """
    l1, l2 = k[5], k[6]
    x, y = forward_kinematics_of(l1, l2, tr)
    gx, gy = surface_grad(surface, x, y)
    x1, x2, y1, y2 = ee_jacobian_of(l1, l2, tr)
    J1, J2 = gx * x1 + gy * y1, gx * x2 + gy * y2
    l2v = -J1 / J2
    if on_manifold:
        qd2 = l2v * qd1  # on the manifold, q' = L q1'
    # J' = (H p')^T dp/dq + grad^T d/dt(dp/dq)
    hx, hy = surface_hess_times(surface, x, y, x1 * qd1 + x2 * qd2, y1 * qd1 + y2 * qd2)
    xd1, xd2, yd1, yd2 = ee_jacobian_dot_of(l1, l2, tr, qd1, qd2)
    Jd1 = hx * x1 + hy * y1 + gx * xd1 + gy * yd1
    Jd2 = hx * x2 + hy * y2 + gx * xd2 + gy * yd2
    l2_dot = -(Jd1 + Jd2 * l2v) / J2
    d11, d12, d22 = inertia_of(k[0], k[1], k[2], k[7], k[8], tr[2])
    f = k[1] * tr[3]  # the Coriolis factor F12 = m2 l1 l2 sin q2
    g1, g2 = gravity_of(k[3], k[4], tr[0], tr[4])
    # B = [[-f qd2, -f (qd1 + qd2)], [f qd1, 0]];  B1 = D L' + B L
    b1_1 = d12 * l2_dot - f * qd2 - f * (qd1 + qd2) * l2v
    b1_2 = d22 * l2_dot + f * qd1
    # A plain tuple in _Entries' order (this is the innermost loop of the single env).
    return (J1, J2, l2v, l2_dot, d11, d12, d22, f, g1, g2, b1_1, b1_2), qd2


@jitable
def jacobian_of(l1, l2, tr, surface):
    """``(J1, J2)``, the entries of ``J = d psi/d q`` [m^2/rad], at :func:`~crobot_gym.model.arm.trig`'s ``tr``."""
    x, y = forward_kinematics_of(l1, l2, tr)
    gx, gy = surface_grad(surface, x, y)
    x1, x2, y1, y2 = ee_jacobian_of(l1, l2, tr)
    return gx * x1 + gy * y1, gx * x2 + gy * y2


@jitable
def reduce_entries(e, qd1):
    """:meth:`ConstrainedModel.reduced_terms` from :func:`entries_of`'s entries."""
    J1, J2, l2, _, d11, d12, d22, _, g1, g2, b1_1, b1_2 = e
    return J1, J2, l2, d11 + d12 * l2, d12 + d22 * l2, b1_1 * qd1 + g1, b1_2 * qd1 + g2


@jitable
def matrix_entries(e, qd1, qd2):
    """The 18 entries of :class:`ReducedTerms`' matrices, row by row (``D``, ``B``, ``G``, ``J``,
    ``L``, ``L'``, ``B1``), from :func:`entries_of`'s entries at a measured ``q'``."""
    J1, J2, l2, l2_dot, d11, d12, d22, f, g1, g2, b1_1, b1_2 = e
    return (d11, d12, d12, d22, -f * qd2, -f * (qd1 + qd2), f * qd1, 0.0 * f, g1, g2, J1, J2, 1.0, l2, 0.0, l2_dot,
            b1_1, b1_2)


@jitable
def accelerate(terms, u1, u2):
    """:meth:`ConstrainedModel.accelerate`."""
    J1, J2, l2, dl1, dl2, c1, c2 = terms
    qdd1 = (u1 - c1 + l2 * (u2 - c2)) / (dl1 + dl2 * l2)
    return qdd1, (J1 * (dl1 * qdd1 + c1 - u1) + J2 * (dl2 * qdd1 + c2 - u2)) / (J1 * J1 + J2 * J2)


@kernel
def _reduced_terms_kernel(q1, q2, qd1, constants, kind, surface_constants):
    """:func:`reduce_entries` of :func:`entries_of` on the manifold for a batch, as a ``(7, N)``
    array: ``q1, qd1`` of shape ``(N,)``, ``q2`` too or one value for all, ``constants`` the arm's
    groups, one row per arm or one row for all."""
    n, per_arm, q2_each = q1.shape[0], constants.shape[0] > 1, q2.shape[0] > 1
    out = np.empty((7, n))
    surface = (kind, surface_constants)
    for i in range(n):
        c = constants[i if per_arm else 0]
        k = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8])
        e, _ = entries_of(k, trig(q1[i], q2[i if q2_each else 0]), surface, qd1[i], 0.0, True)
        t = reduce_entries(e, qd1[i])
        for j in range(7):
            out[j, i] = t[j]
    return out


@kernel
def _reduced_terms_one(q1, q2, qd1, k, kind, surface_constants):
    """:func:`reduce_entries` of :func:`entries_of` on the manifold for one arm on floats, with
    :func:`~crobot_gym.model.arm.float_trig` (the single env's arithmetic, bit for bit)."""
    c = (k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8])
    e, _ = entries_of(c, float_trig(q1, q2), (kind, surface_constants), qd1, 0.0, True)
    return reduce_entries(e, qd1)


@kernel
def _accelerate_kernel(terms, u1, u2):
    """:func:`accelerate` for a batch: ``terms`` of shape ``(7, N)``, ``u1, u2`` of shape ``(N,)``;
    returns ``(2, N)``: ``q1''`` and ``lambda``."""
    n = terms.shape[1]
    out = np.empty((2, n))
    for i in range(n):
        out[0, i], out[1, i] = accelerate((terms[0, i], terms[1, i], terms[2, i], terms[3, i], terms[4, i], terms[5, i],
                                           terms[6, i]), u1[i], u2[i])  # fmt: skip
    return out


@jitable
def manifold_stage(data, t, q1, qd1, cache, cached):
    """One stage of :func:`~crobot_gym.model.integrator.rk4_period` for one arm on floats in a
    kernel: :meth:`ConstrainedModel.forward` under the held torque, from :func:`entries_of`.

    ``data`` is ``(k, surface, sigma_kind, sigma_constants, q2, u1, u2, one_arm)``: the arm's
    constant groups, the kernel surface, the arm's row of the surface's
    :func:`~crobot_gym.model.surfaces.kernel_sigma` (``sigma_kind < 0``: ``q2`` is fixed), the
    torques, and whether the trigonometry is the single env's
    (:func:`~crobot_gym.model.arm.float_trig`) or a batch's (:func:`~crobot_gym.model.arm.trig`).
    The cache is :func:`reduce_entries`' tuple."""
    k, surface, sigma_kind, sigma_constants, q2, u1, u2, one_arm = data
    if cached:
        terms = cache
    else:
        if sigma_kind >= 0:
            q2 = sigma_of(sigma_kind, sigma_constants, q1)
        tr = float_trig(q1, q2) if one_arm else trig(q1, q2)
        terms = reduce_entries(entries_of(k, tr, surface, qd1, 0.0, True)[0], qd1)
    qdd1, lam = accelerate(terms, u1, u2)
    return qdd1, lam, terms


@kernel
def _period_kernel(q1, qd1, u1, u2, dt, n_substeps, t0, constants, q2, kind, surface_constants, sigma_kind,
                   sigma_constants, level, terms0, cached, one_arm):  # fmt: skip
    """:func:`~crobot_gym.model.integrator.rk4_period` of :func:`manifold_stage` for a batch (one
    arm: ``N = 1``): ``q1, qd1, u1, u2, t0`` of shape ``(N,)``; ``constants``, ``q2``,
    ``sigma_constants`` (``(P, 7)``) and ``level`` (:func:`_residual_kernel`'s) one row per arm or
    one for all (a family's plants stacked: each arm its own); ``terms0`` the ``(7, N)`` terms at
    the start if ``cached``. Returns the ``(7, N)`` array of ``(q1, q2, q1', q2', lambda, psi,
    |grad phi|)`` at the end (what :meth:`ConstrainedModel.advance` reads there: ``sigma_of``,
    ``q2' = l2 q1'`` and :func:`residual_of`, the functions of its other path) and the ``(7, N)``
    terms there."""
    n, per_arm, q2_each = q1.shape[0], constants.shape[0] > 1, q2.shape[0] > 1
    sigma_each, level_each = sigma_constants.shape[0] > 1, level.shape[0] > 1
    out, terms_out = np.empty((7, n)), np.empty((7, n))
    surface = (kind, surface_constants)
    for i in range(n):
        c = constants[i if per_arm else 0]
        k = (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8])
        s = sigma_constants[i if sigma_each else 0]
        sk = (s[0], s[1], s[2], s[3], s[4], s[5], s[6])
        data = (k, surface, sigma_kind, sk, q2[i if q2_each else 0], u1[i], u2[i], one_arm)
        j = i if cached else 0
        cache = (terms0[0, j], terms0[1, j], terms0[2, j], terms0[3, j], terms0[4, j], terms0[5, j], terms0[6, j])
        q, v, lam, terms = rk4_period(manifold_stage, data, q1[i], qd1[i], dt, n_substeps, t0[i], cache, cached)
        for m in range(7):
            terms_out[m, i] = terms[m]
        end_state_of(out, i, q, v, lam, terms[2], c, surface, sigma_kind, s, q2[i if q2_each else 0],
                     level[i if level_each else 0])  # fmt: skip
    return out, terms_out


@jitable
def end_state_of(out, i, q1, qd1, lam, l2, c, surface, sigma_kind, sigma_constants, q2, level):
    """Column ``i`` of a period kernel's ``(7, N)`` end state: ``(q1, q2, q1', q2', lambda, psi,
    |grad phi|)`` of one arm at the period's end (``q2 = sigma(q1)`` by its row of constants, or
    the fixed ``q2``; ``q2' = l2 q1'`` with ``l2`` the last stage's; :func:`residual_of`), what
    :meth:`ConstrainedModel.advance` reads there by these functions on its other path."""
    s = sigma_constants
    e = sigma_of(sigma_kind, (s[0], s[1], s[2], s[3], s[4], s[5], s[6]), q1) if sigma_kind >= 0 else q2
    out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = q1, e, qd1, l2 * qd1, lam
    out[5, i], out[6, i] = residual_of(c, surface, level, q1, e)


@jitable
def residual_of(c, surface, level, q1, q2):
    """``(psi, |grad phi|)`` of one arm (``c`` its constant groups) at ``(q1, q2)`` on a kernel's
    circle or wall, ``level`` what its ``phi`` subtracts (a circle's ``r^2``, a wall's offset)."""
    kind, k = surface
    x, y = forward_kinematics_of(c[5], c[6], trig(q1, q2))
    gx, gy = surface_grad(surface, x, y)
    psi = circle_phi(k[0], k[1], level, x, y) if kind == CIRCLE else wall_phi(k[0], k[1], level, x, y)
    return psi, xp.sqrt(gx * gx + gy * gy)


@kernel
def _residual_kernel(q1, q2, constants, kind, surface_constants, level):
    """:meth:`ConstrainedModel.residual_and_force_scale` on a circle or a wall for a batch: a
    ``(2, N)`` array of ``psi`` and ``|grad phi|``; ``constants`` and ``level`` (what ``phi``
    subtracts: the circle's squared radius, the wall's offset; a stack's differ) one row per arm
    or one for all."""
    n, per_arm, level_each = q1.shape[0], constants.shape[0] > 1, level.shape[0] > 1
    out = np.empty((2, n))
    surface = (kind, surface_constants)
    for i in range(n):
        c, lv = constants[i if per_arm else 0], level[i if level_each else 0]
        out[0, i], out[1, i] = residual_of(c, surface, lv, q1[i], q2[i])
    return out


@kernel
def _constraint_kernel(q, k, kind, surface_constants, one_arm):
    """:meth:`ConstrainedModel.constraint_matrices` at measured states ``q`` of shape ``(N, 2)``:
    ``J`` of shape ``(N, 1, 2)`` and ``L`` of ``(N, 2, 1)``. ``one_arm``: one arm's state, whose
    entries are floats to :func:`~crobot_gym.model.arm.trig` (:func:`~crobot_gym.model.arm.float_trig`'s
    arithmetic); else a batch's."""
    n = q.shape[0]
    J, L = np.empty((n, 1, 2)), np.empty((n, 2, 1))
    surface = (kind, surface_constants)
    for i in range(n):
        tr = float_trig(q[i, 0], q[i, 1]) if one_arm else trig(q[i, 0], q[i, 1])
        J1, J2 = jacobian_of(k[5], k[6], tr, surface)
        J[i, 0, 0], J[i, 0, 1] = J1, J2
        L[i, 0, 0], L[i, 1, 0] = 1.0, -J1 / J2
    return J, L


@kernel
def _terms_at_kernel(q, qd, k, kind, surface_constants):
    """:func:`matrix_entries` at measured states ``q, qd`` of shape ``(N, 2)``: ``(N, 18)``."""
    n = q.shape[0]
    out = np.empty((n, 18))
    surface = (kind, surface_constants)
    c = (k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8])
    for i in range(n):
        e, _ = entries_of(c, trig(q[i, 0], q[i, 1]), surface, qd[i, 0], qd[i, 1], False)
        m = matrix_entries(e, qd[i, 0], qd[i, 1])
        for j in range(18):
            out[i, j] = m[j]
    return out


def _python_stage(data, t, q, v, terms, cached):
    """:func:`~crobot_gym.model.integrator.rk4_period`'s stage in Python: ``data = (model, u1, u2)``."""
    model, u1, u2 = data
    terms = terms if cached else model.reduced_terms(q, v)
    return (*model.accelerate(terms, u1, u2), terms)


def _torque_stage(data, t, q, v, terms, cached):
    """:func:`_python_stage` with the plant torques ``torque_fn(t, (q1, q2), (q1', q2'))`` added:
    ``data = (model, u1, u2, torque_fn)``."""
    model, u1, u2, torque_fn = data
    terms = terms if cached else model.reduced_terms(q, v)
    J1, J2 = terms[0], terms[1]
    a, b = torque_fn(t, (q, model.sigma(q)), (v, -J1 / J2 * v))
    return (*model.accelerate(terms, u1 + a, u2 + b), terms)


#: The terms a period kernel reads when it has none (not read: ``cached`` is False).
_NO_TERMS = np.zeros((7, 1))


def _period_args(surface, q2_array, sigma, level) -> tuple | None:
    """What :func:`_period_kernel` takes of a model after its constants: ``(q2, kind, surface
    constants, sigma kind, sigma constants, level)`` (``sigma``: the kind and its ``(P, 7)``
    rows); None where ``sigma`` is neither fixed nor a kernel's (an ellipse's numeric solve) or
    the surface no kernel's."""
    if surface is None or (q2_array is None and sigma is None):
        return None
    if sigma is None:
        return q2_array, *surface, -1, np.zeros((1, 7)), level
    return np.zeros(1), *surface, *sigma, level


def _batch(x) -> bool:
    """Whether ``x`` is what the kernels take: a float64 array of shape ``(N,)``."""
    return isinstance(x, np.ndarray) and x.ndim == 1 and x.dtype == np.float64


class _Entries(NamedTuple):
    J1: object
    J2: object
    l2: object  # lower entry of L = [1; l2]
    l2_dot: object  # lower entry of L'
    d11: object
    d12: object
    d22: object
    f12: object  # Coriolis factor
    g1: object
    g2: object
    b1_1: object  # B1 = D L' + B L, entries
    b1_2: object


class ReducedTerms(NamedTuple):
    """Every term of (6) at one state as arrays (batch shape ``...``)."""

    q: np.ndarray  #: (..., n) joint angles [rad]
    qd: np.ndarray  #: (..., n) joint velocities [rad/s]
    D: np.ndarray  #: (..., n, n) inertia [kg m^2]
    B: np.ndarray  #: (..., n, n) Coriolis matrix [kg m^2/s]
    G: np.ndarray  #: (..., n) gravity torque [N m]
    J: np.ndarray  #: (..., m, n) constraint Jacobian [m^2/rad]
    L: np.ndarray  #: (..., n, k)
    L_dot: np.ndarray  #: (..., n, k) [1/s]
    B1: np.ndarray  #: (..., n, k) ``D L' + B L``


class ConstrainedModel:
    """A rigid arm whose end-effector is held on a surface: the paper's (1)-(6).

    One implementation serves the plant (true parameters) and the nominal model given to
    controllers.

    Args:
        params: the arm's parameters.
        surface: the constraint surface (default: the paper's circle for these parameters).

    Raises:
        ValueError: if the arm cannot reach the surface.
    """

    n, m, k = 2, 1, 1

    def __init__(self, params: ArmParams, surface: Surface | None = None):
        self.params = params
        self.arm = TwoLinkArm(params)
        self.surface = surface if surface is not None else Circle.paper(params)
        self._kernel_sigma = kernel_sigma(self.surface, params)  # None: sigma runs in Python on arrays too
        # the same as one row for every arm of a batch (what the batched kernels take)
        sigma = self._kernel_sigma
        self._sigma_rows = None if sigma is None else (sigma[0], sigma[1][None, :])
        self.surface.check_reachable(params)
        # A circle centred on joint 1 fixes q2 (the paper's case): the dynamics skip sigma.
        centred = isinstance(self.surface, Circle) and self.surface.centre == (0.0, 0.0)
        self._q2_fixed = float(self.surface.sigma(params, 0.0)) if centred else None
        self._kernel_surface = kernel_surface(self.surface)  # None: the model runs in Python on arrays too
        self._constants = self.arm.constants()[None, :]
        self._q2_array = None if self._q2_fixed is None else np.array([self._q2_fixed])
        # The residual kernel's level (a circle's r^2, a wall's offset), None where it does not apply (an ellipse).
        kind = None if self._kernel_surface is None else self._kernel_surface[0]
        level = (self.surface.radius**2 if kind == CIRCLE else self.surface.offset) if kind in (CIRCLE, WALL) else None
        self._level = None if level is None else np.array([level])
        self._period_args = _period_args(self._kernel_surface, self._q2_array, self._sigma_rows, self._level)

    def __repr__(self) -> str:
        return f"ConstrainedModel({self.params!r}, {self.surface!r})"

    # ---------------------------------------------------------------- constraint
    def sigma(self, q1):
        """``q2 = sigma(q1)`` (4) [rad]."""
        if self._q2_fixed is not None:  # the surface's own constant (Circle.sigma's centred case)
            return self._q2_fixed if isinstance(q1, float) else np.full(np.shape(q1), self._q2_fixed)
        if self._kernel_sigma is not None:
            if isinstance(q1, float):
                return sigma_one(q1, *self._kernel_sigma)
            if _batch(q1):
                return sigma_kernel(kernel_array(q1), *self._sigma_rows)
        return self.surface.sigma(self.params, q1)

    def dependent_state(self, q1, qd1):
        """``(q2, q2')`` on the manifold: ``q2 = sigma(q1)`` and ``q2' = -(J1/J2) q1'`` (``q' = L q1'``)."""
        q2 = self.sigma(q1)
        J1, J2 = self.jacobian(q1, q2)
        return q2, -J1 / J2 * qd1

    def psi(self, q1, q2):
        """Constraint residual ``psi(q) = phi(p(q))`` (2) [m^2]."""
        return self.surface.phi(*self.arm.forward_kinematics(q1, q2))

    def jacobian(self, q1, q2):
        """Entries ``(J1, J2)`` of ``J = d psi/d q`` [m^2/rad]."""
        return jacobian_of(self.arm._l1, self.arm._l2, self.arm.trig(q1, q2), self.surface)

    def residual_and_force_scale(self, q1, q2):
        """``(psi(q), |grad phi|)``: the constraint residual [m^2] and the normal force per unit
        multiplier [N per N/m], from one forward-kinematics evaluation."""
        if self._level is not None and _batch(q1) and _batch(q2) and q1.shape == q2.shape:
            out = _residual_kernel(kernel_array(q1), kernel_array(q2), self._constants, *self._kernel_surface, self._level)
            return out[0], out[1]
        x, y = self.arm.forward_kinematics(q1, q2)
        gx, gy = self.surface.grad(x, y)
        return self.surface.phi(x, y), xp.sqrt(gx * gx + gy * gy)

    def normal_force(self, q1, q2, lam):
        """Signed normal force [N] the surface exerts on the end-effector, ``lambda |grad phi|``.

        Positive when it pushes along ``grad phi`` (out of the circle); ``2 r lambda`` for the
        paper's circle.
        """
        gx, gy = self.surface.grad(*self.arm.forward_kinematics(q1, q2))
        return lam * np.sqrt(gx * gx + gy * gy)

    # ------------------------------------------------------------------ the core
    def _entries(self, q1, q2, qd1, qd2=None) -> tuple[tuple, object]:
        """The entries of (6) at a state, in the order of :class:`_Entries`, and ``q2'``."""
        arm = self.arm
        k = (arm._a, arm._b, arm._c, arm._g1, arm._g2, arm._l1, arm._l2, arm._j1, arm._j2)
        tr = arm.trig(q1, q2)
        return entries_of(k, tr, self.surface, qd1, 0.0 if qd2 is None else qd2, qd2 is None)

    def reduced_terms(self, q1, qd1):
        """The state-dependent part of (6) on the manifold, ``(J1, J2, l2, (D L)_1, (D L)_2, c1, c2)``
        with ``c = B1 q1' + G``: :meth:`accelerate` turns it and a torque into ``(q1'', lambda)``,
        linear in the torque (so one state serves several torques)."""
        if self._kernel_surface is not None:
            if isinstance(q1, float) and isinstance(qd1, float):  # one arm (the single env): floats out
                q2 = self.sigma(q1) if self._q2_fixed is None else self._q2_fixed
                return _reduced_terms_one(q1, q2, qd1, self._constants[0], *self._kernel_surface)
            if _batch(q1) and _batch(qd1) and q1.shape == qd1.shape:
                q1, qd1 = kernel_array(q1), kernel_array(qd1)  # one compiled version per kernel
                q2 = self.sigma(q1) if self._q2_fixed is None else self._q2_array
                return _reduced_terms_kernel(q1, q2, qd1, self._constants, *self._kernel_surface)  # a (7, N) array
        q2 = self.sigma(q1) if self._q2_fixed is None else self._q2_fixed
        return reduce_entries(self._entries(q1, q2, qd1)[0], qd1)

    @staticmethod
    def accelerate(terms, u1, u2):
        """``(q1'', lambda)`` from :meth:`reduced_terms` and the joint torques ``u`` [N m]:
        ``q1'' = A^-1 L^T (u - c)``, ``lambda = (J J^T)^-1 J (D L q1'' + c - u)``."""
        if isinstance(terms, np.ndarray) and terms.ndim == 2 and _batch(u1) and _batch(u2):
            n = terms.shape[1]
            if u1.shape == u2.shape == (n,):
                return tuple(_accelerate_kernel(kernel_array(terms), kernel_array(u1), kernel_array(u2)))
        return accelerate(terms, u1, u2)

    def integrate(self, q1, qd1, u1, u2, dt: float, n_substeps: int, torque_fn=None, t0=0.0, terms0=None):
        """One control period of (6) under held torques ``u1, u2`` [N m], by ``n_substeps`` RK4 steps
        (:func:`~crobot_gym.model.integrator.rk4_period`, whose docstring gives the stage-time rule).

        Works on floats (one arm) and on arrays (a batch). Returns ``(q1, q1', lambda, terms)`` at
        the end of the period, ``terms`` being :meth:`reduced_terms` there: passed back as
        ``terms0`` for the next period, it saves the first stage's evaluation (the model is linear
        in the torque). ``torque_fn(t, (q1, q2), (qd1, qd2))`` adds a state-dependent torque at
        every stage. Without one, on a surface a kernel knows, the whole period is one compiled
        call (:func:`_period_kernel`: the same functions, the same bits).
        """
        if torque_fn is None and self._period_args is not None:
            if isinstance(q1, float) and isinstance(qd1, float) and isinstance(u1, float) and isinstance(u2, float):
                one = np.array([q1, qd1, u1, u2, t0])  # one arm: the single env's arithmetic (float_trig)
                t = np.array(terms0, dtype=np.float64).reshape(7, 1) if terms0 is not None else _NO_TERMS
                out, terms = _period_kernel(one[0:1], one[1:2], one[2:3], one[3:4], dt, n_substeps, one[4:5],
                                            self._constants, *self._period_args, t, terms0 is not None, True)  # fmt: skip
                return float(out[0, 0]), float(out[2, 0]), float(out[4, 0]), tuple(terms[:, 0].tolist())
            end = self._period_end(q1, qd1, u1, u2, dt, n_substeps, t0, terms0)
            if end is not None:
                out, terms = end
                return out[0], out[2], out[4], terms
        stage, data = (_python_stage, (self, u1, u2)) if torque_fn is None else (_torque_stage, (self, u1, u2, torque_fn))
        return rk4_period(stage, data, q1, qd1, dt, n_substeps, t0, terms0, terms0 is not None)

    def _period_end(self, q1, qd1, u1, u2, dt, n_substeps, t0, terms0):
        """:func:`_period_kernel` on a batch (its ``(7, N)`` end state and terms), or None where
        the arguments are not a batch's arrays of one shape."""
        if not (_batch(q1) and _batch(qd1) and _batch(u1) and _batch(u2)):
            return None
        if not q1.shape == qd1.shape == u1.shape == u2.shape:
            return None
        n = q1.shape[0]
        cached = terms0 is not None
        if not (_batch(t0) and t0.shape == (n,)):
            t0 = np.full(n, t0, dtype=np.float64)
        return _period_kernel(kernel_array(q1), kernel_array(qd1), kernel_array(u1), kernel_array(u2), dt, n_substeps,
                              kernel_array(t0), self._constants, *self._period_args,
                              kernel_array(terms0) if cached else _NO_TERMS, cached, False)  # fmt: skip

    def advance(self, q1, qd1, u, dt: float, n_substeps: int = 1, torque_fn=None, t0=0.0, carry=None):
        """One control period of a batch of arms (``q1, q1'`` of shape ``(N,)``, torques ``u`` of
        shape ``(N, 2)``) by :meth:`integrate`, and what an env reads at its end: ``(PeriodEnd,
        terms)``, the call both models answer (:meth:`PlanarConstrainedModel.advance
        <crobot_gym.model.planar.PlanarConstrainedModel.advance>`). ``carry``: the ``terms`` of the
        last period, passed back while the arms' state is the one it ended with (``terms0``)."""
        end = None
        if self._period_args is not None:  # a kernel's surface: the period in one call, with the plant torques
            if torque_fn is None:  # or under a plan of built-in ones (crobot_gym.perturbations.compiled)
                end = self._period_end(q1, qd1, u[:, 0], u[:, 1], dt, n_substeps, t0, carry)
            elif getattr(torque_fn, "period", None) is not None:
                end = torque_fn.period(self, q1, qd1, u[:, 0], u[:, 1], dt, n_substeps, t0, carry)
        if end is not None:  # the whole period and its end state in one compiled call
            out, terms = end
            rows = out[0:4].T  # (N, 4): q and q' are views of one array
            return PeriodEnd(out[0], out[2], out[4], rows[:, :2], rows[:, 2:], out[5], out[6]), terms
        q, v, lam, terms = self.integrate(q1, qd1, u[:, 0], u[:, 1], dt, n_substeps, torque_fn, t0, carry)
        # dependent_state's q2 and q2' = -(J1/J2) q1', from the integrator's L at the same state
        s, vd2 = self.sigma(q), np.asarray(terms[2]) * v
        psi, scale = self.residual_and_force_scale(q, s)
        rows = np.array((q, s, v, vd2)).T  # (N, 4): q and q' are views of one array
        return PeriodEnd(q, v, lam, rows[:, :2], rows[:, 2:], psi, scale), terms

    def state_at(self, q1, qd1):
        """``(q, q', psi, |grad phi|)`` of a batch's free joint state (``(N,)`` each): what
        :class:`~crobot_gym.model.integrator.PeriodEnd` holds of it."""
        q2, qd2 = self.dependent_state(q1, qd1)
        return (np.column_stack((q1, q2)), np.column_stack((qd1, qd2)), *self.residual_and_force_scale(q1, q2))

    def forward(self, q1, qd1, u1, u2):
        """Reduced forward dynamics of the plant on the manifold.

        Args:
            q1, qd1: free joint angle [rad] and velocity [rad/s] (floats or arrays).
            u1, u2: joint torques [N m].

        Returns:
            ``(q1'', lambda)``: acceleration [rad/s^2] and multiplier [N/m for the circle].
        """
        return self.accelerate(self.reduced_terms(q1, qd1), u1, u2)

    def multiplier(self, q1, qd1, u1, u2):
        """``lambda`` [N/m] that holds the arm on the surface under the torques ``u``."""
        return self.forward(q1, qd1, u1, u2)[1]

    # ------------------------------------------------------ matrix-form view
    def constraint_matrices(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(J, L)`` at a measured ``q`` of shape ``(..., 2)``: shapes ``(..., m, n)``, ``(..., n, k)``.

        The kinematic part of (6) alone: all a regressor-free controller needs. On a surface a
        kernel knows, one compiled call (:func:`_constraint_kernel`: the same formulas, the bits of
        the Python run below).
        """
        q = np.asarray(q, dtype=float)
        if self._kernel_surface is not None and q.shape[-1:] == (2,):
            rows = kernel_array(q.reshape(-1, 2))
            J, L = _constraint_kernel(rows, self._constants[0], *self._kernel_surface, q.ndim == 1)
            return J.reshape(q.shape[:-1] + (1, 2)), L.reshape(q.shape[:-1] + (2, 1))
        J1, J2 = self.jacobian(q[..., 0], q[..., 1])
        shape = np.shape(J1)
        J, L = np.empty(shape + (1, 2)), np.empty(shape + (2, 1))
        J[..., 0, 0], J[..., 0, 1] = J1, J2
        L[..., 0, 0], L[..., 1, 0] = 1.0, -J1 / J2
        return J, L

    def terms_at(self, q, qd) -> ReducedTerms:
        """Terms of (6) as matrices at a measured full state ``q, q'`` of shape ``(..., 2)``.

        ``L`` and ``J`` are taken at the measured ``q``; ``L'`` and ``B`` use the measured
        ``q'``. This is what a controller given the nominal model evaluates.
        """
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if self._kernel_surface is not None and q.shape == qd.shape and q.shape[-1:] == (2,):
            shape = q.shape[:-1]
            m = _terms_at_kernel(kernel_array(q.reshape(-1, 2)), kernel_array(qd.reshape(-1, 2)), self._constants[0],
                                 *self._kernel_surface)  # fmt: skip
        else:  # a surface no kernel knows: the same formulas on arrays
            shape = np.broadcast_shapes(q.shape, qd.shape)[:-1]
            e = self._entries(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1])[0]
            m = _cols(*matrix_entries(e, qd[..., 0], qd[..., 1]))
        m = m.reshape(shape + (18,))
        return ReducedTerms(q=q, qd=qd, D=m[..., 0:4].reshape(shape + (2, 2)), B=m[..., 4:8].reshape(shape + (2, 2)),
                            G=m[..., 8:10], J=m[..., 10:12].reshape(shape + (1, 2)), L=m[..., 12:14].reshape(shape + (2, 1)),
                            L_dot=m[..., 14:16].reshape(shape + (2, 1)), B1=m[..., 16:18].reshape(shape + (2, 1)))  # fmt: skip


class StackedModel:
    """Several plants of one shape, each arm of a batch with its own: the reduced dynamics of
    :class:`ConstrainedModel` with every constant gathered per arm (a family's members differ
    in masses, payload, radius, the wall's place...). The plants' surfaces are of one kind that a
    kernel takes, with one gradient: circles of one centre (centred on joint 1, ``q2`` fixed per
    plant, or all off it) or walls of one normal; where they differ (a circle's radius, a wall's
    offset) and in their ``sigma``, each arm has its plant's own constants. Elementwise the
    arithmetic is :class:`ConstrainedModel`'s, so each arm gets its own plant's numbers exactly.

    Args:
        models: the plants.
        index: the plant of each arm, shape ``(N,)``; the methods take exactly ``N`` arms.
    """

    _ARM_CONSTANTS = ("_a", "_b", "_c", "_g1", "_g2", "_l1", "_l2", "_j1", "_j2")

    def __init__(self, models, index: np.ndarray):
        if not self.stackable(models):
            raise ValueError("StackedModel needs two-link plants on circles of one centre (all centred on joint 1 or "
                             "none) or on walls of one normal.")  # fmt: skip
        first = models[0]
        index = np.array(index, copy=True)
        arm = TwoLinkArm.__new__(TwoLinkArm)
        for k in self._ARM_CONSTANTS:
            setattr(arm, k, np.array([getattr(m.arm, k) for m in models])[index])
        arm.params = None
        self.arm, self.index = arm, index
        self.surface = first.surface  # its grad and Hessian are every plant's (one centre, or one normal)
        self._kernel_surface = first._kernel_surface
        self._constants = np.array([m.arm.constants() for m in models])[index]
        self._level = kernel_array(np.array([m._level[0] for m in models])[index])  # what each arm's phi subtracts
        if first._q2_fixed is not None:  # circles centred on joint 1: q2 fixed per arm
            self._q2_fixed = q2 = np.array([m._q2_fixed for m in models])[index]
            arm._fixed_q2_trig = (q2, np.cos(q2), np.sin(q2))
            self._q2_array, self._sigma_rows = q2, None
        else:  # each arm's sigma from its plant's constants
            self._q2_fixed = self._q2_array = arm._fixed_q2_trig = None
            rows = np.array([m._kernel_sigma[1] for m in models])[index]
            self._sigma_rows = (first._kernel_sigma[0], kernel_array(rows))
        self._period_args = _period_args(self._kernel_surface, self._q2_array, self._sigma_rows, self._level)

    @staticmethod
    def stackable(models) -> bool:
        """Whether ``models`` stack: two-link plants on circles of one centre (all centred on joint 1
        or none) or on walls of one normal (what :class:`StackedModel` takes)."""
        first = models[0]

        def shape(m):  # what the plants must share: the surface's kind and gradient, how sigma is had
            if not isinstance(m, ConstrainedModel) or m._level is None:
                return None
            if m._q2_fixed is None and m._kernel_sigma is None:
                return None
            gradient = m.surface.centre if m._kernel_surface[0] == CIRCLE else m.surface.normal
            return m._kernel_surface[0], gradient, m._q2_fixed is None

        return shape(first) is not None and all(shape(m) == shape(first) for m in models)

    def sigma(self, q1):
        if self._q2_fixed is not None:
            q2 = self._q2_fixed
            return q2 if np.shape(q1) == q2.shape else np.broadcast_to(q2, np.shape(q1))
        if not (_batch(q1) and q1.shape == self.index.shape):
            raise ValueError(f"StackedModel.sigma takes one angle per arm, shape {self.index.shape}; "
                             f"got {np.shape(q1)}.")
        return sigma_kernel(kernel_array(q1), *self._sigma_rows)

    def residual_and_force_scale(self, q1, q2):
        """:meth:`ConstrainedModel.residual_and_force_scale`, each arm on its own plant's surface."""
        if _batch(q1) and _batch(q2) and q1.shape == q2.shape == self._level.shape:
            out = _residual_kernel(kernel_array(q1), kernel_array(q2), self._constants, *self._kernel_surface,
                                   self._level)  # fmt: skip
            return out[0], out[1]
        x, y = self.arm.forward_kinematics(q1, q2)
        gx, gy = self.surface.grad(x, y)
        kind, k = self._kernel_surface
        phi = circle_phi(k[0], k[1], self._level, x, y) if kind == CIRCLE else wall_phi(k[0], k[1], self._level, x, y)
        return phi, np.sqrt(gx * gx + gy * gy)

    jacobian = ConstrainedModel.jacobian
    dependent_state = ConstrainedModel.dependent_state
    _entries = ConstrainedModel._entries
    reduced_terms = ConstrainedModel.reduced_terms
    accelerate = staticmethod(ConstrainedModel.accelerate)
    integrate = ConstrainedModel.integrate
    _period_end = ConstrainedModel._period_end
    advance = ConstrainedModel.advance
    state_at = ConstrainedModel.state_at
