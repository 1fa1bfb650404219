"""Model-based baselines on the nominal reduced-order model.

``computed_torque``: the modified computed-torque controller for constrained robots
(McClamroch & Wang 1988),

    u = D L (q1d'' - K_v e' - K_p e) + B1 q1' + G - J^T lambda_c,   K_v = 2 Lambda, K_p = Lambda^2

with the same ``lambda_c`` (13) as the paper's law, so the comparison is fair. With an exact
nominal model the motion error obeys ``e'' + K_v e' + K_p e = 0`` (a double pole at ``-Lambda``)
and lambda follows lambda_c exactly.

``pd_gravity``: the same PD on the sliding variable as the VSC law (``-K_d L s1``) with
gravity compensation and the force term, but no inertia, no Coriolis, no robust term: what the
paper's robust and adaptive terms add is measured against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.base import Controller, as_matrix, mtv, mv
from crobot_gym.policy import ControlContext, Observation


@dataclass(frozen=True)
class ComputedTorqueGains:
    """Attributes:
    Lambda: ``k x k`` (or scalar) [1/s]; ``K_v = 2 Lambda``, ``K_p = Lambda^2`` (paper's 4).
    K_lambda: force feedback gain (paper's 0.8).
    """

    Lambda: float | tuple = 4.0
    K_lambda: float | tuple = 0.8

    @classmethod
    def paper(cls) -> ComputedTorqueGains:
        return cls()


class ComputedTorque(Controller):
    """Signals: ``s1``, ``lambda_c``, ``qdd_cmd``."""

    name = "computed_torque"

    def __init__(self, context: ControlContext, gains: ComputedTorqueGains | None = None):
        super().__init__(context, gains or ComputedTorqueGains.paper())
        m = self.model
        self.Lam = as_matrix(self.gains.Lambda, m.k, "Lambda")
        self.K_v, self.K_p = 2.0 * self.Lam, self.Lam @ self.Lam
        self.K_lambda = as_matrix(self.gains.K_lambda, m.m, "K_lambda")

    def control(self, o: Observation) -> np.ndarray:
        k = self.model.k
        t = self.model.terms_at(o.q, o.qd)
        e, ed = o.q[..., :k] - o.q1d, o.qd[..., :k] - o.qd1d
        qdd_cmd = o.qdd1d - ed @ self.K_v.T - e @ self.K_p.T
        lam_c = self.force_command(o, self.K_lambda)
        u = mv(t.D @ t.L, qdd_cmd) + mv(t.B1, o.qd[..., :k]) + t.G - mtv(t.J, lam_c)
        self.signals = {"s1": ed + e @ self.Lam.T, "lambda_c": lam_c, "qdd_cmd": qdd_cmd}
        return u


@dataclass(frozen=True)
class PDGravityGains:
    """Attributes: K_d [N m s/rad], Lambda [1/s], K_lambda: as in :class:`~baselines.vsc.VSCGains`."""

    K_d: float | tuple = 5.0
    Lambda: float | tuple = 4.0
    K_lambda: float | tuple = 0.8

    @classmethod
    def paper(cls) -> PDGravityGains:
        return cls()


class PDGravity(Controller):
    """``u = -K_d L s1 + G_nominal - J^T lambda_c``. Signals: ``s1``, ``lambda_c``."""

    name = "pd_gravity"

    def __init__(self, context: ControlContext, gains: PDGravityGains | None = None):
        super().__init__(context, gains or PDGravityGains.paper())
        m = self.model
        self.K_d = as_matrix(self.gains.K_d, m.n, "K_d")
        self.Lam = as_matrix(self.gains.Lambda, m.k, "Lambda")
        self.K_lambda = as_matrix(self.gains.K_lambda, m.m, "K_lambda")

    def control(self, o: Observation) -> np.ndarray:
        m = self.model
        k = m.k
        J, L = m.constraint_matrices(o.q)
        s1 = (o.qd[..., :k] - o.qd1d) + (o.q[..., :k] - o.q1d) @ self.Lam.T
        lam_c = self.force_command(o, self.K_lambda)
        G = m.arm.gravity_vector(o.q)
        self.signals = {"s1": s1, "lambda_c": lam_c}
        return -mv(L, s1) @ self.K_d.T + G - mtv(J, lam_c)


def computed_torque(context: ControlContext, gains: ComputedTorqueGains | None = None) -> ComputedTorque:
    """McClamroch & Wang's modified computed torque on the nominal model, K_v = 2 Lambda, K_p = Lambda^2."""
    return ComputedTorque(context, gains)


def pd_gravity(context: ControlContext, gains: PDGravityGains | None = None) -> PDGravity:
    """PD on the sliding variable s1 with gravity compensation only, and the same force term."""
    return PDGravity(context, gains)
