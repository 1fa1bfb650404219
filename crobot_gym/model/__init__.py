"""Parameters, rigid-body dynamics, constraint surfaces and the reduced-order model."""

from crobot_gym.model._jit import is_interrupt
from crobot_gym.model.arm import TwoLinkArm
from crobot_gym.model.constrained import ConstrainedModel, ReducedTerms
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Circle, Ellipse, Surface, UserSurface, Wall, wrap_angle



def model_of(params, surface: Surface | None = None):
    """The constrained model of an arm on a surface, the one place it is chosen by the arm: the
    ``n``-joint :class:`~crobot_gym.model.planar.PlanarConstrainedModel`, or for an arm of two
    links (an :class:`ArmParams`, or a :class:`~crobot_gym.model.planar.PlanarArmParams` of two
    links, taken as the same :class:`ArmParams`) its fast path, the two-link
    :class:`ConstrainedModel` (entry by entry, with the single env's scalar path; the general
    form's terms to 1e-12, tests/test_general_form.py). Both take the same arguments and raise
    ``ValueError`` if the arm cannot reach the surface."""
    if isinstance(params, ArmParams):
        return ConstrainedModel(params, surface)
    from crobot_gym.model.planar import PlanarConstrainedModel

    if params.n == 2:
        return ConstrainedModel(params.as_two_link(), surface)
    return PlanarConstrainedModel(params, surface)


def compile_kernels() -> None:
    """Compile every kernel of the model, or load it from numba's disk cache: each for the one set
    of argument types the model calls it with (the methods pass contiguous float64 arrays). A
    kernel compiles at its first call anyway; this pays it up front (the test suite does, before
    its workers start: about 25 s on a clean machine, well under 1 s after)."""
    import numpy as np

    from crobot_gym.model._jit import start
    from crobot_gym.model.constrained import StackedModel
    from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel, integrate_reduced

    start()

    two = ConstrainedModel(ArmParams(), Wall())
    x = np.full(2, 0.9)
    for model in (two, StackedModel([ConstrainedModel(ArmParams())], np.zeros(2, dtype=np.int64))):
        terms = model.reduced_terms(x, x)
        model.accelerate(terms, x, x)
        model.integrate(x, x, x, x, 0.002, 2, None, x, terms)
        model.residual_and_force_scale(x, x)
    two.reduced_terms(0.9, 0.3)
    two.integrate(0.9, 0.3, 1.0, 1.0, 0.002, 2)
    two.sigma(0.9)
    two.terms_at(np.ones((2, 2)), np.ones((2, 2)))
    two.constraint_matrices(np.ones((2, 2)))
    two.arm.regressor(np.ones((2, 2)), np.ones((2, 2)), np.ones((2, 2)), np.ones((2, 2)))
    three = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    q1 = np.array([[0.96, -0.52], [1.0, -0.4]])
    q, qd = three.dependent_state(q1, q1)
    three.forward(q1, q1, np.zeros((2, 3)))
    three.terms_at(q, qd)
    three.residual_and_force_scale(q)
    three.sigma(q1)
    integrate_reduced(three, q1, q1, np.zeros((2, 3)), 0.002, 2, None, np.zeros(2))
    three.arm.gravity_vector(q)


__all__ = [
    "ArmParams", "Circle", "ConstrainedModel", "Ellipse", "ReducedTerms", "Surface", "TwoLinkArm", "UserSurface",
    "Wall", "compile_kernels", "is_interrupt", "model_of", "wrap_angle",
]  # fmt: skip
