"""Parameters, rigid-body dynamics, constraint surfaces and the reduced-order model."""

from crobot_gym.model.arm import TwoLinkArm
from crobot_gym.model.constrained import ConstrainedModel, ReducedTerms
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Circle, Ellipse, Surface, UserSurface, Wall, wrap_angle

__all__ = [
    "ArmParams", "Circle", "ConstrainedModel", "Ellipse", "ReducedTerms", "Surface", "TwoLinkArm", "UserSurface",
    "Wall", "wrap_angle",
]  # fmt: skip
