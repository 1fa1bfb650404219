"""Exact analytic backend: the constrained motion integrated on the manifold.

The state is the free coordinate ``(q1, q1')``; ``q2 = sigma(q1)`` and ``q2' = L q1'`` follow,
so the end-effector never drifts off the surface (``psi(q) = 0`` to rounding). The torque is held
over the control period and integrated with ``n_substeps`` classical RK4 steps; lambda, which is
algebraic in the state and the torque, is evaluated at the end of the period: that is the force
sensor's reading (docs/reproducing-the-paper.md, "Every interpretation": sampled data).
"""

from __future__ import annotations

import numpy as np

from crobot_gym.model.constrained import ConstrainedModel
from crobot_gym.model.params import check_start
from crobot_gym.model.integrator import PeriodEnd
from crobot_gym.model.planar import PlanarConstrainedModel


#: Most RK4 substeps per control period (two are accurate to 1e-9 of the metrics already).
MAX_SUBSTEPS = 100

_EXTRA = {"penetration": 0.0, "in_contact": True}


def check_substeps(n_substeps) -> None:
    """``n_substeps`` an integer from 1 to :data:`MAX_SUBSTEPS`, or the ``ValueError`` that says so."""
    if not (isinstance(n_substeps, int) and not isinstance(n_substeps, bool) and 1 <= n_substeps <= MAX_SUBSTEPS):
        raise ValueError(f"n_substeps must be an integer from 1 to {MAX_SUBSTEPS}, got {n_substeps!r}.")


class _Exact:
    """What the analytic backends share: the plant, the control period and its RK4 substeps, and
    the exact constraint's contact signals.

    Args:
        model: the plant.
        control_period: torque hold time [s].
        n_substeps: RK4 steps per control period.
    """

    name = "analytic"

    def __init__(self, model, control_period: float, n_substeps: int = 2):
        check_substeps(n_substeps)
        self.model = model
        self.dt = float(control_period)
        self.n_substeps = n_substeps
        self._k = 0

    def extra_info(self) -> dict:
        """The exact constraint never penetrates nor lifts off (a shared dict: read, do not change)."""
        return _EXTRA

    def close(self) -> None:
        pass


class AnalyticBackend(_Exact):
    """Integrates a :class:`ConstrainedModel` (the plant) over control periods (the arguments are
    :class:`_Exact`'s)."""

    def __init__(self, model: ConstrainedModel, control_period: float, n_substeps: int = 2):
        super().__init__(model, control_period, n_substeps)
        self.q1 = 0.0
        self.qd1 = 0.0
        self.t = 0.0
        self._terms = None  # reduced_terms at (q1, qd1), from the last step

    def reset(self, q1: float, qd1: float) -> None:
        """Put the arm at ``q1`` [rad] with velocity ``qd1`` [rad/s] on the surface."""
        check_start(q1, self.model.sigma)
        self.q1, self.qd1 = float(q1), float(qd1)
        self.t = 0.0
        self._k = 0
        self._terms = None

    def step(self, u1: float, u2: float, torque_fn=None) -> float:
        """Advance one control period under the held torque; return lambda at its end [N/m].

        ``torque_fn(t, (q1, q2), (qd1, qd2)) -> (tau1, tau2)``, if given, adds a state-dependent
        torque (friction, disturbances) evaluated at every RK4 stage.
        """
        q, v, lam, self._terms = self.model.integrate(self.q1, self.qd1, u1, u2, self.dt, self.n_substeps,
                                           torque_fn, self.t, self._terms)  # fmt: skip
        self.q1, self.qd1 = float(q), float(v)
        self._k += 1
        self.t = self._k * self.dt
        return float(lam)

    def get_state(self):
        return self.q1, self.qd1, self._k

    def set_state(self, state) -> None:
        self.q1, self.qd1, self._k = state
        self.t = self._k * self.dt
        self._terms = None

    def joint_state(self) -> tuple[float, float, float, float]:
        """``(q1, q2, q1', q2')`` [rad, rad/s]."""
        q2, qd2 = self.model.dependent_state(self.q1, self.qd1)
        return self.q1, float(q2), self.qd1, float(qd2)

    @property
    def q(self) -> tuple[float, float]:
        """Joint angles ``(q1, q2)`` [rad]."""
        return self.q1, float(self.model.sigma(self.q1))

    @property
    def qd(self) -> tuple[float, float]:
        """Joint velocities [rad/s]."""
        return self.qd1, float(self.model.dependent_state(self.q1, self.qd1)[1])


#: The arm indices of a one-arm batch (read only): what the n-joint backend and the single env
#: pass to the model and the perturbations, as the batched env passes its live arms.
ONE_ARM = np.arange(1)
ONE_ARM.flags.writeable = False


class PlanarBackend(_Exact):
    """Integrates a :class:`~crobot_gym.model.planar.PlanarConstrainedModel` (an arm of ``n``
    joints) over control periods: :class:`AnalyticBackend` for ``n`` joints (the arguments are
    :class:`_Exact`'s). The state is the free joints' ``(q1, q1')``, one row of the batched env's
    arrays, advanced by the same call (the model's ``advance``, which the batched env makes), so the
    single env and the batched one give the same bits."""

    def __init__(self, model: PlanarConstrainedModel, control_period: float, n_substeps: int = 2):
        super().__init__(model, control_period, n_substeps)
        self.q1, self.qd1 = np.zeros((1, model.k)), np.zeros((1, model.k))
        self._end: PeriodEnd | None = None  # the last period's end, which joint_state and residual read

    def reset(self, q1, qd1=0.0) -> None:
        """Put the arm at the free joints' ``q1`` [rad] ``(k,)`` with velocities ``qd1`` [rad/s] on the surface."""
        check_start(q1, self.model.sigma)
        self.q1 = np.array(q1, dtype=float).reshape(1, self.model.k)
        self.qd1 = np.broadcast_to(np.asarray(qd1, dtype=float), (1, self.model.k)).copy()
        self._k = 0
        self._end = None

    def step(self, u, torque_fn=None) -> float:
        """Advance one control period under the held torques ``u`` ``(n,)``; return lambda at its end.
        ``torque_fn``: the perturbations' plant torques on :data:`ONE_ARM` (their ``torque_fn(idx)``)."""
        end, _ = self.model.advance(self.q1, self.qd1, u[None], self.dt, self.n_substeps, torque_fn,
                                    np.array([self._k * self.dt]))  # the batched env's period call (nothing carried)
        self._end = end
        self.q1, self.qd1 = end.q1, end.qd1
        self._k += 1
        return float(end.lam[0])

    def get_state(self):
        return self.q1, self.qd1, self._k

    def set_state(self, state) -> None:
        self.q1, self.qd1, self._k = state
        self._end = None

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, q')`` of every joint, ``(n,)`` each [rad, rad/s]."""
        if self._end is not None:
            return self._end.q[0], self._end.qd[0]
        q, qd = self.model.dependent_state(self.q1, self.qd1)
        return q[0], qd[0]

    def residual_and_force_scale(self) -> tuple[float, float]:
        """``(psi, |grad phi|)`` at the arm's ``q`` (the plant's ``residual_and_force_scale``)."""
        if self._end is not None:
            return float(self._end.psi[0]), float(self._end.scale[0])
        psi, scale = self.model.residual_and_force_scale(self.joint_state()[0])
        return float(psi), float(scale)
