"""A controller of your own (docs/your-controller.md): copy this file, change ``__call__``, then
``crobot-eval --check my_controller.py:my_pd`` and ``crobot-eval -c my_controller.py:my_pd``."""

import numpy as np

from crobot_gym.policy import ControlContext, split_observation


class MyPD:
    """PD on the free joint (through L), nominal gravity, and the force reference (through J^T)."""

    batched = True  # it takes a batch (N, 9) -> (N, 2) as well as one arm (9,) -> (2,)

    def __init__(self, context: ControlContext, kp: float = 100.0, kd: float = 20.0):
        self.model, self.kp, self.kd = context.nominal, kp, kd  # the nominal model, never the plant

    def reset(self) -> None:  # called before each episode; this controller keeps no state
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        m = self.model
        o = split_observation(obs, m.n, m.m)  # q, qd, lam, q1d, qd1d, qdd1d, lam_d
        e, ed = o.q[..., : m.k] - o.q1d, o.qd[..., : m.k] - o.qd1d  # free-joint errors
        J, L = m.constraint_matrices(o.q)  # (..., m, n) and (..., n, k)
        v = -self.kp * e - self.kd * ed  # the free joint's effort
        return (L @ v[..., None])[..., 0] + m.arm.gravity_vector(o.q) - (o.lam_d[..., None, :] @ J)[..., 0, :]


def my_pd(context: ControlContext) -> MyPD:
    """PD + gravity + force feed-forward: the template of docs/your-controller.md."""
    return MyPD(context)
