"""Constraint surfaces in the arm's workspace.

A surface is a smooth curve ``phi(x, y) = 0`` in the plane of the arm (``p = (x, y)`` the
end-effector position, metres). The joint-space constraint of the paper is ``psi(q) = phi(p(q))``;
its Jacobian ``J = grad(phi)^T dp/dq`` and all of the reduced-order model follow generically in
:class:`~crobot_gym.model.constrained.ConstrainedModel` from four things a surface provides:
``phi``, its gradient, its Hessian, and the explicit solution ``q2 = sigma(q1)`` of (4), which
depends on the arm's geometry. Like the arm, every method works on floats or arrays.

The force the surface exerts on the end-effector is ``lambda grad(phi)``: for ``lambda > 0`` it
points along ``grad(phi)``, i.e. out of the circle for :class:`Circle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.model import _scalar as xp
from crobot_gym.model.params import ArmParams


def wrap_angle(x):
    """Wrap angles [rad] to ``[-pi, pi)``."""
    return (x + np.pi) % (2 * np.pi) - np.pi


def _acos_or_nan(c):
    """``arccos`` that gives NaN (out of reach) outside [-1, 1] without a warning."""
    if isinstance(c, float):  # one arm: math is several times faster than a NumPy scalar op
        return math.acos(c) if -1.0 <= c <= 1.0 else math.nan
    with np.errstate(invalid="ignore"):
        return np.arccos(c)


@dataclass(frozen=True)
class Circle:
    """A circle of radius ``radius`` [m] centred at ``centre`` [m]: ``phi = |p - c|^2 - r^2`` [m^2].

    With the centre on joint 1 (the default) this is the paper's constraint (28),
    ``psi(q) = l1^2 + l2^2 + 2 l1 l2 cos q2 - r^2``, and ``sigma(q1)`` is the constant (29).

    Attributes:
        radius: circle radius r [m].
        centre: circle centre (x, y) [m] in the model frame (joint 1 at the origin).
        elbow: which of the two arm configurations reaching a point of the circle is used:
            ``+1`` for ``q2 > 0`` relative to the centre direction (the paper's
            ``q2* = 80 deg``), ``-1`` for the mirror one.
    """

    radius: float
    centre: tuple[float, float] = field(default=(0.0, 0.0))
    elbow: int = 1

    m = 1  #: number of scalar constraints

    def __post_init__(self) -> None:
        r = self.radius
        if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ValueError(f"Circle.radius must be a positive finite number [m], got {r!r}.")
        c = tuple(float(v) for v in self.centre)
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"Circle.centre must be two finite numbers [m], got {self.centre!r}.")
        object.__setattr__(self, "centre", c)
        if self.elbow not in (1, -1):
            raise ValueError(f"Circle.elbow must be +1 or -1, got {self.elbow!r}.")

    @classmethod
    def through_elbow_angle(cls, arm: ArmParams, q2: float) -> Circle:
        """The circle centred on joint 1 on which the elbow angle is ``q2`` [rad] (from (28))."""
        r2 = arm.l1**2 + arm.l2**2 + 2 * arm.l1 * arm.l2 * math.cos(q2)
        return cls(radius=math.sqrt(r2), elbow=1 if math.sin(q2) >= 0 else -1)

    @classmethod
    def paper(cls, arm: ArmParams | None = None) -> Circle:
        """The paper's circle: centred on joint 1, through ``q2* = 80 deg`` (``r^2 = 1.9178 m^2``)."""
        return cls.through_elbow_angle(arm or ArmParams.paper(), math.radians(80.0))

    # --------------------------------------------------------------- geometry
    def phi(self, x, y):
        """Constraint value [m^2]."""
        dx, dy = x - self.centre[0], y - self.centre[1]
        return dx * dx + dy * dy - self.radius**2

    def grad(self, x, y):
        """``(d phi/dx, d phi/dy)`` [m]; points out of the circle."""
        return 2.0 * (x - self.centre[0]), 2.0 * (y - self.centre[1])

    def hess_times(self, x, y, vx, vy):
        """Hessian of ``phi`` times the vector ``(vx, vy)``."""
        return 2.0 * vx, 2.0 * vy

    def sigma(self, arm: ArmParams, q1):
        """``q2 = sigma(q1)`` [rad]; NaN where the circle is out of reach.

        The elbow lies at ``e(q1)``; the end-effector, on the circle of radius ``l2`` about it,
        meets this circle where ``(e - c) . u(q1 + q2) = k``, ``k = (r^2 - |e-c|^2 - l2^2) / (2 l2)``.
        """
        if self.centre == (0.0, 0.0):  # the paper's case: the elbow is at distance l1, q2 is constant
            c = (self.radius**2 - arm.l1**2 - arm.l2**2) / (2.0 * arm.l2 * arm.l1)
            rel = self.elbow * _acos_or_nan(c)
            return rel if isinstance(q1, float) else np.full(np.shape(q1), rel)
        dx = arm.l1 * xp.cos(q1) - self.centre[0]
        dy = arm.l1 * xp.sin(q1) - self.centre[1]
        dist2 = dx * dx + dy * dy
        cos_rel = (self.radius**2 - dist2 - arm.l2**2) / (2.0 * arm.l2 * xp.sqrt(dist2))
        rel = _acos_or_nan(cos_rel)
        return wrap_angle(xp.arctan2(dy, dx) - q1) + self.elbow * rel

    def check_reachable(self, arm: ArmParams) -> None:
        """Raise ``ValueError`` if the arm cannot hold its end-effector on this circle."""
        lo, hi = abs(arm.l1 - arm.l2), arm.l1 + arm.l2
        if self.centre == (0.0, 0.0) and not (lo < self.radius < hi):
            raise ValueError(
                f"Circle radius {self.radius:.4g} m is out of the arm's reach: a circle centred "
                f"on joint 1 needs |l1 - l2| < r < l1 + l2, i.e. {lo:.4g} < r < {hi:.4g} m (at "
                "the limits the constraint Jacobian is singular). Change Circle.radius or the "
                "link lengths."
            )
        q1 = np.linspace(-np.pi, np.pi, 721)
        if not np.any(np.isfinite(self.sigma(arm, q1))):
            raise ValueError(
                f"No configuration of the arm (l1={arm.l1}, l2={arm.l2}) puts the end-effector "
                f"on the circle r={self.radius}, centre={self.centre}; move the circle within reach."
            )
