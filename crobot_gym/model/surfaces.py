"""Constraint surfaces in the arm's workspace.

A surface is a smooth curve ``phi(x, y) = 0`` in the plane of the arm (``p = (x, y)`` the
end-effector position, metres). The joint-space constraint of the paper is ``psi(q) = phi(p(q))``;
its Jacobian ``J = grad(phi)^T dp/dq`` and all of the reduced-order model follow generically in
:class:`~crobot_gym.model.constrained.ConstrainedModel` from four things a surface provides:
``phi``, its gradient, its Hessian, and the solution ``q2 = sigma(q1)`` of (4), which depends on
the arm's geometry. Like the arm, every method works on floats or arrays.

The force the surface exerts on the end-effector is ``lambda grad(phi)``. Every surface here
orients ``grad(phi)`` towards the side the arm is on (out of a circle or an ellipse, away from a
wall's material), so ``lambda > 0`` means the arm presses on the surface.

Surfaces: :class:`Circle` (the paper's, centred anywhere), :class:`Wall` (a straight line, any
normal and offset), :class:`Ellipse`, and :class:`UserSurface` (given by its functions). Circle and
wall have an explicit ``sigma``; the ellipse and a user surface without one use
:meth:`Surface.solve_sigma`, a bracketed Newton solve on the circle the end-effector can reach
about the elbow.

**The branch** (``elbow``). For a given ``q1`` the end-effector can reach a point of the curve
in two ways (the circle of radius ``l2`` about the elbow crosses the curve twice). With
``g(beta) = phi(elbow + l2 (cos beta, sin beta))`` and ``beta = q1 + q2`` the direction of link 2,
``elbow = +1`` takes the crossing where ``g`` decreases with ``beta`` and ``-1`` the one where it
increases. For the paper's circle centred on joint 1 this is ``q2 > 0`` (``q2* = 80 deg``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from crobot_gym.model import _scalar as xp
from crobot_gym.model._jit import compiled_as, jitable, kernel
from crobot_gym.model.params import ArmParams


@jitable
def wrap_angle(x):
    """Wrap angles [rad] to ``[-pi, pi)``."""
    return (x + np.pi) % (2 * np.pi) - np.pi


@functools.lru_cache(maxsize=4)
def _sigma_grid(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``n + 1`` directions of :meth:`Surface.solve_last_link_angle`'s grid and their cosines
    and sines (read-only: made once, not at every call)."""
    beta = np.linspace(-np.pi, np.pi, n + 1)
    out = beta, np.cos(beta), np.sin(beta)
    for a in out:
        a.flags.writeable = False
    return out


def _pick(cond, a, b):
    """``np.where(cond, a, b)``, or for one ``bool`` (floats) the value it picks."""
    return (a if cond else b) if isinstance(cond, (bool, np.bool_)) else np.where(cond, a, b)


def _ratio(a, b):
    """``a / b`` where ``b != 0``, else 0 (``np.where(b != 0, a / b, 0.0)``, floats or arrays)."""
    if isinstance(b, float):
        return a / b if b != 0 else 0.0
    return np.where(b != 0, a / b, 0.0)


def _sign(x):
    """``np.sign``: -1, 0 or 1, NaN for NaN (a float for a float)."""
    if isinstance(x, float):
        return x if math.isnan(x) else 1.0 if x > 0 else -1.0 if x < 0 else 0.0
    return np.sign(x)


def _check_elbow(owner: str, elbow) -> None:
    if elbow not in (1, -1) or isinstance(elbow, bool):
        raise ValueError(f"{owner}.elbow must be +1 or -1 (which of the two arm configurations), got {elbow!r}.")


def _finite_pair(owner: str, name: str, value) -> tuple[float, float]:
    try:
        c = tuple(float(v) for v in value)
    except TypeError:
        c = ()
    if len(c) != 2 or not all(math.isfinite(v) for v in c):
        raise ValueError(f"{owner}.{name} must be two finite numbers [m], got {value!r}.")
    return c


#: Grid of link-2 directions on which :meth:`Surface.solve_sigma` brackets the crossing.
SIGMA_GRID = 96
#: Newton steps after the bracket (quadratic convergence: machine precision from a 4 deg bracket).
SIGMA_NEWTON_STEPS = 8


class Surface:
    """What a constraint surface provides (the base of every surface here).

    Subclasses give ``phi``, ``grad`` and ``hess_times``; ``sigma`` defaults to the numeric
    :meth:`solve_sigma`, and :meth:`check_reachable` to a scan of ``q1``. A surface is a frozen
    dataclass: equal surfaces compare equal, and scenarios holding them can be compared.
    """

    m = 1  #: number of scalar constraints
    elbow: int = 1
    force_unit = "N/m"  #: the unit of lambda: newtons per unit of |grad phi| (phi in m^2 here)

    def phi(self, x, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def grad(self, x, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def hess_times(self, x, y, vx, vy):  # pragma: no cover - abstract
        raise NotImplementedError

    def sigma(self, arm: ArmParams, q1):
        """``q2 = sigma(q1)`` [rad]; NaN where the surface is out of reach."""
        return self.solve_sigma(arm, q1)

    def solve_sigma(self, arm: ArmParams, q1):
        """``sigma`` by a numeric solve: :meth:`solve_last_link_angle` from the elbow."""
        scalar = isinstance(q1, float)
        q1a = np.asarray(q1, dtype=float)
        beta = self.solve_last_link_angle(arm.l1 * np.cos(q1a), arm.l1 * np.sin(q1a), arm.l2)
        q2 = wrap_angle(beta - q1a)
        return float(q2) if scalar else q2

    def last_link_angle(self, ex, ey, length):
        """The absolute angle ``beta`` [rad] of a last link of ``length`` [m] starting at
        ``(ex, ey)`` whose tip is on the surface, on the branch ``elbow`` (NaN out of reach): what
        an arm of any number of links needs (:mod:`crobot_gym.model.planar`). Numeric by default
        (:meth:`solve_last_link_angle`)."""
        return self.solve_last_link_angle(ex, ey, length)

    def solve_last_link_angle(self, ex, ey, length):
        """:meth:`last_link_angle` by a numeric solve: the crossing of
        ``g(beta) = phi(e + length u(beta))`` of the branch's sign is bracketed on a grid of
        :data:`SIGMA_GRID` directions, then refined by :data:`SIGMA_NEWTON_STEPS` safeguarded
        Newton steps. Where the branch crosses the curve more than once (a non-convex curve), the
        first crossing from ``beta = -pi`` is taken."""
        ex, ey = np.asarray(ex, dtype=float), np.asarray(ey, dtype=float)
        l2 = float(length)
        beta, cos_beta, sin_beta = _sigma_grid(SIGMA_GRID)
        g = np.asarray(self.phi(ex[..., None] + l2 * cos_beta, ey[..., None] + l2 * sin_beta), dtype=float)
        g = np.broadcast_to(g, ex.shape + beta.shape)
        if self.elbow == 1:
            cross = (g[..., :-1] > 0) & (g[..., 1:] <= 0)
        else:
            cross = (g[..., :-1] < 0) & (g[..., 1:] >= 0)
        if ex.ndim == 0:  # one point (the single env): the first crossing by index, and the steps below
            first = cross.nonzero()[0]  # on Python floats: an array's bits, about 10x faster than on NumPy scalars
            if first.size == 0:
                return math.nan
            j, found = int(first[0]), True
            ex, ey, lo, hi, glo, ghi = float(ex), float(ey), float(beta[j]), float(beta[j + 1]), float(g[j]), float(g[j + 1])
        else:
            found = cross.any(-1)
            j = np.argmax(cross, axis=-1)
            lo, hi = beta[j], beta[j + 1]
            glo = np.take_along_axis(g, j[..., None], -1)[..., 0]
            ghi = np.take_along_axis(g, (j + 1)[..., None], -1)[..., 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            b = _pick(glo != ghi, lo + _ratio((hi - lo) * glo, glo - ghi), 0.5 * (lo + hi))
            for _ in range(SIGMA_NEWTON_STEPS):
                cb, sb = xp.cos(b), xp.sin(b)
                px, py = ex + l2 * cb, ey + l2 * sb
                val = self.phi(px, py)
                gx, gy = self.grad(px, py)
                slope = l2 * (gy * cb - gx * sb)
                nb = b - _ratio(val, slope)
                # keep the bracket: a Newton step out of it falls back to bisection
                b = _pick((nb >= lo) & (nb <= hi), nb, 0.5 * (lo + hi))
                side = _sign(self.phi(ex + l2 * xp.cos(b), ey + l2 * xp.sin(b))) == _sign(glo)
                lo, hi = _pick(side, b, lo), _pick(side, hi, b)
        return b if isinstance(b, float) else np.where(found, b, np.nan)

    def check_reachable(self, arm: ArmParams) -> None:
        """Raise ``ValueError`` if no configuration puts the end-effector on the surface."""
        q1 = np.linspace(-np.pi, np.pi, 721)
        if not np.any(np.isfinite(self.sigma(arm, q1))):
            raise ValueError(
                f"No configuration of the arm (l1={arm.l1}, l2={arm.l2}) puts the end-effector on {self!r}; "
                "move the surface within reach."
            )

    def reachable_range(self, arm: ArmParams, points: int = 3601) -> tuple[float, float] | None:
        """The widest interval of ``q1`` [rad] in ``[-pi, pi]`` where ``sigma`` exists (on a grid
        of ``points``), or None: what a reference for this surface must stay in."""
        q1 = np.linspace(-np.pi, np.pi, points)
        ok = np.isfinite(self.sigma(arm, q1))
        best, start = None, None
        for i, good in enumerate(np.append(ok, False)):
            if good and start is None:
                start = i
            elif not good and start is not None:
                if best is None or i - start > best[1] - best[0]:
                    best = (start, i)
                start = None
        return None if best is None else (float(q1[best[0]]), float(q1[best[1] - 1]))

    def distance(self, x, y):
        """Signed distance [m] from the surface, positive on the arm's side, negative inside the
        material (first order, ``phi / |grad phi|``, unless a surface knows it exactly)."""
        gx, gy = self.grad(x, y)
        return self.phi(x, y) / xp.sqrt(gx * gx + gy * gy)

    @property
    def focus(self) -> tuple[float, float]:
        """A point [m] to centre a picture of the surface on."""
        return getattr(self, "centre", (0.0, 0.0))

    @property
    def size(self) -> float:
        """How far [m] the surface extends from :attr:`focus` within a picture (0: unbounded)."""
        return 0.0

    def moved(self, delta: float) -> Surface:  # pragma: no cover - abstract
        """The surface moved ``delta`` [m] along its normal, away from the material (a circle's
        radius grows by ``delta``): what :class:`~crobot_gym.perturbations.RadiusError` does."""
        raise NotImplementedError(f"{type(self).__name__} cannot be moved; give it a moved(delta) method.")


@dataclass(frozen=True)
class Circle(Surface):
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

    def __post_init__(self) -> None:
        r = self.radius
        if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ValueError(f"Circle.radius must be a positive finite number [m], got {r!r}.")
        object.__setattr__(self, "centre", _finite_pair("Circle", "centre", self.centre))
        _check_elbow("Circle", self.elbow)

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
        return circle_phi(self.centre[0], self.centre[1], self.radius**2, x, y)

    def grad(self, x, y):
        """``(d phi/dx, d phi/dy)`` [m]; points out of the circle."""
        return circle_grad(self.centre[0], self.centre[1], x, y)

    def hess_times(self, x, y, vx, vy):
        """Hessian of ``phi`` times the vector ``(vx, vy)``."""
        return circle_hess_times(vx, vy)

    def sigma(self, arm: ArmParams, q1):
        """``q2 = sigma(q1)`` [rad]; NaN where the circle is out of reach.

        The elbow lies at ``e(q1)``; the end-effector, on the circle of radius ``l2`` about it,
        meets this circle where ``(e - c) . u(q1 + q2) = k``, ``k = (r^2 - |e-c|^2 - l2^2) / (2 l2)``.
        """
        if self.centre == (0.0, 0.0):  # the paper's case: the elbow is at distance l1, q2 is constant
            c = (self.radius**2 - arm.l1**2 - arm.l2**2) / (2.0 * arm.l2 * arm.l1)
            rel = self.elbow * xp.arccos_or_nan(c)
            return rel if isinstance(q1, float) else np.full(np.shape(q1), rel)
        return circle_sigma(self.sigma_constants(arm), q1)

    def sigma_constants(self, arm: ArmParams) -> tuple:
        """What :func:`circle_sigma` takes: ``(l1, l2, cx, cy, r^2, l2^2, elbow)``."""
        return (arm.l1, arm.l2, self.centre[0], self.centre[1], self.radius**2, arm.l2**2, float(self.elbow))

    def moved(self, delta: float) -> Circle:
        return Circle(self.radius + delta, self.centre, self.elbow)

    def last_link_angle(self, ex, ey, length):
        """Explicit: ``beta = atan2(e - c) + elbow acos((r^2 - |e - c|^2 - length^2) / (2 length |e - c|))``."""
        ex, ey = np.asarray(ex, dtype=float), np.asarray(ey, dtype=float)
        return circle_last_link_angle(self.centre[0], self.centre[1], self.radius**2, float(self.elbow), ex, ey, length)

    def distance(self, x, y):
        return xp.sqrt((x - self.centre[0]) ** 2 + (y - self.centre[1]) ** 2) - self.radius

    @property
    def size(self) -> float:
        return self.radius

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


@dataclass(frozen=True)
class Wall(Surface):
    """A straight wall: the line ``normal . p = offset``, ``phi = normal . p - offset`` [m].

    ``lambda`` is then the normal force itself [N] (``|grad phi| = 1``). The normal points away
    from the wall's material, to the side the arm is on.

    Attributes:
        normal: direction ``(nx, ny)``, normalised here (any non-zero length).
        offset: signed distance of the line from joint 1 along ``normal`` [m].
        elbow: the branch (module docstring).
    """

    normal: tuple[float, float] = (0.0, -1.0)
    offset: float = -1.2
    elbow: int = 1
    force_unit = "N"  #: ``|grad phi| = 1``: lambda is the normal force

    def __post_init__(self) -> None:
        nx, ny = _finite_pair("Wall", "normal", self.normal)
        length = math.hypot(nx, ny)
        if not length > 0:
            raise ValueError(f"Wall.normal must be a non-zero vector, got {self.normal!r}.")
        if abs(length - 1.0) > 1e-12:  # a unit normal is kept bit for bit (a saved wall loads equal)
            nx, ny = nx / length, ny / length
        object.__setattr__(self, "normal", (nx, ny))
        if isinstance(self.offset, bool) or not isinstance(self.offset, (int, float)) or not math.isfinite(self.offset):
            raise ValueError(f"Wall.offset must be a finite number [m], got {self.offset!r}.")
        object.__setattr__(self, "offset", float(self.offset))
        _check_elbow("Wall", self.elbow)

    @classmethod
    def table(cls, depth: float = 1.2) -> Wall:
        """A horizontal table ``depth`` [m] below joint 1 (gravity acts along +y of the model
        frame, so below is ``y = +depth``); the arm presses down on it."""
        return cls(normal=(0.0, -1.0), offset=-depth)

    def phi(self, x, y):
        """Signed distance from the line [m], positive on the arm's side."""
        return wall_phi(self.normal[0], self.normal[1], self.offset, x, y)

    def grad(self, x, y):
        nx, ny = self.normal
        if isinstance(x, float):
            return nx, ny  # what a kernel returns too
        z = np.zeros(np.shape(x))
        return z + nx, z + ny

    def hess_times(self, x, y, vx, vy):
        return wall_hess_times(vx, vy)

    def sigma(self, arm: ArmParams, q1):
        """``n . (e + l2 u(beta)) = offset``: ``beta = alpha + elbow acos((offset - n . e) / l2)``,
        ``alpha`` the normal's direction, ``e`` the elbow."""
        return wall_sigma(self.sigma_constants(arm), q1)

    def sigma_constants(self, arm: ArmParams) -> tuple:
        """What :func:`wall_sigma` takes: ``(l1, l2, nx, ny, offset, atan2(ny, nx), elbow)``."""
        nx, ny = self.normal
        return (arm.l1, arm.l2, nx, ny, self.offset, math.atan2(ny, nx), float(self.elbow))

    def moved(self, delta: float) -> Wall:
        return Wall(self.normal, self.offset + delta, self.elbow)

    def last_link_angle(self, ex, ey, length):
        nx, ny = self.normal
        ex, ey = np.asarray(ex, dtype=float), np.asarray(ey, dtype=float)
        return wall_last_link_angle(nx, ny, self.offset, math.atan2(ny, nx), float(self.elbow), ex, ey, length)

    def distance(self, x, y):
        return self.phi(x, y)

    @property
    def focus(self) -> tuple[float, float]:
        """The point of the line nearest joint 1."""
        return self.normal[0] * self.offset, self.normal[1] * self.offset


@dataclass(frozen=True)
class Ellipse(Surface):
    """An ellipse of semi-axes ``axes = (a, b)`` [m] about ``centre``, its ``a`` axis at
    ``angle`` [rad] from x: ``phi = a b ((u/a)^2 + (v/b)^2 - 1)`` [m^2] in its own frame
    ``(u, v)``, scaled so that ``a = b = r`` is :class:`Circle`'s ``phi`` (the same ``lambda``
    units, N/m). ``sigma`` is numeric (:meth:`Surface.solve_sigma`).
    """

    axes: tuple[float, float] = (1.6, 1.2)
    centre: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0
    elbow: int = 1

    def __post_init__(self) -> None:
        a, b = _finite_pair("Ellipse", "axes", self.axes)
        if not (a > 0 and b > 0):
            raise ValueError(f"Ellipse.axes must be two positive numbers [m], got {self.axes!r}.")
        object.__setattr__(self, "axes", (a, b))
        object.__setattr__(self, "centre", _finite_pair("Ellipse", "centre", self.centre))
        if isinstance(self.angle, bool) or not isinstance(self.angle, (int, float)) or not math.isfinite(self.angle):
            raise ValueError(f"Ellipse.angle must be a finite number [rad], got {self.angle!r}.")
        object.__setattr__(self, "angle", float(self.angle))
        _check_elbow("Ellipse", self.elbow)

    def phi(self, x, y):
        a, b = self.axes
        c, s = math.cos(self.angle), math.sin(self.angle)
        return ellipse_phi(a, b, self.centre[0], self.centre[1], c, s, x, y)

    def grad(self, x, y):
        a, b = self.axes
        return ellipse_grad(a, b, self.centre[0], self.centre[1], math.cos(self.angle), math.sin(self.angle), x, y)

    def hess_times(self, x, y, vx, vy):
        a, b = self.axes
        return ellipse_hess_times(a, b, math.cos(self.angle), math.sin(self.angle), vx, vy)

    @property
    def size(self) -> float:
        return max(self.axes)

    def moved(self, delta: float) -> Ellipse:
        return Ellipse((self.axes[0] + delta, self.axes[1] + delta), self.centre, self.angle, self.elbow)


@dataclass(frozen=True, eq=False)
class UserSurface(Surface):
    """A surface given by its functions, each on floats or arrays like the surfaces above.

    Attributes:
        phi_fn: ``(x, y) -> phi``.
        grad_fn: ``(x, y) -> (d phi/dx, d phi/dy)``.
        hess_fn: ``(x, y, vx, vy) -> H (vx, vy)``, ``H`` the Hessian of ``phi``.
        sigma_fn: ``(arm, q1) -> q2``, or None for the numeric solve (:meth:`Surface.solve_sigma`).
        moved_fn: ``delta -> UserSurface`` for :class:`~crobot_gym.perturbations.RadiusError`, or None.
        elbow: the branch of the numeric solve (module docstring).
        name: a label for tables and errors.
        force_unit: the unit of lambda, for figures (newtons per unit of ``|grad phi|``).

    Module-level functions (not lambdas) keep it picklable, which the process and Ray
    engines need. Two user surfaces are equal only if they are the same object.
    """

    phi_fn: Callable
    grad_fn: Callable
    hess_fn: Callable
    sigma_fn: Callable | None = None
    moved_fn: Callable | None = None
    elbow: int = 1
    name: str = "user surface"
    force_unit: str = "N per unit of |grad phi|"

    def __post_init__(self) -> None:
        for key in ("phi_fn", "grad_fn", "hess_fn"):
            if not callable(getattr(self, key)):
                raise ValueError(f"UserSurface.{key} must be a function, got {getattr(self, key)!r}.")
        for key in ("sigma_fn", "moved_fn"):
            if getattr(self, key) is not None and not callable(getattr(self, key)):
                raise ValueError(f"UserSurface.{key} must be a function or None, got {getattr(self, key)!r}.")
        _check_elbow("UserSurface", self.elbow)

    def phi(self, x, y):
        return self.phi_fn(x, y)

    def grad(self, x, y):
        return self.grad_fn(x, y)

    def hess_times(self, x, y, vx, vy):
        return self.hess_fn(x, y, vx, vy)

    def sigma(self, arm: ArmParams, q1):
        return self.solve_sigma(arm, q1) if self.sigma_fn is None else self.sigma_fn(arm, q1)

    def moved(self, delta: float) -> Surface:
        if self.moved_fn is None:
            raise NotImplementedError(f"{self!r} has no moved_fn: RadiusError cannot move it.")
        return self.moved_fn(delta)

    def __repr__(self) -> str:
        return f"UserSurface({self.name!r})"


# ------------------------------------------------------------- the formulas, once
# Plain functions of floats or arrays that the methods above call and the batched kernels compile
# (crobot_gym.model._jit); a kernel sees a surface as ``(kind, constants)``
# (:func:`kernel_surface`).
@jitable
def circle_phi(cx, cy, r2, x, y):
    dx, dy = x - cx, y - cy
    return dx * dx + dy * dy - r2


@jitable
def wall_phi(nx, ny, offset, x, y):
    return nx * x + ny * y - offset


@jitable
def circle_grad(cx, cy, x, y):
    return 2.0 * (x - cx), 2.0 * (y - cy)


@jitable
def circle_hess_times(vx, vy):
    return 2.0 * vx, 2.0 * vy


@jitable
def wall_hess_times(vx, vy):
    return 0.0 * vx, 0.0 * vy


@jitable
def ellipse_phi(a, b, cx, cy, c, s, x, y):
    dx, dy = x - cx, y - cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    return (b / a) * u * u + (a / b) * v * v - a * b


@jitable
def ellipse_grad(a, b, cx, cy, c, s, x, y):
    dx, dy = x - cx, y - cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    gu, gv = 2.0 * (b / a) * u, 2.0 * (a / b) * v
    return c * gu - s * gv, s * gu + c * gv


@jitable
def ellipse_hess_times(a, b, c, s, vx, vy):
    wu, wv = 2.0 * (b / a) * (c * vx + s * vy), 2.0 * (a / b) * (-s * vx + c * vy)
    return c * wu - s * wv, s * wu + c * wv


@jitable
def circle_sigma(k, q1):
    """:meth:`Circle.sigma` off joint 1, ``k`` its :meth:`Circle.sigma_constants`: the elbow ``e``,
    then the angle of link 2 that puts the end-effector on the circle."""
    l1, l2, cx, cy, r2, l2sq, elbow = k
    dx = l1 * xp.cos(q1) - cx
    dy = l1 * xp.sin(q1) - cy
    dist2 = dx * dx + dy * dy
    cos_rel = (r2 - dist2 - l2sq) / (2.0 * l2 * xp.sqrt(dist2))
    rel = xp.arccos_or_nan(cos_rel)
    return wrap_angle(xp.arctan2(dy, dx) - q1) + elbow * rel


@jitable
def wall_sigma(k, q1):
    """:meth:`Wall.sigma`, ``k`` its :meth:`Wall.sigma_constants`: ``n . (e + l2 u(beta)) = offset``."""
    l1, l2, nx, ny, offset, alpha, elbow = k
    c = (offset - l1 * (nx * xp.cos(q1) + ny * xp.sin(q1))) / l2
    beta = alpha + elbow * xp.arccos_or_nan(c)
    return wrap_angle(beta - q1)


@jitable
def circle_last_link_angle(cx, cy, r2, elbow, ex, ey, length):
    """:meth:`Circle.last_link_angle`: the last link from ``e`` to the circle ``|p - c|^2 = r2``."""
    dx, dy = ex - cx, ey - cy
    dist2 = dx * dx + dy * dy
    cos_rel = (r2 - dist2 - length * length) / (2.0 * length * xp.sqrt(dist2))
    return xp.arctan2(dy, dx) + elbow * xp.arccos_or_nan(cos_rel)


@jitable
def wall_last_link_angle(nx, ny, offset, alpha, elbow, ex, ey, length):
    """:meth:`Wall.last_link_angle`: the last link from ``e`` to the line ``n . p = offset``
    (``alpha`` the normal's direction)."""
    c = (offset - (nx * ex + ny * ey)) / length
    return alpha + elbow * xp.arccos_or_nan(c)


#: A kernel's surface kinds (:func:`kernel_surface`).
CIRCLE, WALL, ELLIPSE = 0, 1, 2


def kernel_surface(surface: Surface) -> tuple[int, np.ndarray] | None:
    """``(kind, constants)``: the surface as a batched kernel takes it, None for a surface no kernel
    knows (a :class:`UserSurface`: its model runs in Python, on NumPy arrays)."""
    if type(surface) is Circle:
        return CIRCLE, np.array([*surface.centre, surface.radius, surface.elbow, surface.radius**2], dtype=float)
    if type(surface) is Wall:
        nx, ny = surface.normal
        return WALL, np.array([nx, ny, surface.offset, surface.elbow, math.atan2(ny, nx)], dtype=float)
    if type(surface) is Ellipse:
        c, s = math.cos(surface.angle), math.sin(surface.angle)
        return ELLIPSE, np.array([*surface.axes, *surface.centre, c, s, surface.elbow], dtype=float)
    return None


def kernel_sigma(surface: Surface, arm: ArmParams) -> tuple[int, np.ndarray] | None:
    """``(kind, sigma_constants)`` of a surface whose ``sigma`` a kernel computes (a circle off
    joint 1, a wall), None for the others (a centred circle's is a constant, the ellipse's a
    numeric solve)."""
    if type(surface) is Circle and surface.centre != (0.0, 0.0):
        return CIRCLE, np.array(surface.sigma_constants(arm), dtype=float)
    if type(surface) is Wall:
        return WALL, np.array(surface.sigma_constants(arm), dtype=float)
    return None


@jitable
def sigma_of(kind, k, q1):
    """``sigma`` at ``q1`` of a :func:`kernel_sigma` surface of ``kind``, ``k`` its constants as a tuple."""
    return circle_sigma(k, q1) if kind == CIRCLE else wall_sigma(k, q1)


@kernel
def sigma_kernel(q1, kind, rows):
    """``sigma`` of :func:`kernel_sigma`'s surfaces for a batch ``q1`` of shape ``(N,)``: ``rows``
    their constants, one row for every arm (one plant) or one row per arm (a family's plants
    stacked, each arm on its own surface)."""
    out = np.empty_like(q1)
    each = rows.shape[0] > 1
    for i in range(q1.shape[0]):
        k = rows[i if each else 0]
        c = (k[0], k[1], k[2], k[3], k[4], k[5], k[6])
        out[i] = sigma_of(kind, c, q1[i])
    return out


@kernel
def sigma_one(q1, kind, k):
    """``sigma`` of :func:`kernel_sigma`'s surface for one arm on floats."""
    c = (k[0], k[1], k[2], k[3], k[4], k[5], k[6])
    return sigma_of(kind, c, q1)


def last_link_angle(surface, ex, ey, length):
    """``surface.last_link_angle(ex, ey, length)``; in a kernel, by the surface's kind (a circle's
    or a wall's: :func:`kernel_last_link` tells which surfaces a kernel can take)."""
    return surface.last_link_angle(ex, ey, length)


@compiled_as(last_link_angle)
def _last_link_angle(surface, ex, ey, length):
    kind, k = surface
    if kind == CIRCLE:
        return circle_last_link_angle(k[0], k[1], k[4], k[3], ex, ey, length)
    return wall_last_link_angle(k[0], k[1], k[2], k[4], k[3], ex, ey, length)


def kernel_last_link(surface: Surface) -> tuple[int, np.ndarray] | None:
    """:func:`kernel_surface` of a surface whose last-link angle is explicit (a circle, a wall);
    None for the others (an ellipse's is a numeric solve)."""
    return kernel_surface(surface) if type(surface) in (Circle, Wall) else None


def surface_phi(surface, x, y):
    """``surface.phi(x, y)``; in a kernel, by the surface's kind."""
    return surface.phi(x, y)


def surface_grad(surface, x, y):
    """``surface.grad(x, y)``; in a kernel, by the surface's kind."""
    return surface.grad(x, y)


def surface_hess_times(surface, x, y, vx, vy):
    """``surface.hess_times(x, y, vx, vy)``; in a kernel, by the surface's kind."""
    return surface.hess_times(x, y, vx, vy)


@compiled_as(surface_phi)
def _surface_phi(surface, x, y):
    kind, k = surface
    if kind == CIRCLE:
        return circle_phi(k[0], k[1], k[4], x, y)
    if kind == WALL:
        return wall_phi(k[0], k[1], k[2], x, y)
    return ellipse_phi(k[0], k[1], k[2], k[3], k[4], k[5], x, y)


@compiled_as(surface_grad)
def _surface_grad(surface, x, y):
    kind, k = surface
    if kind == CIRCLE:
        return circle_grad(k[0], k[1], x, y)
    if kind == WALL:
        return k[0], k[1]
    return ellipse_grad(k[0], k[1], k[2], k[3], k[4], k[5], x, y)


@compiled_as(surface_hess_times)
def _surface_hess_times(surface, x, y, vx, vy):
    kind, k = surface
    if kind == CIRCLE:
        return circle_hess_times(vx, vy)
    if kind == WALL:
        return wall_hess_times(vx, vy)
    return ellipse_hess_times(k[0], k[1], k[4], k[5], vx, vy)


def surface_of_arm(surface, r):
    """The surface of the arm whose constants are row ``r``: ``surface`` itself, one for every
    arm; in a kernel, row ``r`` of the table ``(kind, (P, m))`` of the surfaces' constants (one
    row for one plant, one per arm for a family's plants stacked)."""
    return surface


@compiled_as(surface_of_arm)
def _surface_of_arm(surface, r):
    kind, k = surface
    return kind, k[r]


#: Surface types by the ``kind`` a scenario file names them with.
SURFACES: dict[str, type] = {"circle": Circle, "wall": Wall, "ellipse": Ellipse}

