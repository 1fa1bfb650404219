"""A regressor-based adaptive controller on the reduced-order model (Slotine & Li, constrained form).

The comparison the paper's headline claim asks for: its law adapts 3 gains with no regressor;
this one adapts the arm's 7 base parameters ``theta`` through the regressor ``Y`` of (27):

    q_r'  = L q_r1',  q_r'' = L q_r1'' + L' q_r1'   (q_r1' = q1d' - Lambda e_m, q_r1'' = q1d'' - Lambda e_m')
    u     = Y(q, q', q_r', q_r'') theta_hat - K_d L s1 - J^T lambda_c
    theta_hat' = -Gamma Y^T L s1

With ``V = 1/2 s1^T A s1 + 1/2 theta~^T Gamma^-1 theta~`` and Property 4 this gives
``V' = -s1^T L^T K_d L s1``: asymptotic tracking when the model structure is right.
``theta_hat`` starts at the *nominal* model's parameters and is integrated with the control
period (explicit Euler). The regressor is the model's own (``TwoLinkArm.regressor``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.base import Controller, as_matrix, mtv, mv
from crobot_gym.policy import ControlContext, Observation


@dataclass(frozen=True)
class RegressorGains:
    """Attributes:
    K_d: ``n x n`` (or scalar) [N m s/rad] (the paper's 5).
    Lambda: [1/s] (the paper's 4).
    K_lambda: force feedback gain (the paper's 0.8).
    Gamma: adaptation gains, one per base parameter (a number means the same for all 7).
    """

    K_d: float | tuple = 5.0
    Lambda: float | tuple = 4.0
    K_lambda: float | tuple = 0.8
    Gamma: float | tuple = 10.0

    @classmethod
    def paper(cls) -> RegressorGains:
        return cls()


class RegressorAdaptive(Controller):
    """Signals: ``s1``, ``lambda_c``, ``theta_hat``."""

    name = "regressor_adaptive"

    def __init__(self, context: ControlContext, gains: RegressorGains | None = None):
        super().__init__(context, gains or RegressorGains.paper())
        m = self.model
        g = self.gains
        self.K_d = as_matrix(g.K_d, m.n, "K_d")
        self.Lam = as_matrix(g.Lambda, m.k, "Lambda")
        self.K_lambda = as_matrix(g.K_lambda, m.m, "K_lambda")
        self.theta0 = m.arm.theta()
        self.Gamma = np.broadcast_to(np.asarray(g.Gamma, dtype=float), self.theta0.shape).copy()
        self.dt_Gamma = self.dt * self.Gamma  # the Euler step of theta_hat'

    @property
    def n_adapted(self) -> int:
        return len(self.theta0)

    def initial_state(self) -> dict[str, np.ndarray]:
        return {"theta_hat": self.theta0}

    @property
    def theta_hat(self) -> np.ndarray:
        """The current estimate, ``(7,)`` or ``(N, 7)``."""
        return self.theta0.copy() if self.state is None else self.state["theta_hat"]

    def control(self, o: Observation) -> np.ndarray:
        m = self.model
        k = m.k
        t = m.terms_at(o.q, o.qd)
        L, L_dot = t.L, t.L_dot
        e, ed = o.q[..., :k] - o.q1d, o.qd[..., :k] - o.qd1d
        e_Lam = e @ self.Lam.T
        s1, qd_r1, qdd_r1 = ed + e_Lam, o.qd1d - e_Lam, o.qdd1d - ed @ self.Lam.T
        Ls1, L_qd_r1, L_qdd_r1 = mv(L, np.array((s1, qd_r1, qdd_r1)))  # L s1, L q_r1', L q_r1''
        Y = m.arm.regressor(o.q, o.qd, L_qd_r1, L_qdd_r1 + mv(L_dot, qd_r1))
        lam_c = self.force_command(o, self.K_lambda)
        theta = self.state["theta_hat"]
        u = mv(Y, theta) - Ls1 @ self.K_d.T - mtv(t.J, lam_c)
        self.signals = {"s1": s1, "lambda_c": lam_c, "theta_hat": theta.copy()}
        self.state["theta_hat"] = theta - self.dt_Gamma * mtv(Y, Ls1)
        return u


def regressor_adaptive(context: ControlContext, gains: RegressorGains | None = None) -> RegressorAdaptive:
    """A Slotine-Li adaptive law with the arm's regressor, adapting 7 parameters."""
    return RegressorAdaptive(context, gains)
