"""The paper's model for ``n`` joints: a planar ``n``-link arm with point masses at the link tips,
one constraint surface (``m = 1``), and its reduced-order model (1)-(6) in matrix form.

    D(q) q'' + B(q, q') q' + G(q) = u + J(q)^T lambda,        psi(q) = phi(p(q)) = 0

The first ``k = n - 1`` joints are free (``q1`` of the paper, a vector here) and the last is
``q2 = sigma(q1)``: the chain up to the last joint puts it at a point ``e``, and the surface gives
the absolute angle of the last link that puts the end-effector on it
(:meth:`~crobot_gym.model.surfaces.Surface.last_link_angle`). Then

    L(q1)  = [I_k ; -J_f / J_n]       (J = [J_f  J_n], J_n != 0)
    L'     = [0 ; -(J' L) / J_n]
    B1     = D L' + B L
    A q1'' = L^T (u - B1 q1' - G),  A = L^T D L,   lambda = (J J^T)^-1 J (D L q1'' + B1 q1' + G - u)

With point masses the dynamics are sums over the masses: ``p_i`` the position of mass ``i``
(the tip of link ``i``) and ``J_i = dp_i/dq``,

    D = sum_i m_i J_i^T J_i + diag(rotor inertias),   B = sum_i m_i J_i^T J_i',   G = -g sum_i m_i J_i^T e_y

(gravity along +y of the model frame, as the paper prints it), so ``D' - 2B = sum m_i (J_i'^T J_i -
J_i^T J_i')`` is skew (Property 1), and ``D a + B v + G`` is linear in the masses and rotor
inertias: the regressor :meth:`PlanarArm.regressor` has one column per mass and per rotor.

For ``n = 2`` this is the paper's arm (27), :class:`~crobot_gym.model.arm.TwoLinkArm`: the same
``D``, ``G`` and ``B q'`` (``B`` itself is another factorisation of the same Coriolis torque).
The two-link code stays the entry-by-entry one (the fast path of the envs); this module is the
general form the controllers are written against, and the two agree to 1e-12
(``tests/test_general_form.py``).

**Written once, for one arm.** The model is a handful of functions of one arm's ``q`` (shape
``(n,)``), with loops over the joints: :func:`arm_kinematics`, :func:`arm_dynamics`,
:func:`last_joint`, :func:`constrained_terms`, :func:`manifold_state`, :func:`forward_of`.
:class:`PlanarArm` and :class:`PlanarConstrainedModel` evaluate them for every arm of a batch in
one call of a kernel that numba compiles from them (:mod:`crobot_gym.model._jit`) on a circle or
a wall, or in a Python loop over the arms on another surface (the same functions, slower);
``tests/test_jit.py`` checks that the two give the same bits. One compiled call replaces the
hundred-odd ``einsum`` calls a batched RK4 step of the NumPy form made (docs/speed.md).

**In a workspace.** Each function has an ``*_into`` form that writes in arrays it is given: the
views of a workspace of two arrays (:func:`workspace`) that a batched loop makes once and passes
to a function compiled without numba's reference counts (``_jit.uncounted``), which runs every arm
of the batch. Where the model made its arrays at every evaluation, the atomic counts of their
views had a third of the three-link period's samples under ``perf`` (docs/speed.md).
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.model._jit import inlined, jitable, kernel, kernel_array, uncounted
from crobot_gym.model.constrained import ReducedTerms
from crobot_gym.model.integrator import PeriodEnd, rk4_period
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import (Surface, kernel_last_link, last_link_angle, surface_grad, surface_hess_times,
                                       surface_of_arm, surface_phi, wrap_angle)  # fmt: skip


@dataclass(frozen=True)
class PlanarArmParams:
    """A planar arm of ``n`` links with a point mass at each link's tip.

    Attributes:
        lengths: link lengths [m], one per link.
        masses: point masses at the link tips [kg] (the last one is the end-effector).
        g: gravitational acceleration [m/s^2], along +y of the model frame.
        rotor_inertia: rotor inertias [kg m^2] added to the diagonal of D (zeros by default).
    """

    lengths: tuple[float, ...] = (1.0, 0.8, 0.6)
    masses: tuple[float, ...] = (0.5, 0.5, 0.3)
    g: float = 9.8
    rotor_inertia: tuple[float, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        ls, ms = tuple(float(v) for v in self.lengths), tuple(float(v) for v in self.masses)
        if len(ls) < 2 or len(ls) != len(ms):
            raise ValueError(f"PlanarArmParams needs as many masses as lengths, two or more; got {len(ls)} and {len(ms)}.")
        if not all(math.isfinite(v) and v > 0 for v in ls + ms):
            raise ValueError(f"PlanarArmParams lengths and masses must be positive finite numbers [m, kg], got {ls}, {ms}.")
        if not (math.isfinite(self.g) and self.g >= 0):
            raise ValueError(f"PlanarArmParams.g must be a finite number >= 0 [m/s^2], got {self.g!r}.")
        ri = (0.0,) * len(ls) if self.rotor_inertia is None else tuple(float(v) for v in self.rotor_inertia)
        if len(ri) != len(ls) or not all(math.isfinite(v) and v >= 0 for v in ri):
            raise ValueError(f"PlanarArmParams.rotor_inertia must be {len(ls)} finite numbers >= 0 [kg m^2], got {self.rotor_inertia!r}.")
        object.__setattr__(self, "lengths", ls)
        object.__setattr__(self, "masses", ms)
        object.__setattr__(self, "rotor_inertia", ri)

    @property
    def n(self) -> int:
        """Joints: one per link."""
        return len(self.lengths)

    def with_links(self, lengths=None, masses=None, rotor_inertia=None) -> PlanarArmParams:
        """A copy with the links' lengths, masses or rotor inertias replaced (one value per link)."""
        return PlanarArmParams(tuple(lengths or self.lengths), tuple(masses or self.masses), self.g,
                               tuple(rotor_inertia or self.rotor_inertia))  # fmt: skip

    @classmethod
    def from_two_link(cls, p: ArmParams) -> PlanarArmParams:
        """The paper's two-link arm as a planar arm."""
        return cls((p.l1, p.l2), (p.m1, p.m2), p.g, p.rotor_inertia)

    def as_two_link(self) -> ArmParams:
        """An arm of two links as the paper's :class:`ArmParams` (the same arm: point masses at
        the tips); :meth:`from_two_link` undoes it. Raises ``ValueError`` for more links."""
        if self.n != 2:
            raise ValueError(f"as_two_link: this arm has {self.n} links, not two.")
        (l1, l2), (m1, m2) = self.lengths, self.masses
        return ArmParams(l1=l1, l2=l2, m1=m1, m2=m2, g=self.g, rotor_inertia=tuple(self.rotor_inertia))

    @classmethod
    def three_link(cls) -> PlanarArmParams:
        """The three-link arm of the task family: the paper's two links (1 m, 0.8 m, 0.5 kg
        each) and a third of 0.6 m carrying 0.3 kg (the end-effector)."""
        return cls()


# ------------------------------------------------------------------ the model, once
# Functions of one arm (``q`` of shape ``(n,)``) that Python runs as they are and numba compiles
# into the batched kernels below (crobot_gym.model._jit): the model's one source.
#
# Each ``*_into`` function writes its arrays in views it is given and zeroes those that must start
# at zero; :func:`workspace_views` names them in a workspace of two arrays (:func:`workspace`),
# and the functions named without ``_into`` make their own. The batched loops run the ``*_into``
# functions for every arm in one workspace, in one call of a function compiled without numba's
# reference counts (``uncounted``, the ``*_rows`` functions below): the counts of the views of the
# arrays the model made at every evaluation had a third of its time (docs/speed.md).
@inlined
def workspace(n):
    """What an arm of ``n`` joints is evaluated in: ``(W, P)``, ``W`` of shape ``(M, n, n)`` for the
    matrices (the tips ``(n, 2)``, ``D``, ``B``, the ``(n, k)`` and ``(k, k)`` ones in the corner
    of theirs, ``k = n - 1``) and, after them, eight vectors of ``n`` as rows; ``P`` ``(2, n, 2, n)``
    for the point Jacobians. A view of them is an index into them: no array is made."""
    return np.empty((_FIRST_ROW + (8 + n - 1) // n, n, n)), np.empty((2, n, 2, n))


#: The matrices' places in a workspace's ``W``; the vectors are rows after them.
_TIPS, _D, _B, _L, _L_DOT, _B1, _DL, _A, _M, _FIRST_ROW = range(10)


@inlined
def workspace_views(ws):
    """Every array the model writes, as views of the workspace ``ws``: ``(c, s, p, J, J', D, B, G,
    q, q', Jc, L, L', B1, cv, rhs, D L, A, M)`` (the links' cosines and sines, the tips, the point
    Jacobians and their rates, :func:`arm_dynamics`'s, every joint's state, the constraint row,
    :func:`basis_into`, :func:`terms_into`'s and :func:`forward_into`'s own). One call, by
    indices into the two arrays: the loops take them once for all their arms."""
    W, P = ws
    n = W.shape[1]
    k = n - 1
    f = _FIRST_ROW
    return (W[f, 0], W[f + 1 // n, 1 % n], W[_TIPS, :, 0:2], P[0], P[1], W[_D], W[_B], W[f + 2 // n, 2 % n],
            W[f + 3 // n, 3 % n], W[f + 4 // n, 4 % n], W[f + 5 // n, 5 % n], W[_L, :, 0:k], W[_L_DOT, :, 0:k],
            W[_B1, :, 0:k], W[f + 6 // n, 6 % n], W[f + 7 // n, 7 % n][0:k], W[_DL, :, 0:k], W[_A, 0:k, 0:k],
            W[_M, 0:k, 0:k])  # fmt: skip


@inlined
def _links(l, q, c, s, p, start, stop, th, x, y):
    """Links ``start .. stop - 1`` of one arm: their absolute directions (``th`` summing ``q``)
    and tips ``p``, from the running ``th, x, y`` of the links before; returns those after."""
    for a in range(start, stop):
        th += q[a]
        c[a], s[a] = math.cos(th), math.sin(th)
        x += l[a] * c[a]
        y += l[a] * s[a]
        p[a, 0], p[a, 1] = x, y
    return th, x, y


@inlined
def _jacobians(l, c, s, J):
    """``J_i`` of every tip from the links' directions: column ``j`` of ``J_i`` is
    ``sum_{a=j..i} l_a (-sin th_a, cos th_a)``, and 0 where ``j > i``."""
    n = c.shape[0]
    for i in range(n):
        jx, jy = 0.0, 0.0
        for j in range(i, -1, -1):
            jx -= l[j] * s[j]
            jy += l[j] * c[j]
            J[i, 0, j], J[i, 1, j] = jx, jy
        for j in range(i + 1, n):
            J[i, 0, j], J[i, 1, j] = 0.0, 0.0


@inlined
def arm_kinematics(l, q):
    """``(cos th, sin th, p, J)`` of one arm: the absolute link directions ``th = cumsum(q)``, the
    tips ``p`` ``(n, 2)`` and their Jacobians ``J`` ``(n, 2, n)``: column ``j`` of ``J_i`` is
    ``sum_{a=j..i} l_a (-sin th_a, cos th_a)``."""
    return kinematics_into(l, q, workspace_views(workspace(q.shape[0]))[0:4])


@inlined
def kinematics_into(l, q, kin):
    """:func:`arm_kinematics` written in ``kin = (c, s, p, J)`` (views: :func:`workspace_views`)."""
    c, s, p, J = kin
    _links(l, q, c, s, p, 0, q.shape[0], 0.0, 0.0, 0.0)
    _jacobians(l, c, s, J)
    return kin


@inlined
def arm_dynamics(l, mass, rotor, g, c, s, J, qd):
    """``(J', D, B, G)`` of one arm from :func:`arm_kinematics`: ``J_i'`` along ``qd`` (each link's
    term times its absolute angular velocity ``w_a``), ``D = sum m_i J_i^T J_i + diag(rotor)``,
    ``B = sum m_i J_i^T J_i'`` (``D' - 2B`` skew) and ``G = -g sum m_i J_i^T e_y``."""
    return dynamics_into(l, mass, rotor, g, c, s, J, qd, workspace_views(workspace(qd.shape[0]))[4:8])


@inlined
def dynamics_into(l, mass, rotor, g, c, s, J, qd, dyn):
    """:func:`arm_dynamics` written in ``dyn = (J', D, B, G)`` (:func:`workspace_views`). The sums
    run over the links and tips in the same order as the formulas' (the bits of a sum over every
    tip, zeros included: a zero of ``J`` only adds 0); ``D`` is symmetric, its lower half copied."""
    n = qd.shape[0]
    Jd, D, B, G = dyn
    w = 0.0
    for a in range(n):  # link a lies between joint j <= a and tip i >= a: J_i' = sum_{a=j..i} -l_a w_a (cos, sin)
        w += qd[a]
        dx, dy = l[a] * c[a] * w, l[a] * s[a] * w
        for j in range(n):
            if j > a:
                Jd[a, 0, j], Jd[a, 1, j] = 0.0, 0.0
            elif a == 0 or j == a:
                Jd[a, 0, j], Jd[a, 1, j] = 0.0 - dx, 0.0 - dy
            else:
                Jd[a, 0, j], Jd[a, 1, j] = Jd[a - 1, 0, j] - dx, Jd[a - 1, 1, j] - dy
    for j in range(n):
        acc = 0.0
        for i in range(j, n):  # J_i's column j is 0 for i < j
            acc += mass[i] * J[i, 1, j]
        G[j] = acc * -g
        for k in range(n):
            if k < j:
                D[j, k] = D[k, j]
            else:
                acc = 0.0
                for i in range(k, n):  # column k of J_i is 0 for i < k
                    acc += mass[i] * (J[i, 0, j] * J[i, 0, k] + J[i, 1, j] * J[i, 1, k])
                D[j, k] = acc
            acc = 0.0
            for i in range(n):
                acc += mass[i] * (J[i, 0, j] * Jd[i, 0, k] + J[i, 1, j] * Jd[i, 1, k])
            B[j, k] = acc
        D[j, j] += rotor[j]
    return dyn


@inlined
def last_joint(l, q1, surface):
    """``q_n = sigma(q_1..q_k)`` of one arm: the chain up to the last joint puts it at ``e``, the
    surface gives the last link's absolute angle from there; NaN out of reach."""
    th, ex, ey = 0.0, 0.0, 0.0
    for a in range(q1.shape[0]):
        th += q1[a]
        ex += l[a] * math.cos(th)
        ey += l[a] * math.sin(th)
    return wrap_angle(last_link_angle(surface, ex, ey, l[q1.shape[0]]) - th)


@inlined
def constraint_row_into(surface, p, J, Jc):
    """``(x, y, gx, gy, Jc)``: the end-effector, the surface's gradient there and the constraint
    Jacobian ``Jc = grad phi . dp/dq`` ``(n,)`` of one arm, written in ``Jc``."""
    n = J.shape[2]
    x, y = p[n - 1, 0], p[n - 1, 1]
    gx, gy = surface_grad(surface, x, y)
    for j in range(n):
        Jc[j] = gx * J[n - 1, 0, j] + gy * J[n - 1, 1, j]
    return x, y, gx, gy, Jc


@inlined
def basis_into(Jc, L):
    """``L = [I_k ; -J_f / J_n]`` ``(n, k)``, written in ``L``: ``q' = L q1'`` keeps ``Jc q' = 0``."""
    n = Jc.shape[0]
    for c in range(n - 1):
        for r in range(n - 1):
            L[r, c] = 0.0
        L[c, c] = 1.0
        L[n - 1, c] = -Jc[c] / Jc[n - 1]
    return L


@kernel
def constrained_terms(l, mass, rotor, g, surface, q, qd):
    """``(D, B, G, Jc, L, L', B1)`` of (6) for one arm at ``q, q'``, with ``B1 = D L' + B L``
    and ``L' = [0 ; -(Jc' L) / J_n]``."""
    v = workspace_views(workspace(q.shape[0]))
    return constrained_terms_into(l, mass, rotor, g, surface, q, qd, v[0:4], v[10], v[11], (v[4:8], v[12], v[13]))


@inlined
def constrained_terms_into(l, mass, rotor, g, surface, q, qd, kin, Jc, L, terms):
    """:func:`constrained_terms` written in ``kin``, ``Jc``, ``L`` and ``terms``
    (views of a workspace, :func:`workspace_views`)."""
    kinematics_into(l, q, kin)
    row = constraint_row_into(surface, kin[2], kin[3], Jc)
    return terms_into(l, mass, rotor, g, surface, qd, kin, row, basis_into(Jc, L), terms)


@inlined
def terms_into(l, mass, rotor, g, surface, qd, kin, row, L, terms):
    """:func:`constrained_terms` from the kinematics at ``q`` already evaluated (``kin``, ``row`` of
    :func:`constraint_row_into` and ``L`` of :func:`basis_into`), written in ``terms = ((J', D, B,
    G), L', B1)`` (views: :func:`workspace_views`)."""
    n = qd.shape[0]
    c, s, p, J = kin
    x, y, gx, gy, Jc = row
    dyn, L_dot, B1 = terms
    Jd, D, B, G = dynamics_into(l, mass, rotor, g, c, s, J, qd, dyn)
    pdx, pdy = 0.0, 0.0
    for j in range(n):
        pdx += J[n - 1, 0, j] * qd[j]
        pdy += J[n - 1, 1, j] * qd[j]
    hx, hy = surface_hess_times(surface, x, y, pdx, pdy)
    for col in range(n - 1):
        for r in range(n - 1):
            L_dot[r, col] = 0.0
        acc = 0.0
        for j in range(n):
            Jcd = hx * J[n - 1, 0, j] + hy * J[n - 1, 1, j] + gx * Jd[n - 1, 0, j] + gy * Jd[n - 1, 1, j]
            acc += Jcd * L[j, col]
        L_dot[n - 1, col] = -acc / Jc[n - 1]
    _mat_mul_add(D, L_dot, B, L, B1)
    return D, B, G, Jc, L, L_dot, B1


@inlined
def _mat_mul(A, X, out):
    """``A X`` by loops (the same order in Python and in a kernel), written in ``out``."""
    n, k = X.shape
    for i in range(A.shape[0]):
        for col in range(k):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * X[j, col]
            out[i, col] = acc
    return out


@inlined
def _mat_mul_add(A, X, C, Y, out):
    """``A X + C Y`` by loops, written in ``out``: each product's sums as :func:`_mat_mul` runs them, then added."""
    n, k = X.shape
    for i in range(A.shape[0]):
        for col in range(k):
            ax, cy = 0.0, 0.0
            for j in range(n):
                ax += A[i, j] * X[j, col]
            for j in range(C.shape[1]):
                cy += C[i, j] * Y[j, col]
            out[i, col] = ax + cy
    return out


@inlined
def manifold_into(l, surface, q1, qd1, views):
    """``(q, q', kin, row, L)`` of one arm from the free joints' ``q1, q1'``: every joint's ``q`` and
    ``q' = L q1'``, and the kinematics at ``q`` that gave them (for :func:`terms_into`), written in
    ``views = (q, q', kin, Jc, L)`` (views: :func:`workspace_views`). The links up to the last
    joint are evaluated once: their tip is the point ``e`` of :func:`last_joint` (the same sums),
    from which the last joint follows."""
    k = q1.shape[0]
    q, qd, kin, Jc, L = views
    c, s, p, J = kin
    for j in range(k):
        q[j] = q1[j]
    th, x, y = _links(l, q, c, s, p, 0, k, 0.0, 0.0, 0.0)
    q[k] = wrap_angle(last_link_angle(surface, x, y, l[k]) - th)
    _links(l, q, c, s, p, k, k + 1, th, x, y)
    _jacobians(l, c, s, J)
    row = constraint_row_into(surface, p, J, Jc)
    basis_into(Jc, L)
    for j in range(k + 1):
        acc = 0.0
        for col in range(k):
            acc += L[j, col] * qd1[col]
        qd[j] = acc
    return q, qd, kin, row, L


@kernel
def manifold_state(l, surface, q1, qd1):
    """``(q, q')`` of every joint from the free joints' ``q1, q1'`` of one arm."""
    v = workspace_views(workspace(q1.shape[0] + 1))
    q, qd, _, _, _ = manifold_into(l, surface, q1, qd1, (v[8], v[9], v[0:4], v[10], v[11]))
    return q, qd


@kernel
def forward_of(l, mass, rotor, g, surface, q1, qd1, u):
    """``(q1'', lambda)`` of one arm on the manifold under the joint torques ``u``:
    ``A q1'' = L^T (u - B1 q1' - G)``, ``A = L^T D L``, and
    ``lambda = (Jc Jc^T)^-1 Jc (D L q1'' + B1 q1' + G - u)`` (:func:`forward_into`)."""
    qdd1 = np.empty(q1.shape[0])
    lam = forward_into(l, mass, rotor, g, surface, q1, qd1, u, workspace_views(workspace(q1.shape[0] + 1)), qdd1)
    return qdd1, lam


@inlined
def forward_into(l, mass, rotor, g, surface, q1, qd1, u, v, qdd1):
    """:func:`forward_of` in the views ``v`` of a workspace (:func:`workspace_views`), ``q1''``
    written in ``qdd1``; returns ``lambda``."""
    k = q1.shape[0]
    n = k + 1
    q, qd, kin, row, L = manifold_into(l, surface, q1, qd1, (v[8], v[9], v[0:4], v[10], v[11]))
    D, B, G, Jc, L, L_dot, B1 = terms_into(l, mass, rotor, g, surface, qd, kin, row, L, (v[4:8], v[12], v[13]))
    cv, rhs, DL, A, M = v[14:19]  # B1 q1' + G, A q1'' = rhs, D L, and the solve's M
    for j in range(n):
        acc = G[j]
        for col in range(k):
            acc += B1[j, col] * qd1[col]
        cv[j] = acc
    _mat_mul(D, L, DL)
    for a in range(k):  # each sum over the joints in order, in a local (the views may alias, for all the compiler knows)
        acc = 0.0
        for j in range(n):
            acc += L[j, a] * (u[j] - cv[j])
        rhs[a] = acc
        for b in range(k):
            acc = 0.0
            for j in range(n):
                acc += L[j, a] * DL[j, b]
            A[a, b] = acc
    solve_into(A, rhs, M, qdd1)
    num, den = 0.0, 0.0
    for j in range(n):
        acc = cv[j] - u[j]
        for col in range(k):
            acc += DL[j, col] * qdd1[col]
        num += Jc[j] * acc
        den += Jc[j] * Jc[j]
    return num / den


@inlined
def solve_into(A, b, M, x):
    """``A^-1 b`` by Gaussian elimination with partial pivoting (``A`` a few rows; a singular or
    non-finite ``A`` gives inf or NaN, as the rest of the model does, not an exception), in ``M``
    ``(k, k)`` and ``x`` ``(k,)`` (overwritten); returns ``x``."""
    k = b.shape[0]
    for r in range(k):
        x[r] = b[r]
        for c2 in range(k):
            M[r, c2] = A[r, c2]
    for col in range(k):
        piv = col
        for r in range(col + 1, k):
            if abs(M[r, col]) > abs(M[piv, col]):
                piv = r
        if piv != col:
            for c2 in range(k):
                M[col, c2], M[piv, c2] = M[piv, c2], M[col, c2]
            x[col], x[piv] = x[piv], x[col]
        for r in range(col + 1, k):
            f = M[r, col] / M[col, col]
            for c2 in range(col, k):
                M[r, c2] -= f * M[col, c2]
            x[r] -= f * x[col]
    for r in range(k - 1, -1, -1):
        acc = x[r]
        for c2 in range(r + 1, k):
            acc -= M[r, c2] * x[c2]
        x[r] = acc / M[r, r]
    return x


# ---------------------------------------------------------------- batched kernels
# The loops take the arm's constants as tables of rows (``l``, ``mass``, ``rotor`` ``(P, n)``, ``g``
# ``(P,)``, and in a kernel the surface's ``(kind, (P, m))``): one row for one plant, or one per arm
# for a family's plants stacked (StackedPlanarModel). Each loop makes its outputs and a workspace,
# and runs the arms in one ``*_rows`` function, which writes every arm's results in its rows of
# the outputs.
@inlined
def _plant_row(P, N, i):
    """The row of arm ``i``'s constants in tables of ``P`` rows for a batch of ``N`` arms."""
    if P == 1:
        return 0
    if P != N:
        raise ValueError("a stacked model's constants have one row per arm: pass as many arms as it stacks")
    return i


@uncounted
def _arm_rows(l, mass, rotor, g, q, qd, ws, p, J, Jd, D, B, G):
    """:func:`arm_kinematics` and :func:`arm_dynamics` of every arm, in its rows of the outputs."""
    c, s = workspace_views(ws)[0:2]
    for i in range(q.shape[0]):
        kinematics_into(l, q[i], (c, s, p[i], J[i]))
        dynamics_into(l, mass, rotor, g, c, s, J[i], qd[i], (Jd[i], D[i], B[i], G[i]))


@kernel
def _arm_kernel(l, mass, rotor, g, q, qd):
    """:func:`arm_kinematics` and :func:`arm_dynamics` of every arm of a batch ``q, qd`` ``(N, n)``."""
    N, n = q.shape
    p, J, Jd = np.empty((N, n, 2)), np.empty((N, n, 2, n)), np.empty((N, n, 2, n))
    D, B, G = np.empty((N, n, n)), np.empty((N, n, n)), np.empty((N, n))
    _arm_rows(l, mass, rotor, g, q, qd, workspace(n), p, J, Jd, D, B, G)
    return p, J, Jd, D, B, G


@uncounted
def _terms_rows(l, mass, rotor, g, surface, q, qd, ws, D, B, G, Jc, L, L_dot, B1):
    """:func:`constrained_terms` of every arm, in its rows of the outputs."""
    v = workspace_views(ws)
    kin, Jd = v[0:4], v[4]
    for i in range(q.shape[0]):
        r = _plant_row(l.shape[0], q.shape[0], i)
        constrained_terms_into(l[r], mass[r], rotor[r], g[r], surface_of_arm(surface, r), q[i], qd[i], kin, Jc[i], L[i],
                               ((Jd, D[i], B[i], G[i]), L_dot[i], B1[i]))  # fmt: skip


def _terms_loop(l, mass, rotor, g, surface, q, qd):
    """:func:`constrained_terms` of every arm of a batch."""
    N, n = q.shape
    D, B, G, Jc = np.empty((N, n, n)), np.empty((N, n, n)), np.empty((N, n)), np.empty((N, n))
    L, L_dot, B1 = np.empty((N, n, n - 1)), np.empty((N, n, n - 1)), np.empty((N, n, n - 1))
    _terms_rows(l, mass, rotor, g, surface, q, qd, workspace(n), D, B, G, Jc, L, L_dot, B1)
    return D, B, G, Jc, L, L_dot, B1


@uncounted
def _state_rows(l, surface, q1, qd1, ws, q, qd):
    """:func:`manifold_state` of every arm, in its rows of ``q, qd``."""
    v = workspace_views(ws)
    kin, Jc, L = v[0:4], v[10], v[11]
    for i in range(q1.shape[0]):
        r = _plant_row(l.shape[0], q1.shape[0], i)
        manifold_into(l[r], surface_of_arm(surface, r), q1[i], qd1[i], (q[i], qd[i], kin, Jc, L))


def _state_loop(l, surface, q1, qd1):
    """:func:`manifold_state` of every arm of a batch."""
    N, k = q1.shape
    q, qd = np.empty((N, k + 1)), np.empty((N, k + 1))
    _state_rows(l, surface, q1, qd1, workspace(k + 1), q, qd)
    return q, qd


@uncounted
def _forward_rows(l, mass, rotor, g, surface, q1, qd1, u, ws, qdd1, lam):
    """:func:`forward_of` of every arm, in its rows of ``qdd1, lam``."""
    v = workspace_views(ws)
    for i in range(q1.shape[0]):
        r = _plant_row(l.shape[0], q1.shape[0], i)
        lam[i] = forward_into(l[r], mass[r], rotor[r], g[r], surface_of_arm(surface, r), q1[i], qd1[i], u[i], v, qdd1[i])


def _forward_loop(l, mass, rotor, g, surface, q1, qd1, u):
    """:func:`forward_of` of every arm of a batch."""
    N, k = q1.shape
    qdd1, lam = np.empty((N, k)), np.empty(N)
    _forward_rows(l, mass, rotor, g, surface, q1, qd1, u, workspace(k + 1), qdd1, lam)
    return qdd1, lam


@uncounted
def _sigma_rows(l, surface, q1, out):
    """:func:`last_joint` of every arm, in ``out``."""
    for i in range(q1.shape[0]):
        r = _plant_row(l.shape[0], q1.shape[0], i)
        out[i] = last_joint(l[r], q1[i], surface_of_arm(surface, r))


def _sigma_loop(l, surface, q1):
    """:func:`last_joint` of every arm of a batch."""
    out = np.empty(q1.shape[0])
    _sigma_rows(l, surface, q1, out)
    return out


@jitable
def planar_stage(data, t, q1, qd1, cache, cached):
    """One stage of :func:`~crobot_gym.model.integrator.rk4_period` for a batch of arms in a
    kernel: :func:`forward_of` of every arm under its held torque (:func:`_forward_rows`, ``data =
    (l, mass, rotor, g, surface, u, ws)``; no cache: the ``n``-joint model has none to pass on)."""
    l, mass, rotor, g, surface, u, ws = data
    qdd1, lam = np.empty(q1.shape), np.empty(q1.shape[0])  # new arrays: the RK4 keeps every stage's
    _forward_rows(l, mass, rotor, g, surface, q1, qd1, u, ws, qdd1, lam)
    return qdd1, lam, cache


@kernel
def _period_kernel(l, mass, rotor, g, surface, q1, qd1, u, dt, n_substeps, t0):
    """:func:`~crobot_gym.model.integrator.rk4_period` of :func:`planar_stage` on a batch (the RK4's
    arithmetic on the batch's arrays, element by element: each arm's bits as alone), and what an
    env reads at the end of the period: ``(q1, q1', lambda, q, q', psi, |grad phi|)`` (every
    joint's state by :func:`manifold_state`, the residual and the force scale at ``q`` as
    :func:`_residual_kernel` gives them)."""
    N, k = q1.shape
    q_all, qd_all, res = np.empty((N, k + 1)), np.empty((N, k + 1)), np.empty((2, N))
    ws = workspace(k + 1)
    q, v, lam, _ = rk4_period(planar_stage, (l, mass, rotor, g, surface, u, ws), q1, qd1, dt, n_substeps, t0, 0.0, False)
    _state_rows(l, surface, q, v, ws, q_all, qd_all)
    _residual_rows(l, surface, q_all, ws, res)
    return q, v, lam, q_all, qd_all, res


@inlined
def _residual_of(l, surface, q, kin):
    """``(psi, |grad phi|)`` at the end-effector of one arm at ``q`` (``kin``: :func:`workspace_views`)."""
    p = kinematics_into(l, q, kin)[2]
    x, y = p[p.shape[0] - 1, 0], p[p.shape[0] - 1, 1]
    gx, gy = surface_grad(surface, x, y)
    return surface_phi(surface, x, y), math.sqrt(gx * gx + gy * gy)


@uncounted
def _residual_rows(l, surface, q, ws, out):
    """:func:`_residual_of` of every arm, in the columns of ``out`` ``(2, N)``."""
    kin = workspace_views(ws)[0:4]
    for i in range(q.shape[0]):
        r = _plant_row(l.shape[0], q.shape[0], i)
        out[0, i], out[1, i] = _residual_of(l[r], surface_of_arm(surface, r), q[i], kin)


@kernel
def _residual_kernel(l, surface, q):
    """``(psi, |grad phi|)`` at the end-effector of every arm of a batch ``q`` ``(N, n)``, as ``(2, N)``."""
    out = np.empty((2, q.shape[0]))
    _residual_rows(l, surface, q, workspace(q.shape[1]), out)
    return out


# The loops compiled, for the surfaces a kernel takes. For the others, the loops and every function
# of one arm above run in Python: their twins, the same code objects with the compiled functions'
# names bound to the twins. Each function of one arm is a compiled function of its own; the small
# ones (``inlined``) are also inlined into the functions that call them, and the ``*_rows``
# functions, one call per loop, are called.
_terms_kernel, _state_kernel = kernel(_terms_loop), kernel(_state_loop)
_forward_kernel, _sigma_kernel = kernel(_forward_loop), kernel(_sigma_loop)
_ONE_ARM = ("workspace", "workspace_views", "_links", "_jacobians", "arm_kinematics", "kinematics_into", "arm_dynamics",
            "dynamics_into", "last_joint", "constraint_row_into", "basis_into", "constrained_terms",
            "constrained_terms_into", "terms_into", "_mat_mul", "_mat_mul_add", "manifold_into", "manifold_state",
            "forward_of", "forward_into", "solve_into", "_plant_row", "_terms_rows", "_state_rows", "_forward_rows",
            "_sigma_rows")  # fmt: skip


def _python_twins(names: tuple, loops: tuple) -> tuple:
    """The Python run of ``loops`` and of the functions of ``names`` they call: each a new function
    of the same code, whose globals name the twins instead of the compiled functions."""
    scope = dict(globals())
    for name in names:
        fn = scope[name].py_func
        scope[name] = types.FunctionType(fn.__code__, scope, name, fn.__defaults__)
    return tuple(types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__) for f in loops)


_PYTHON_LOOPS = _python_twins(_ONE_ARM, (_terms_loop, _state_loop, _forward_loop, _sigma_loop))


def _rows(x, width: int) -> tuple[np.ndarray, tuple]:
    """``x`` as contiguous float rows ``(M, width)`` and its leading shape."""
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (width,):
        raise ValueError(f"expected a last axis of {width} joint values, got shape {x.shape}.")
    return kernel_array(x.reshape(-1, width)), x.shape[:-1]


def _kernel_rows(q1, qd1, u, t0, k: int) -> bool:
    """Whether ``q1, qd1`` ``(N, k)``, ``u`` ``(N, k + 1)`` and ``t0`` ``(N,)`` are already what a kernel
    takes (:func:`~crobot_gym.model._jit.kernel_array`): C-contiguous, writable float64 arrays."""
    for x in (q1, qd1, u, t0):
        if type(x) is not np.ndarray or x.dtype != np.float64 or not (x.flags.c_contiguous and x.flags.writeable):
            return False
    N = q1.shape[0]
    return q1.shape == qd1.shape == (N, k) and u.shape == (N, k + 1) and t0.shape == (N,)


def _rows_of_shape(x, shape: tuple, width: int) -> np.ndarray:
    """``x`` broadcast to ``shape + (width,)``, as contiguous float rows ``(M, width)``."""
    x = np.asarray(x, dtype=float)
    if x.shape != shape + (width,):
        x = np.broadcast_to(x, shape + (width,))
    return kernel_array(x.reshape(-1, width))


class PlanarArm:
    """Kinematics and dynamics of a :class:`PlanarArmParams` arm, in matrix form over batches
    (``q`` of shape ``(..., n)``): each method evaluates :func:`arm_kinematics` and
    :func:`arm_dynamics` for every arm of the batch in one compiled call."""

    def __init__(self, params: PlanarArmParams):
        self.params = params
        self.n = params.n
        self._l = np.asarray(params.lengths)
        self._m = np.asarray(params.masses)
        self._rotor = np.asarray(params.rotor_inertia, dtype=float)

    def __repr__(self) -> str:
        return f"PlanarArm({self.params!r})"

    def _evaluate(self, q, qd=None):
        """``(p, J, J', D, B, G)`` at every arm of the batch, each with the batch's leading shape."""
        rows, shape = _rows(q, self.n)
        vel = np.zeros_like(rows) if qd is None else _rows(np.broadcast_to(np.asarray(qd, dtype=float), shape + (self.n,)), self.n)[0]
        out = _arm_kernel(self._l, self._m, self._rotor, float(self.params.g), rows, vel)
        return tuple(x.reshape(shape + x.shape[1:]) for x in out)

    def points(self, q) -> np.ndarray:
        """Positions of the link tips, shape ``(..., n, 2)``; the last is the end-effector."""
        return self._evaluate(q)[0]

    def forward_kinematics(self, q):
        """End-effector ``(x, y)`` [m]."""
        p = self.points(q)
        return p[..., -1, 0], p[..., -1, 1]

    def point_jacobians(self, q) -> np.ndarray:
        """``J_i = dp_i/dq`` for every tip, shape ``(..., n_points, 2, n)``."""
        return self._evaluate(q)[1]

    def point_jacobians_dot(self, q, qd) -> np.ndarray:
        """``d/dt J_i`` along ``qd``, shape as :meth:`point_jacobians`."""
        return self._evaluate(q, qd)[2]

    def ee_jacobian(self, q) -> np.ndarray:
        """``dp/dq`` of the end-effector, shape ``(..., 2, n)``."""
        return self.point_jacobians(q)[..., -1, :, :]

    def inertia_matrix(self, q) -> np.ndarray:
        return self._evaluate(q)[3]

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """``B = sum_i m_i J_i^T J_i'`` (``D' - 2B`` skew)."""
        return self._evaluate(q, qd)[4]

    def inertia_dot_matrix(self, q, qd) -> np.ndarray:
        B = self.coriolis_matrix(q, qd)
        return B + np.swapaxes(B, -1, -2)

    def gravity_vector(self, q) -> np.ndarray:
        """``G = -g sum_i m_i J_i^T e_y`` [N m] (gravity along +y)."""
        return self._evaluate(q)[5]

    def potential_energy(self, q):
        return -self.params.g * (self._m * self.points(q)[..., :, 1]).sum(-1)

    def kinetic_energy(self, q, qd):
        qd = np.asarray(qd, dtype=float)
        return 0.5 * np.einsum("...j,...jk,...k->...", qd, self.inertia_matrix(q), qd)

    # ------------------------------------------------------------ linear in parameters
    def theta(self) -> np.ndarray:
        """The parameters ``D, B, G`` are linear in: the masses, then the rotor inertias."""
        return np.concatenate([self._m, np.asarray(self.params.rotor_inertia)])

    def regressor(self, q, qd, v, a) -> np.ndarray:
        """``Y(q, q', v, a)``, shape ``(..., n, 2n)``, with ``Y theta = D a + B(q, q') v + G``:
        column ``i`` (mass ``i``) is ``J_i^T (J_i a + J_i' v - g e_y)``, column ``n + j`` (rotor
        ``j``) is ``a_j e_j``. The link lengths are taken as known."""
        q, qd, v, a = (np.asarray(x, dtype=float) for x in (q, qd, v, a))
        _, Ji, Jd, *_ = self._evaluate(q, qd)
        acc = np.einsum("...iaj,...j->...ia", Ji, a) + np.einsum("...iaj,...j->...ia", Jd, v)
        acc[..., 1] -= self.params.g
        mass_cols = np.einsum("...iaj,...ia->...ji", Ji, acc)  # (..., n joints, n masses)
        rotor_cols = a[..., :, None] * np.eye(self.n)
        return np.concatenate([mass_cols, rotor_cols], axis=-1)


class PlanarConstrainedModel:
    """An ``n``-link planar arm whose end-effector is held on a surface: (1)-(6) in matrix
    form, the interface the controllers use (``n``, ``m``, ``k``, :meth:`terms_at`,
    :meth:`constraint_matrices`, ``arm.gravity_vector``, ``arm.regressor``), for any ``n >= 2``.

    Every method evaluates the functions of one arm above (:func:`constrained_terms`,
    :func:`forward_of`, :func:`manifold_state`, :func:`last_joint`) for every arm of the batch:
    in one compiled call on a circle or a wall, in a Python loop over the arms on another surface
    (an ellipse, a user surface: the same functions, slower).

    Args:
        params: the arm.
        surface: the constraint surface (any :class:`~crobot_gym.model.surfaces.Surface`).
    """

    m = 1

    def __init__(self, params: PlanarArmParams | ArmParams, surface: Surface):
        if isinstance(params, ArmParams):
            params = PlanarArmParams.from_two_link(params)
        self.params = params
        self.arm = PlanarArm(params)
        self.surface = surface
        self.n = params.n
        self.k = self.n - 1
        spec = kernel_last_link(surface)
        if spec is None:  # the same functions, run by Python arm by arm
            self._surface, self._loops = surface, _PYTHON_LOOPS
        else:
            self._surface = (spec[0], kernel_array(spec[1][None]))  # a table of one row, as the loops take
            self._loops = (_terms_kernel, _state_kernel, _forward_kernel, _sigma_kernel)
        a = self.arm
        self._l_rows = a._l[None].astype(float)  # the loops' tables of the arm's constants: one row
        self._arm_args = (self._l_rows, a._m[None].astype(float), a._rotor[None], np.array([float(params.g)]), self._surface)
        q1 = np.zeros((721, self.k))  # joint 1 around, the other free joints straight
        q1[:, 0] = np.linspace(-np.pi, np.pi, 721)
        # Compiled once the process has the kernel loaded; until then in Python (7 ms, the same bits),
        # so that importing crobot_gym (the three-link task's model) does not load it (0.3-0.5 s).
        loaded = getattr(self._loops[3], "signatures", None)
        with np.errstate(all="ignore"):
            reach = self.sigma(q1) if loaded else _PYTHON_LOOPS[3](self._l_rows, surface, q1)
        if not np.isfinite(reach).any():
            raise ValueError(f"No configuration of {params!r} puts the end-effector on {surface!r}; move it within reach.")

    def __repr__(self) -> str:
        return f"PlanarConstrainedModel({self.params!r}, {self.surface!r})"

    # ---------------------------------------------------------------- constraint
    def sigma(self, q1):
        """The last joint ``q_n = sigma(q_1..q_k)`` [rad] (``q1`` of shape ``(..., k)``); NaN out of reach."""
        rows, shape = _rows(q1, self.k)
        return self._loops[3](self._l_rows, self._surface, rows).reshape(shape)

    def full(self, q1):
        """``q`` from the free joints: ``(..., k) -> (..., n)``."""
        q1 = np.asarray(q1, dtype=float)
        return np.concatenate([q1, self.sigma(q1)[..., None]], -1)

    def psi(self, q):
        return self.surface.phi(*self.arm.forward_kinematics(q))

    def residual_and_force_scale(self, q):
        """``(psi(q), |grad phi|)``: the constraint residual and the normal force per unit multiplier."""
        if self._loops[0] is _terms_kernel:
            rows, shape = _rows(q, self.n)
            out = _residual_kernel(self._l_rows, self._surface, rows)
            return out[0].reshape(shape), out[1].reshape(shape)
        x, y = self.arm.forward_kinematics(q)
        gx, gy = self.surface.grad(x, y)
        return self.surface.phi(x, y), np.sqrt(gx * gx + gy * gy)

    def dependent_state(self, q1, qd1):
        """``(q, q')`` of every joint from the free joints' ``q1, q1'`` (shapes ``(..., k)``)."""
        rows, shape = _rows(q1, self.k)
        vel = _rows_of_shape(qd1, shape, self.k)
        q, qd = self._loops[1](self._l_rows, self._surface, rows, vel)
        return q.reshape(shape + (self.n,)), qd.reshape(shape + (self.n,))

    def constraint_matrices(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(J, L)`` at ``q`` of shape ``(..., n)``: ``(..., 1, n)``, ``(..., n, k)``."""
        t = self.terms_at(q, np.zeros(np.shape(q)))
        return t.J, t.L

    def terms_at(self, q, qd) -> ReducedTerms:
        """Every term of (6) at a measured ``q, q'`` (shapes ``(..., n)``), as matrices."""
        q, qd = np.broadcast_arrays(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        rows, shape = _rows(q, self.n)
        vel, _ = _rows(qd, self.n)
        D, B, G, Jc, L, L_dot, B1 = (x.reshape(shape + x.shape[1:]) for x in self._loops[0](*self._arm_args, rows, vel))
        return ReducedTerms(q=q, qd=qd, D=D, B=B, G=G, J=Jc[..., None, :], L=L, L_dot=L_dot, B1=B1)

    def forward(self, q1, qd1, u, torque_fn=None, t=0.0):
        """Reduced forward dynamics on the manifold: ``(q1'', lambda)`` from the free joints'
        ``q1, q1'`` (shapes ``(..., k)``) and the torques ``u`` (``(..., n)``).
        ``torque_fn(t, q, qd)`` (``q``, ``qd`` and its result one value per joint: the
        perturbations' plant torques) adds a state-dependent torque."""
        rows, shape = _rows(q1, self.k)
        vel = _rows_of_shape(qd1, shape, self.k)
        u = _rows_of_shape(u, shape, self.n)
        if torque_fn is not None:
            q, qd = self.dependent_state(rows, vel)
            extra = torque_fn(t, tuple(q.T), tuple(qd.T))
            u = u + np.stack(np.broadcast_arrays(*extra), -1).reshape(-1, self.n)
        qdd1, lam = self._loops[2](*self._arm_args, rows, vel, kernel_array(u))
        return qdd1.reshape(shape + (self.k,)), lam.reshape(shape)

    def advance(self, q1, qd1, u, dt: float, n_substeps: int = 1, torque_fn=None, t0=0.0, carry=None):
        """``(PeriodEnd, None)``: :func:`advance_reduced` on this model, in the period call both models
        answer (:meth:`ConstrainedModel.advance <crobot_gym.model.constrained.ConstrainedModel.advance>`;
        nothing is carried to the next period)."""
        return advance_reduced(self, q1, qd1, u, dt, n_substeps, torque_fn, t0), None

    def state_at(self, q1, qd1):
        """``(q, q', psi, |grad phi|)`` of the free joints' state: what :class:`PeriodEnd` holds of it."""
        q, qd = self.dependent_state(q1, qd1)
        return (q, qd, *self.residual_and_force_scale(q))


class StackedPlanarModel:
    """Several ``n``-joint plants, each arm of a batch with its own (a family's members differ in
    masses, payload, lengths, rotor inertia, the surface's place): the methods of
    :class:`PlanarConstrainedModel` that an env steps with (``sigma``, ``dependent_state``,
    ``residual_and_force_scale``, ``forward``, and :func:`advance_reduced` on it), the loops given
    one row of the arm's constants per arm. Each arm runs its own plant's functions on its own
    constants, so it gets the bits its plant gives it alone. Only on surfaces a kernel takes, of one
    kind (circles, or walls).

    Args:
        models: the plants (:class:`PlanarConstrainedModel`).
        index: the plant of each arm, shape ``(N,)``; the methods take exactly ``N`` arms.
    """

    m = 1

    def __init__(self, models, index: np.ndarray):
        if not self.stackable(models):
            raise ValueError("StackedPlanarModel needs n-joint plants of one n, on circles or on walls.")
        first = models[0]
        self.n, self.k, self._loops = first.n, first.k, first._loops
        self.surfaces = tuple(m.surface for m in models)
        self.index = np.array(index, copy=True)
        rows = [np.concatenate([m._arm_args[j] for m in models])[self.index] for j in range(4)]
        self._l_rows = rows[0]
        self._surface = (first._surface[0], np.concatenate([m._surface[1] for m in models])[self.index])
        self._arm_args = (*rows, self._surface)

    @staticmethod
    def stackable(models) -> bool:
        """Whether ``models`` stack: n-joint plants of one ``n`` on surfaces of one kind that a kernel takes."""
        first = models[0]
        return all(isinstance(m, PlanarConstrainedModel) and m.n == first.n and m._loops[0] is _terms_kernel
                   and m._surface[0] == first._surface[0] and m._surface[1].shape == first._surface[1].shape
                   for m in models)  # fmt: skip

    # PlanarConstrainedModel's methods, on the stacked tables (their kernel branches: the plants stack
    # only on surfaces a kernel takes)
    sigma = PlanarConstrainedModel.sigma
    dependent_state = PlanarConstrainedModel.dependent_state
    forward = PlanarConstrainedModel.forward
    residual_and_force_scale = PlanarConstrainedModel.residual_and_force_scale
    advance = PlanarConstrainedModel.advance
    state_at = PlanarConstrainedModel.state_at


def advance_reduced(model: PlanarConstrainedModel, q1, qd1, u, dt: float, n_substeps: int = 1, torque_fn=None,
                    t0=0.0) -> PeriodEnd:  # fmt: skip
    """One control period of the reduced model of ``model`` under the held torques ``u``, by
    ``n_substeps`` classical RK4 steps (:func:`crobot_gym.model.integrator.rk4_period`, the one
    integrator of both models, whose docstring gives the stage-time rule), and the state an env
    reads at its end (:class:`PeriodEnd`: :meth:`PlanarConstrainedModel.dependent_state` and
    :meth:`~PlanarConstrainedModel.residual_and_force_scale` there, the same bits).
    ``torque_fn(t, q, qd)`` adds the plant torques at every stage (``t0`` a float or one time per
    arm). On a circle or a wall without plant torques, one compiled call."""

    if torque_fn is None and model._loops[0] is _terms_kernel:  # the whole period in one compiled call
        if _kernel_rows(q1, qd1, u, t0, model.k):  # a batch's rows as the kernel takes them: passed on as they are
            shape, rows, t = q1.shape[:1], q1, t0
        else:
            rows, shape = _rows(q1, model.k)
            t = np.asarray(t0, dtype=float)
            t = kernel_array((t if t.shape == shape else np.broadcast_to(t, shape)).reshape(-1))
            qd1, u = _rows_of_shape(qd1, shape, model.k), _rows_of_shape(u, shape, model.n)
        q1, qd1, lam, q, qd, res = _period_kernel(*model._arm_args, rows, qd1, u, dt, n_substeps, t)
        if shape != rows.shape[:1]:
            q1, qd1, lam = q1.reshape(shape + (model.k,)), qd1.reshape(shape + (model.k,)), lam.reshape(shape)
            q, qd = q.reshape(shape + (model.n,)), qd.reshape(shape + (model.n,))
        return PeriodEnd(q1, qd1, lam, q, qd, res[0].reshape(shape), res[1].reshape(shape))

    period = getattr(torque_fn, "planar_period", None)
    if period is not None and model._loops[0] is _terms_kernel:  # the built-in plant torques: one compiled call
        end = period(model, q1, qd1, u, dt, n_substeps, t0)  # (crobot_gym.perturbations.compiled)
        if end is not None:
            q1, qd1, lam, q, qd, res = end
            return PeriodEnd(q1, qd1, lam, q, qd, res[0], res[1])

    def stage(data, t, x, v, cache, cached):
        return (*model.forward(x, v, u, torque_fn, t), None)

    q1, qd1, lam, _ = rk4_period(stage, None, np.asarray(q1, dtype=float), np.asarray(qd1, dtype=float), dt, n_substeps,
                                 t0, None, False)  # fmt: skip
    q, qd = model.dependent_state(q1, qd1)
    return PeriodEnd(q1, qd1, lam, q, qd, *model.residual_and_force_scale(q))


def integrate_reduced(model: PlanarConstrainedModel, q1, qd1, u, dt: float, n_substeps: int = 1, torque_fn=None,
                      t0=0.0):  # fmt: skip
    """``(q1, q1', lambda)`` at the end of one control period: :func:`advance_reduced`'s first three."""
    return advance_reduced(model, q1, qd1, u, dt, n_substeps, torque_fn, t0)[:3]
