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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.model.constrained import ReducedTerms
from crobot_gym.model.integrator import rk4_period
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Surface, wrap_angle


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
        return len(self.lengths)

    @classmethod
    def from_two_link(cls, p: ArmParams) -> PlanarArmParams:
        """The paper's two-link arm as a planar arm."""
        return cls((p.l1, p.l2), (p.m1, p.m2), p.g, p.rotor_inertia)

    @classmethod
    def three_link(cls) -> PlanarArmParams:
        """The three-link arm of the task family: the paper's two links (1 m, 0.8 m, 0.5 kg
        each) and a third of 0.6 m carrying 0.3 kg (the end-effector)."""
        return cls()


class PlanarArm:
    """Kinematics and dynamics of a :class:`PlanarArmParams` arm, in matrix form over batches
    (``q`` of shape ``(..., n)``)."""

    def __init__(self, params: PlanarArmParams):
        self.params = params
        self.n = params.n
        self._l = np.asarray(params.lengths)
        self._m = np.asarray(params.masses)
        self._rotor = np.diag(params.rotor_inertia)
        n = self.n
        i, a, j = np.ogrid[:n, :n, :n]
        self._between = ((j <= a) & (a <= i)).astype(float)  # [i, a, j]: link a lies between joint j and tip i

    def __repr__(self) -> str:
        return f"PlanarArm({self.params!r})"

    def _link_directions(self, q):
        th = np.cumsum(np.asarray(q, dtype=float), axis=-1)  # absolute link angles
        return th, np.cos(th), np.sin(th)

    def points(self, q) -> np.ndarray:
        """Positions of the link tips, shape ``(..., n, 2)``; the last is the end-effector."""
        _, c, s = self._link_directions(q)
        return np.stack([np.cumsum(self._l * c, -1), np.cumsum(self._l * s, -1)], axis=-1)

    def forward_kinematics(self, q):
        """End-effector ``(x, y)`` [m]."""
        p = self.points(q)
        return p[..., -1, 0], p[..., -1, 1]

    def point_jacobians(self, q) -> np.ndarray:
        """``J_i = dp_i/dq`` for every tip, shape ``(..., n_points, 2, n)``: column ``j`` of
        ``J_i`` is ``sum_{a=j..i} l_a (-sin th_a, cos th_a)`` (zero for ``j > i``)."""
        _, c, s = self._link_directions(q)
        return self._tip_sums(-self._l * s, self._l * c)

    def point_jacobians_dot(self, q, qd) -> np.ndarray:
        """``d/dt J_i`` along ``qd``, shape as :meth:`point_jacobians` (each link's term times its
        absolute angular velocity ``w_a``, the derivative of ``(-sin, cos)`` being ``-(cos, sin)``)."""
        _, c, s = self._link_directions(q)
        w = np.cumsum(np.asarray(qd, dtype=float), -1)  # absolute link angular velocities
        return self._tip_sums(-self._l * c * w, -self._l * s * w)

    def _tip_sums(self, lx, ly) -> np.ndarray:
        """``out[..., i, :, j] = sum_{a=j..i} (lx_a, ly_a)``: each link's contribution summed over
        the links between joint ``j`` and tip ``i``."""
        M = self._between
        return np.stack([np.einsum("...a,iaj->...ij", lx, M), np.einsum("...a,iaj->...ij", ly, M)], axis=-2)

    def kinematics(self, q):
        """``(cos th, sin th, J_i, p_i)``: the absolute link directions, every tip's Jacobian and
        position, from one evaluation (what :meth:`dynamics` reuses)."""
        _, c, s = self._link_directions(q)
        lc, ls = self._l * c, self._l * s
        return c, s, self._tip_sums(-ls, lc), np.stack([np.cumsum(lc, -1), np.cumsum(ls, -1)], axis=-1)

    def dynamics(self, q, qd, kin=None):
        """``(D, B, G, J_i, J_i')`` at ``q, q'`` from one evaluation of the link directions and
        the tip Jacobians (what :meth:`inertia_matrix`, :meth:`coriolis_matrix`,
        :meth:`gravity_vector`, :meth:`point_jacobians` and :meth:`point_jacobians_dot` give);
        ``kin`` is :meth:`kinematics` at ``q`` if already computed."""
        c, s, Ji, _ = self.kinematics(q) if kin is None else kin
        w = np.cumsum(np.asarray(qd, dtype=float), -1)
        l, m = self._l, self._m
        Jd = self._tip_sums(-l * c * w, -l * s * w)
        D = np.einsum("i,...iaj,...iak->...jk", m, Ji, Ji) + self._rotor
        B = np.einsum("i,...iaj,...iak->...jk", m, Ji, Jd)
        G = -self.params.g * np.einsum("i,...ij->...j", m, Ji[..., :, 1, :])
        return D, B, G, Ji, Jd

    def ee_jacobian(self, q) -> np.ndarray:
        """``dp/dq`` of the end-effector, shape ``(..., 2, n)``."""
        return self.point_jacobians(q)[..., -1, :, :]

    def inertia_matrix(self, q) -> np.ndarray:
        Ji = self.point_jacobians(q)
        return np.einsum("i,...iaj,...iak->...jk", self._m, Ji, Ji) + self._rotor

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """``B = sum_i m_i J_i^T J_i'`` (``D' - 2B`` skew)."""
        Ji, Jd = self.point_jacobians(q), self.point_jacobians_dot(q, qd)
        return np.einsum("i,...iaj,...iak->...jk", self._m, Ji, Jd)

    def inertia_dot_matrix(self, q, qd) -> np.ndarray:
        B = self.coriolis_matrix(q, qd)
        return B + np.swapaxes(B, -1, -2)

    def gravity_vector(self, q) -> np.ndarray:
        """``G = -g sum_i m_i J_i^T e_y`` [N m] (gravity along +y)."""
        Ji = self.point_jacobians(q)
        return -self.params.g * np.einsum("i,...ij->...j", self._m, Ji[..., :, 1, :])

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
        Ji, Jd = self.point_jacobians(q), self.point_jacobians_dot(q, qd)
        acc = np.einsum("...iaj,...j->...ia", Ji, a) + np.einsum("...iaj,...j->...ia", Jd, v)
        acc[..., 1] -= self.params.g
        mass_cols = np.einsum("...iaj,...ia->...ji", Ji, acc)  # (..., n joints, n masses)
        rotor_cols = a[..., :, None] * np.eye(self.n)
        return np.concatenate([mass_cols, rotor_cols], axis=-1)


class PlanarConstrainedModel:
    """An ``n``-link planar arm whose end-effector is held on a surface: (1)-(6) in matrix
    form, the interface the controllers use (``n``, ``m``, ``k``, :meth:`terms_at`,
    :meth:`constraint_matrices`, ``arm.gravity_vector``, ``arm.regressor``), for any ``n >= 2``.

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
        q1 = np.zeros((721, self.k))  # joint 1 around, the other free joints straight
        q1[:, 0] = np.linspace(-np.pi, np.pi, 721)
        if not np.isfinite(self.sigma(q1)).any():
            raise ValueError(f"No configuration of {params!r} puts the end-effector on {surface!r}; move it within reach.")

    def __repr__(self) -> str:
        return f"PlanarConstrainedModel({self.params!r}, {self.surface!r})"

    # ---------------------------------------------------------------- constraint
    def sigma(self, q1):
        """The last joint ``q_n = sigma(q_1..q_k)`` [rad] (``q1`` of shape ``(..., k)``); NaN out of reach."""
        q1 = np.asarray(q1, dtype=float)
        q = np.concatenate([q1, np.zeros(q1.shape[:-1] + (1,))], -1)
        tip = self.arm.points(q)[..., -2, :]  # the last joint, where the last link starts
        beta = self.surface.last_link_angle(tip[..., 0], tip[..., 1], self.params.lengths[-1])
        return wrap_angle(beta - q1.sum(-1))

    def full(self, q1):
        """``q`` from the free joints: ``(..., k) -> (..., n)``."""
        q1 = np.asarray(q1, dtype=float)
        return np.concatenate([q1, self.sigma(q1)[..., None]], -1)

    def psi(self, q):
        return self.surface.phi(*self.arm.forward_kinematics(q))

    def residual_and_force_scale(self, q):
        """``(psi(q), |grad phi|)``: the constraint residual and the normal force per unit multiplier."""
        x, y = self.arm.forward_kinematics(q)
        gx, gy = self.surface.grad(x, y)
        return self.surface.phi(x, y), np.sqrt(gx * gx + gy * gy)

    def dependent_state(self, q1, qd1):
        """``(q, q')`` of every joint from the free joints' ``q1, q1'`` (shapes ``(..., k)``)."""
        q = self.full(q1)
        return q, np.einsum("...jc,...c->...j", self._L(self._jacobian(q)), np.asarray(qd1, dtype=float))

    def constraint_matrices(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(J, L)`` at ``q`` of shape ``(..., n)``: ``(..., 1, n)``, ``(..., n, k)``."""
        J = self._jacobian(q)
        return J[..., None, :], self._L(J)

    def _jacobian(self, q):
        return self._at_tip(self.arm.kinematics(q))[4]

    def _at_tip(self, kin):
        """``(x, y, gx, gy, J)``: the end-effector, the surface's gradient there and the constraint
        Jacobian ``J = grad phi . dp/dq``, from the arm's :meth:`~PlanarArm.kinematics`."""
        x, y = kin[3][..., -1, 0], kin[3][..., -1, 1]
        gx, gy = self.surface.grad(x, y)
        P = kin[2][..., -1, :, :]
        return x, y, gx, gy, np.asarray(gx)[..., None] * P[..., 0, :] + np.asarray(gy)[..., None] * P[..., 1, :]

    def _L(self, J):
        k = self.k
        shape = J.shape[:-1]
        L = np.zeros(shape + (self.n, k))
        L[..., :k, :] = np.eye(k)
        L[..., k, :] = -J[..., :k] / J[..., k:]
        return L

    def terms_at(self, q, qd) -> ReducedTerms:
        """Every term of (6) at a measured ``q, q'`` (shapes ``(..., n)``), as matrices."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        kin = self.arm.kinematics(q)
        return self._terms(q, qd, kin, *self._at_tip(kin))

    def _terms(self, q, qd, kin, x, y, gx, gy, J) -> ReducedTerms:
        """:meth:`terms_at`, given the arm's :meth:`~PlanarArm.kinematics` at ``q`` and
        :meth:`_at_tip` of them."""
        k = self.k
        D, B, G, Ji, Jdi = self.arm.dynamics(q, qd, kin)
        P, Pd = Ji[..., -1, :, :], Jdi[..., -1, :, :]
        gx, gy = np.asarray(gx)[..., None], np.asarray(gy)[..., None]
        L = self._L(J)
        pd = np.einsum("...aj,...j->...a", P, qd)
        hx, hy = self.surface.hess_times(x, y, pd[..., 0], pd[..., 1])
        Jd = (np.asarray(hx)[..., None] * P[..., 0, :] + np.asarray(hy)[..., None] * P[..., 1, :]
              + gx * Pd[..., 0, :] + gy * Pd[..., 1, :])  # fmt: skip
        L_dot = np.zeros_like(L)
        L_dot[..., k, :] = -np.einsum("...j,...jc->...c", Jd, L) / J[..., k:]
        B1 = D @ L_dot + B @ L
        return ReducedTerms(q=q, qd=qd, D=D, B=B, G=G, J=J[..., None, :], L=L, L_dot=L_dot, B1=B1)

    def forward(self, q1, qd1, u, torque_fn=None, t=0.0):
        """Reduced forward dynamics on the manifold: ``(q1'', lambda)`` from the free joints'
        ``q1, q1'`` (shapes ``(..., k)``) and the torques ``u`` (``(..., n)``).
        ``torque_fn(t, q, qd)`` (``q``, ``qd`` and its result one value per joint: the
        perturbations' plant torques) adds a state-dependent torque."""
        q1, qd1, u = (np.asarray(x, dtype=float) for x in (q1, qd1, u))
        q = self.full(q1)
        kin = self.arm.kinematics(q)
        tip = self._at_tip(kin)
        J = tip[4]
        qd = np.einsum("...jc,...c->...j", self._L(J), qd1)
        if torque_fn is not None:
            extra = torque_fn(t, tuple(np.moveaxis(q, -1, 0)), tuple(np.moveaxis(qd, -1, 0)))
            u = u + np.stack(np.broadcast_arrays(*extra), -1)
        t = self._terms(q, qd, kin, *tip)
        c = np.einsum("...jc,...c->...j", t.B1, qd1) + t.G
        A = np.swapaxes(t.L, -1, -2) @ t.D @ t.L
        qdd1 = np.linalg.solve(A, np.einsum("...jc,...j->...c", t.L, u - c)[..., None])[..., 0]
        DLq = np.einsum("...jk,...kc,...c->...j", t.D, t.L, qdd1)
        lam = np.einsum("...j,...j->...", J, DLq + c - u) / np.einsum("...j,...j->...", J, J)
        return qdd1, lam


def integrate_reduced(model: PlanarConstrainedModel, q1, qd1, u, dt: float, n_substeps: int = 1, torque_fn=None,
                      t0=0.0):  # fmt: skip
    """One control period of the reduced model of ``model`` under the held torques ``u``, by
    ``n_substeps`` classical RK4 steps (:func:`crobot_gym.model.integrator.rk4_period`, the one
    integrator of both models, whose docstring gives the stage-time rule): returns
    ``(q1, q1', lambda)`` at the end of the period, ``lambda`` read there (the sampled force
    sensor). ``torque_fn(t, q, qd)`` adds the plant torques at every stage (``t0`` a float or one
    time per arm)."""

    def stage(t, x, v, cache):
        return (*model.forward(x, v, u, torque_fn, t), None)

    q1, qd1, lam, _ = rk4_period(stage, np.asarray(q1, dtype=float), np.asarray(qd1, dtype=float), dt, n_substeps, t0)
    return q1, qd1, lam
