"""Dynamics and kinematics of the planar two-link arm, equation (27) of the paper.

    D(q) q'' + B(q, q') q' + G(q) = u + J(q)^T lambda

with the reading-notes fix ``F12 = m2 l1 l2 sin q2`` (the OCR'd ``sin q1`` breaks Property 1).

The formulas are written entry by entry on scalars **or** arrays of any shape (``q1``, ``q2``
may be floats or ``(N,)`` arrays): the same code is the single environment's plant, the batched
plant and the controllers' nominal model. The ``*_matrix`` methods stack the entries into
``(..., 2, 2)`` / ``(..., 2)`` arrays for matrix-form code (controllers, tests).
"""

from __future__ import annotations

import math

import numpy as np

from crobot_gym.model._jit import compiled_as, jitable, kernel, kernel_array
from crobot_gym.model._scalar import cos, sin
from crobot_gym.model.params import ArmParams


# The formulas of (27), entry by entry: plain functions of floats or arrays that the batched
# kernels compile too (crobot_gym.model._jit). ``tr`` is :func:`trig`'s tuple.
def trig(q1, q2, fixed=None):
    """``(cos q1, sin q1, cos q2, sin q2, cos(q1+q2), sin(q1+q2))``, computed once per state.

    On floats six :mod:`math` calls. On arrays the sum angle by the addition formulas (four
    trigonometric calls, not six: on a batch they are most of the cost), equal to rounding;
    ``fixed`` is ``(q2, cos q2, sin q2)`` of a fixed ``q2`` array (a StackedModel's), reused when
    ``q2`` is that array. A kernel runs the arrays' formulas, arm by arm."""
    if isinstance(q1, float) and isinstance(q2, float):
        return float_trig(q1, q2)
    if fixed is not None and q2 is fixed[0]:
        c1, s1, c2, s2 = cos(q1), sin(q1), fixed[1], fixed[2]
    else:
        c1, s1, c2, s2 = cos(q1), sin(q1), cos(q2), sin(q2)
    return _by_addition(c1, s1, c2, s2)


@jitable
def float_trig(q1, q2):
    """:func:`trig` of one arm on floats: six calls of the C library's functions."""
    b = q1 + q2
    return math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(b), math.sin(b)


@jitable
def _by_addition(c1, s1, c2, s2):
    return c1, s1, c2, s2, c1 * c2 - s1 * s2, s1 * c2 + c1 * s2


@compiled_as(trig)
def _trig(q1, q2, fixed=None):
    return _by_addition(math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2))


@jitable
def forward_kinematics_of(l1, l2, tr):
    """End-effector position ``(x, y)`` [m]."""
    return l1 * tr[0] + l2 * tr[4], l1 * tr[1] + l2 * tr[5]


@jitable
def ee_jacobian_of(l1, l2, tr):
    """Entries ``(x_1, x_2, y_1, y_2)`` of ``dp/dq`` (``x_i = dx/dq_i``)."""
    x2, y2 = -l2 * tr[5], l2 * tr[4]
    return -l1 * tr[1] + x2, x2, l1 * tr[0] + y2, y2


@jitable
def ee_jacobian_dot_of(l1, l2, tr, qd1, qd2):
    """Entries of ``d/dt (dp/dq)`` along ``q'``, ordered as :func:`ee_jacobian_of`."""
    bd = qd1 + qd2
    x2, y2 = -l2 * tr[4] * bd, -l2 * tr[5] * bd
    return -l1 * tr[0] * qd1 + x2, x2, -l1 * tr[1] * qd1 + y2, y2


@jitable
def inertia_of(a, b, c, j1, j2, cos_q2):
    """``(D11, D12, D22)`` [kg m^2], rotors included, from the constant groups of (27)."""
    bc = b * cos_q2
    return a + 2.0 * bc + j1, c + bc, c + j2


@jitable
def gravity_of(g1, g2, cos_q1, cos_q12):
    """``(G1, G2)`` [N m], gravity along +y."""
    gg2 = -g2 * cos_q12
    return -g1 * cos_q1 + gg2, gg2


class TwoLinkArm:
    """Rigid two-link arm with point masses at the link tips.

    Args:
        params: the arm's parameters.
    """

    n = 2  #: number of joints

    def __init__(self, params: ArmParams):
        self.params = params
        p = params
        # Constant groups of (27); names follow the paper.
        self._a = (p.m1 + p.m2) * p.l1**2 + p.m2 * p.l2**2  # D11 without the cos term
        self._b = p.m2 * p.l1 * p.l2  # F12 / sin q2, and the cos coefficient
        self._c = p.m2 * p.l2**2  # D22
        self._g1 = p.g * (p.m1 + p.m2) * p.l1
        self._g2 = p.g * p.m2 * p.l2
        self._l1, self._l2 = p.l1, p.l2
        self._j1, self._j2 = p.rotor_inertia
        self._fixed_q2_trig = None  # (q2, cos q2, sin q2) of a StackedModel's fixed q2 array

    def __repr__(self) -> str:
        return f"TwoLinkArm({self.params!r})"

    def constants(self) -> np.ndarray:
        """The constant groups ``(a, b, c, g1, g2, l1, l2, j1, j2)`` the entries are written in."""
        return np.array([self._a, self._b, self._c, self._g1, self._g2, self._l1, self._l2, self._j1, self._j2], dtype=float)

    # ----------------------------------------------------------------- kinematics
    def trig(self, q1, q2):
        """:func:`trig` at ``q1, q2``: every entry method below takes it as ``tr=``, so that one
        evaluation of the dynamics computes its trigonometric functions once."""
        return trig(q1, q2, self._fixed_q2_trig)

    def forward_kinematics(self, q1, q2, tr=None):
        """End-effector position ``(x, y)`` [m]."""
        return forward_kinematics_of(self._l1, self._l2, self.trig(q1, q2) if tr is None else tr)

    def elbow(self, q1):
        """Elbow (tip of link 1) position ``(x, y)`` [m]."""
        return self.params.l1 * cos(q1), self.params.l1 * sin(q1)

    def ee_jacobian(self, q1, q2, tr=None):
        """Entries ``(x_1, x_2, y_1, y_2)`` of ``dp/dq`` (``x_i = dx/dq_i``)."""
        return ee_jacobian_of(self._l1, self._l2, self.trig(q1, q2) if tr is None else tr)

    def ee_jacobian_dot(self, q1, q2, qd1, qd2, tr=None):
        """Entries of ``d/dt (dp/dq)`` along ``q'``, ordered as :meth:`ee_jacobian`."""
        return ee_jacobian_dot_of(self._l1, self._l2, self.trig(q1, q2) if tr is None else tr, qd1, qd2)

    # ------------------------------------------------------------------- dynamics
    def inertia(self, q2, tr=None):
        """Entries ``(D11, D12, D22)`` of the symmetric inertia matrix [kg m^2], rotors included."""
        return inertia_of(self._a, self._b, self._c, self._j1, self._j2, cos(q2) if tr is None else tr[2])

    def coriolis_factor(self, q2, tr=None):
        """``F12(q2) = m2 l1 l2 sin q2`` [kg m^2]; ``B = [[-F q2', -F (q1'+q2')], [F q1', 0]]``."""
        return self._b * (sin(q2) if tr is None else tr[3])

    def gravity(self, q1, q2, tr=None):
        """Gravity torque ``(G1, G2)`` [N m] as printed in (27): gravity along +y."""
        if tr is None:
            c1, c12 = cos(q1), cos(q1 + q2)
        else:
            c1, c12 = tr[0], tr[4]
        return gravity_of(self._g1, self._g2, c1, c12)

    # --------------------------------------------------------- matrix-form views
    def inertia_matrix(self, q) -> np.ndarray:
        """``D(q)``, shape ``(..., 2, 2)``."""
        q = np.asarray(q, dtype=float)
        d11, d12, d22 = self.inertia(q[..., 1])
        return _mat2(d11, d12, d12, d22)

    def inertia_dot_matrix(self, q, qd) -> np.ndarray:
        """``dD/dt`` along ``qd``, shape ``(..., 2, 2)``."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        w = -self.coriolis_factor(q[..., 1]) * qd[..., 1]
        return _mat2(2 * w, w, w, 0 * w)

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """``B(q, q')`` of (27), shape ``(..., 2, 2)``; ``D' - 2B`` is skew (Property 1)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        f = self.coriolis_factor(q[..., 1])
        return _mat2(-f * qd[..., 1], -f * (qd[..., 0] + qd[..., 1]), f * qd[..., 0], 0 * f)

    def gravity_vector(self, q) -> np.ndarray:
        """``G(q)``, shape ``(..., 2)``."""
        q = np.asarray(q, dtype=float)
        return _cols(*self.gravity(q[..., 0], q[..., 1]))

    # ---------------------------------------------------------- linear in parameters
    def theta(self) -> np.ndarray:
        """The arm's base parameters, shape ``(7,)``: ``D, B, G`` of (27) are linear in them."""
        p = self.params
        return np.array([(p.m1 + p.m2) * p.l1**2, p.m2 * p.l2**2, p.m2 * p.l1 * p.l2,
                         (p.m1 + p.m2) * p.l1 * p.g, p.m2 * p.l2 * p.g, *p.rotor_inertia])  # fmt: skip

    def regressor(self, q, qd, v, a) -> np.ndarray:
        """``Y(q, q', v, a)``, shape ``(..., 2, 7)``, with ``Y theta = D(q) a + B(q, q') v + G(q)``.

        The Slotine-Li regressor of (27): ``v``, ``a`` are the reference velocity and
        acceleration (``q_r'``, ``q_r''``) of a regressor-based adaptive law. Arguments of one
        shape ``(..., 2)`` take one compiled call (:func:`_regressor_kernel`, the same formulas:
        NumPy's ``cos`` and ``sin`` are the C library's, ``tests/test_model.py``).
        """
        q, qd, v, a = (np.asarray(x, dtype=float) for x in (q, qd, v, a))
        if q.shape == qd.shape == v.shape == a.shape and q.shape[-1:] == (2,):
            rows = [kernel_array(x.reshape(-1, 2)) for x in (q, qd, v, a)]
            return _regressor_kernel(*rows).reshape(q.shape[:-1] + (2, 7))
        c1, c2, s2 = np.cos(q[..., 0]), np.cos(q[..., 1]), np.sin(q[..., 1])
        c12 = np.cos(q[..., 0] + q[..., 1])
        e = regressor_entries(c1, c2, s2, c12, qd[..., 0], qd[..., 1], v[..., 0], v[..., 1], a[..., 0], a[..., 1])
        y = _cols(*e)
        return y.reshape(y.shape[:-1] + (2, 7))

    # -------------------------------------------------------------------- energy
    def kinetic_energy(self, q2, qd1, qd2):
        """``0.5 q'^T D q'`` [J]."""
        d11, d12, d22 = self.inertia(q2)
        return 0.5 * (d11 * qd1 * qd1 + 2.0 * d12 * qd1 * qd2 + d22 * qd2 * qd2)

    def potential_energy(self, q1, q2):
        """Potential whose gradient is :meth:`gravity` [J] (zero on the x axis)."""
        return -(self._g1 * sin(q1) + self._g2 * sin(q1 + q2))


def _shape(xs) -> tuple:
    shapes = [np.shape(x) for x in xs]
    return shapes[0] if all(sh == shapes[0] for sh in shapes) else np.broadcast_shapes(*shapes)


def _mat2(a, b, c, d) -> np.ndarray:
    """``[[a, b], [c, d]]`` over the (broadcast) batch shape of the entries: ``(..., 2, 2)``."""
    out = np.empty(_shape((a, b, c, d)) + (2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = a, b, c, d
    return out


def _cols(*xs) -> np.ndarray:
    """The entries side by side along a last axis (``np.stack(xs, -1)``, broadcast, with less overhead)."""
    out = np.empty(_shape(xs) + (len(xs),))
    for i, x in enumerate(xs):
        out[..., i] = x
    return out


@jitable
def regressor_entries(c1, c2, s2, c12, qd1, qd2, v1, v2, a1, a2):
    """The 14 entries of :meth:`TwoLinkArm.regressor`'s ``Y``, row by row, from ``cos q1, cos q2,
    sin q2, cos(q1 + q2)``, the joint velocities ``q'``, and ``v``, ``a``."""
    return (a1, a1 + a2, 2 * c2 * a1 + c2 * a2 - s2 * qd2 * v1 - s2 * (qd1 + qd2) * v2, -c1, -c12, a1, 0.0,
            0.0, a1 + a2, c2 * a1 + s2 * qd1 * v1, 0.0, -c12, 0.0, a2)  # fmt: skip


@kernel
def _regressor_kernel(q, qd, v, a):
    """:func:`regressor_entries` for rows ``q, q', v, a`` of shape ``(N, 2)``: ``(N, 14)``."""
    n = q.shape[0]
    out = np.empty((n, 14))
    for i in range(n):
        e = regressor_entries(math.cos(q[i, 0]), math.cos(q[i, 1]), math.sin(q[i, 1]), math.cos(q[i, 0] + q[i, 1]),
                              qd[i, 0], qd[i, 1], v[i, 0], v[i, 1], a[i, 0], a[i, 1])  # fmt: skip
        for j in range(14):
            out[i, j] = e[j]
    return out
