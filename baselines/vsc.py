"""The paper's controllers: adaptive variable-structure control (11)-(16) and Lemma 1.

    s1   = e_m' + Lambda e_m                                             (10)
    q_r' = q1d' - Lambda e_m,   q_r'' = q1d'' - Lambda e_m'              (12) (hats read as dots)
    u    = -K_d L s1 - (b2/b1) L [r1 |q_r''| + r2 (1+b3) |q1'| |q_r'| + r3] s1/(|s1|+delta)
           - J^T lambda_c,      lambda_c = lambda_d - K_lambda (lambda - lambda_d)   (11), (13)
    r1'  = eta1 b2 m(|x|) |s1|^2/(|s1|+delta) |q_r''|                    (14)
    r2'  = eta2 b2 (1+b3) m(|x|) |s1|^2/(|s1|+delta) |q1'| |q_r'|        (15)
    r3'  = eta3 b2 m(|x|) |s1|^2/(|s1|+delta)                            (16)

with ``x = [e_m, e_m']`` and ``m`` the continuous dead zone of Brogliato & Trofino-Neto
(docs/reproducing-the-paper.md: 0 below ``modulation_inner``, linear, 1 above ``modulation_outer``). Written for
the general reduced-order model: ``L(q1)`` and ``J(q)`` come from the nominal model at the
measured ``q``; no regressor, no inertia, only the constraint's kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.base import Controller, as_matrix, mtv, mv
from crobot_gym.policy import ControlContext, Observation


@dataclass(frozen=True)
class VSCGains:
    """Gains of (11)-(16); defaults are the paper's Section 4 (``paper`` preset).

    Attributes:
        K_d: ``n x n`` (or scalar: ``K_d I``) [N m s/rad] (paper: ``5 I``).
        Lambda: ``k x k`` (or scalar) [1/s] (paper: ``4``).
        K_lambda: ``m x m`` (or scalar) force feedback gain [-] (paper: ``0.8``). With the
            sampled force sensor the force loop is stable for ``K_lambda < 1``.
        eta: adaptation rates ``(eta1, eta2, eta3)`` (paper: ``4.5`` each).
        delta: boundary layer of ``s1/(|s1|+delta)`` [rad/s] (paper: ``0.2``).
        modulation_inner: ``|x|`` below which adaptation is off [-] (the paper's dead zone ``eps = 0.2``).
        modulation_outer: ``|x|`` above which adaptation is full (``2 eps = 0.4``, docs/reproducing-the-paper.md).
        beta1, beta2, beta3: bounds of Assumptions A.2, A.3 (paper: ``1, 1, 0``).
        rho0: initial ``rho_hat`` (paper: ``(2, 1, 1)``); for the fixed-gain law the held
            ``rho_d`` (paper: ``(3.5, 3.5, 20)``).
        adapt: integrate (14)-(16) (``True``) or hold ``rho_hat = rho0`` (Lemma 1).

    ``K_e = 10 I`` of the paper appears in no equation and is left out.
    """

    K_d: float | tuple = 5.0
    Lambda: float | tuple = 4.0
    K_lambda: float | tuple = 0.8
    eta: tuple[float, float, float] = (4.5, 4.5, 4.5)
    delta: float = 0.2
    modulation_inner: float = 0.2
    modulation_outer: float = 0.4
    beta1: float = 1.0
    beta2: float = 1.0
    beta3: float = 0.0
    rho0: tuple[float, float, float] = (2.0, 1.0, 1.0)
    adapt: bool = True

    def __post_init__(self) -> None:
        if not self.delta > 0:
            raise ValueError(f"VSCGains.delta must be > 0 (it smooths the switching), got {self.delta}.")
        if not 0 <= self.modulation_inner < self.modulation_outer:
            raise ValueError("VSCGains needs 0 <= modulation_inner < modulation_outer.")
        if not (self.beta1 > 0 and self.beta2 > 0 and self.beta3 >= 0):
            raise ValueError("VSCGains needs beta1 > 0, beta2 > 0, beta3 >= 0 (Assumptions A.2, A.3).")
        if len(self.eta) != 3 or min(self.eta) < 0 or len(self.rho0) != 3 or min(self.rho0) < 0:
            raise ValueError("VSCGains.eta and rho0 must be three numbers >= 0.")

    @classmethod
    def paper(cls) -> VSCGains:
        """The adaptive controller of Section 4."""
        return cls()

    @classmethod
    def paper_fixed(cls) -> VSCGains:
        """The fixed-gain controller of Section 4 (Lemma 1): ``rho_d = (3.5, 3.5, 20)`` held."""
        return cls(rho0=(3.5, 3.5, 20.0), adapt=False)


def modulation(x_norm, inner: float, outer: float):
    """Continuous dead zone ``m(|x|)``: 0 up to ``inner``, 1 from ``outer``, linear between
    (a float or, elementwise, an array)."""
    m = np.clip((np.asarray(x_norm, dtype=float) - inner) / (outer - inner), 0.0, 1.0)
    return float(m) if np.ndim(m) == 0 else m


class VariableStructureController(Controller):
    """The control law (11) with ``rho_hat`` adapted by (14)-(16) or held (Lemma 1).

    ``rho_hat`` is integrated with the control period (explicit Euler), after the torque of
    the current period has been computed with the current estimate; one per arm of a batch.
    Signals: ``s1``, ``rho_hat``, ``lambda_c``, ``modulation``, ``x_norm``.
    """

    name = "vsc"

    def __init__(self, context: ControlContext, gains: VSCGains):
        super().__init__(context, gains)
        m = self.model
        self.K_d = as_matrix(gains.K_d, m.n, "K_d")
        self.Lam = as_matrix(gains.Lambda, m.k, "Lambda")
        self.K_lambda = as_matrix(gains.K_lambda, m.m, "K_lambda")
        self.eta = np.asarray(gains.eta, dtype=float)
        self.dt_eta = self.dt * self.eta  # (14)-(16)'s Euler step, dt eta_i

    def initial_state(self) -> dict[str, np.ndarray]:
        return {"rho_hat": np.asarray(self.gains.rho0, dtype=float)}

    @property
    def rho_hat(self) -> np.ndarray:
        """The current estimate, ``(3,)`` or ``(N, 3)``."""
        return self.initial_state()["rho_hat"] if self.state is None else self.state["rho_hat"]

    def control(self, o: Observation) -> np.ndarray:
        g, m = self.gains, self.model
        k = m.k
        J, L = m.constraint_matrices(o.q)
        qd1 = o.qd[..., :k]
        e, ed = o.q[..., :k] - o.q1d, qd1 - o.qd1d
        e_Lam = e @ self.Lam.T
        s1, qd_r, qdd_r = ed + e_Lam, o.qd1d - e_Lam, o.qdd1d - ed @ self.Lam.T
        # |s1|, |q_r'|, |q_r''|, |q1'| and |x|^2 = |e|^2 + |e'|^2, the squares summed in one pass
        v = np.array((s1, qd_r, qdd_r, qd1, e, ed))
        squares = (v * v).sum(-1)
        n_s, n_qdr, n_qddr, n_qd1 = np.sqrt(squares[:4])
        factors = np.empty(n_s.shape + (3,))
        factors[..., 0], factors[..., 1], factors[..., 2] = n_qddr, (1.0 + g.beta3) * n_qd1 * n_qdr, 1.0
        rho = self.state["rho_hat"]
        gain = (rho * factors).sum(-1)
        lam_c = self.force_command(o, self.K_lambda)
        boundary = n_s + g.delta
        L_s1, L_sat = mv(L, np.array((s1, s1 / boundary[..., None])))  # L s1 and L s1/(|s1|+delta)
        u = -L_s1 @ self.K_d.T - (g.beta2 / g.beta1) * gain[..., None] * L_sat - mtv(J, lam_c)

        x_norm = np.sqrt(squares[4] + squares[5])
        ramp = (x_norm - g.modulation_inner) / (g.modulation_outer - g.modulation_inner)
        mod = np.minimum(np.maximum(ramp, 0.0), 1.0)
        self.signals = {"s1": s1, "rho_hat": rho.copy(), "lambda_c": lam_c, "modulation": mod, "x_norm": x_norm}
        if g.adapt:  # m = 0 in the dead zone: the update adds exactly 0 there
            w = g.beta2 * mod * n_s * n_s / boundary
            self.state["rho_hat"] = rho + self.dt_eta * w[..., None] * factors
        return u


def adaptive_vsc(context: ControlContext, gains: VSCGains | None = None) -> VariableStructureController:
    """The paper's adaptive controller (Theorem 1), paper gains by default."""
    c = VariableStructureController(context, gains or VSCGains.paper())
    c.name = "adaptive_vsc"
    return c


def fixed_vsc(context: ControlContext, gains: VSCGains | None = None) -> VariableStructureController:
    """The fixed-gain controller of Lemma 1 (``rho_hat = rho_d`` held), paper gains by default."""
    gains = gains or VSCGains.paper_fixed()
    if gains.adapt:
        raise ValueError("fixed_vsc holds rho_hat: pass gains with adapt=False (see VSCGains.paper_fixed()).")
    c = VariableStructureController(context, gains)
    c.name = "fixed_vsc"
    return c
