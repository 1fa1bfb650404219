"""Frozen parameter sets of the arm.

Every number carries its unit in the field doc. The ``paper`` preset is the two-link arm of
Su & Stepanenko, Section 4, as read in ``docs/reproducing-the-paper.md`` (every interpretation listed there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

#: The largest length [m] or mass [kg] an arm's parameters may have: far beyond any arm, well
#: below where the dynamics' products (``l1^2 m2``, ...) overflow to inf.
MAX_PARAMETER = 1e6


def is_real(value) -> bool:
    """A real number (NumPy's too) that is not a bool: what every numeric argument of the project
    must be (``True`` is not a length, a weight or a frequency)."""
    import numpy as np

    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def quote(value, width: int = 40) -> str:
    """A bad value in an error message: its repr, cut to ``width`` characters."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (is_real(value) and math.isfinite(value) and 0 < value <= MAX_PARAMETER):
            raise ValueError(
                f"{owner}.{name} must be a positive finite number of at most {MAX_PARAMETER:g}, got {quote(value)}; "
                f"give the {name} in SI units (m, kg, s)."
            )


@dataclass(frozen=True)
class ArmParams:
    """Planar two-link arm with point masses at the link tips (the paper's model (27)).

    Attributes:
        l1: length of link 1 [m].
        l2: length of link 2 [m].
        m1: point mass at the tip of link 1 (the elbow) [kg].
        m2: point mass at the tip of link 2 (the end-effector) [kg].
        g: gravitational acceleration [m/s^2]. It acts along **+y of the model frame**, as the
            paper's G(q) is printed (docs/reproducing-the-paper.md, "Every interpretation").
        rotor_inertia: optional rotor inertias (J1, J2) [kg m^2] added to the diagonal of D.
            The paper lists "J1 = J2 = 5" but uses them in no equation, so the paper preset
            leaves them out (0, 0).
    """

    l1: float = 1.0
    l2: float = 0.8
    m1: float = 0.5
    m2: float = 0.5
    g: float = 9.8
    rotor_inertia: tuple[float, float] = field(default=(0.0, 0.0))

    def __post_init__(self) -> None:
        _check_positive("ArmParams", l1=self.l1, l2=self.l2, m1=self.m1, m2=self.m2)
        if not (is_real(self.g) and math.isfinite(self.g) and self.g >= 0):  # a huge g ends an episode as non_finite
            raise ValueError(f"ArmParams.g must be a finite number >= 0 [m/s^2], got {self.g!r}.")
        ri = tuple(float(v) if is_real(v) else math.nan for v in self.rotor_inertia)
        if len(ri) != 2 or not all(math.isfinite(v) and 0 <= v <= MAX_PARAMETER for v in ri):
            raise ValueError(
                "ArmParams.rotor_inertia must be two finite numbers >= 0 [kg m^2], "
                f"got {self.rotor_inertia!r}."
            )
        object.__setattr__(self, "rotor_inertia", ri)

    @classmethod
    def paper(cls) -> ArmParams:
        """The paper's arm: l1 = 1 m, l2 = 0.8 m, m1 = m2 = 0.5 kg, g = 9.8 m/s^2."""
        return cls()

    def replace(self, **changes) -> ArmParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # The interface it shares with PlanarArmParams (an arm of any number of links).
    @property
    def n(self) -> int:
        """Joints: 2."""
        return 2

    @property
    def lengths(self) -> tuple[float, float]:
        """``(l1, l2)`` [m]."""
        return (self.l1, self.l2)

    @property
    def masses(self) -> tuple[float, float]:
        """``(m1, m2)`` [kg]."""
        return (self.m1, self.m2)

    def with_links(self, lengths=None, masses=None, rotor_inertia=None) -> ArmParams:
        """A copy with the links' lengths, masses or rotor inertias replaced (one value per link)."""
        ch: dict = {}
        if lengths is not None:
            ch.update(l1=lengths[0], l2=lengths[1])
        if masses is not None:
            ch.update(m1=masses[0], m2=masses[1])
        if rotor_inertia is not None:
            ch.update(rotor_inertia=tuple(rotor_inertia))
        return self.replace(**ch)


#: Largest ``|q1|`` [rad] an episode may start at (two turns): past a few turns the trigonometry
#: loses its digits (-5.6e16 rad divided by zero at reset).
MAX_INITIAL_ANGLE = 4 * math.pi


def check_start(q1, sigma):
    """An episode's start: the free joint angle(s) ``q1`` [rad] within two turns, and
    ``sigma(q1)``, the dependent joint that puts the end-effector on the surface, finite (NaN: out
    of reach); returns ``sigma(q1)``. ``sigma`` is not evaluated beyond two turns (-5.6e16 rad
    divided by zero there). The one check of every backend's reset (the analytic, MuJoCo,
    batched and n-link envs)."""
    import numpy as np

    a = np.atleast_1d(np.asarray(q1, dtype=float))
    deg = np.round(np.degrees(a), 2).tolist()
    what = f"angle q1 = {deg[0]:.2f} deg" if a.size == 1 else f"angles q1 = {deg} deg"
    if not np.all(np.abs(a) <= MAX_INITIAL_ANGLE):
        raise ValueError(f"The initial {what} is beyond two turns (+-{MAX_INITIAL_ANGLE:g} rad): start the reference "
                         "at an angle, not a count of turns.")  # fmt: skip
    q2 = sigma(q1)
    if not np.all(np.isfinite(q2)):
        raise ValueError(f"The initial {what} puts the end-effector out of reach of the surface; start inside the "
                         "reachable arc.")  # fmt: skip
    return q2
