"""Physics properties of the model, with stated tolerances."""

import math
import platform

import numpy as np
import pytest
from numpy.testing import assert_allclose

from crobot_gym.envs.analytic import AnalyticBackend
from crobot_gym.model import ArmParams, Circle, ConstrainedModel, wrap_angle
from crobot_gym.model.surfaces import Ellipse, UserSurface, Wall

PAPER = ConstrainedModel(ArmParams.paper())
# An off-centre circle makes q2 = sigma(q1) vary and L != [1 0]^T: the general machinery.
OFFSET = ConstrainedModel(ArmParams.paper(), Circle(radius=0.9, centre=(0.6, 0.3)))


# A parabola y = 1.1 - 0.4 x^2 given by its functions only (numeric sigma): a user surface.
def _parabola_phi(x, y):
    return 1.1 - 0.4 * x * x - y


def _parabola_grad(x, y):
    return -0.8 * x, -1.0 + 0.0 * y


def _parabola_hess(x, y, vx, vy):
    return -0.8 * vx, 0.0 * vy


MODELS = {
    "paper": PAPER,
    "offset_circle": OFFSET,
    "table": ConstrainedModel(ArmParams.paper(), Wall.table(1.2)),
    "oblique_wall": ConstrainedModel(ArmParams.paper(), Wall(normal=(-1.0, -0.5), offset=-1.1, elbow=-1)),
    "ellipse": ConstrainedModel(ArmParams.paper(), Ellipse(axes=(1.5, 1.1), centre=(0.2, 0.1), angle=0.4)),
    "parabola": ConstrainedModel(ArmParams.paper(), UserSurface(_parabola_phi, _parabola_grad, _parabola_hess, name="parabola")),
}


def reachable_q1(model, rng, size):
    q1 = rng.uniform(-np.pi, np.pi, 4 * size)
    return q1[np.isfinite(model.sigma(q1))][:size]


def test_paper_preset_numbers():
    assert PAPER.surface.radius**2 == pytest.approx(1.9178, abs=1e-4)
    assert math.degrees(PAPER.sigma(-math.pi / 2)) == pytest.approx(80.0, abs=1e-12)
    J1, J2 = PAPER.jacobian(-0.3, math.radians(80))
    assert J1 == pytest.approx(0.0, abs=1e-14)
    assert J2 == pytest.approx(-2 * 1.0 * 0.8 * math.sin(math.radians(80)), rel=1e-12)  # (30)


def test_coriolis_matches_christoffel_symbols():
    # B q' must equal the Christoffel form D' q' - 0.5 d/dq (q'^T D q'), computed numerically.
    rng = np.random.default_rng(1)
    arm = PAPER.arm
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        h = 1e-6
        dT = [(arm.kinetic_energy(q[1] + h * (i == 1), *qd) - arm.kinetic_energy(q[1] - h * (i == 1), *qd)) / (2 * h) for i in range(2)]
        expected = arm.inertia_dot_matrix(q, qd) @ qd - np.array(dT)
        assert_allclose(arm.coriolis_matrix(q, qd) @ qd, expected, atol=1e-7)


@pytest.mark.parametrize("name", MODELS)
def test_property_3_and_sigma_on_the_circle(name):
    model = MODELS[name]
    rng = np.random.default_rng(2)
    q1 = reachable_q1(model, rng, 100)
    assert len(q1) > 50
    q = np.stack([q1, model.sigma(q1)], axis=-1)
    _, L = model.constraint_matrices(q)
    D = PAPER.arm.inertia_matrix(q)
    A = np.swapaxes(L, -1, -2) @ D @ L
    assert np.all(np.linalg.eigvalsh(A) > 0)  # Property 3
    # sigma puts the end-effector on the surface, measured in Cartesian space (not through psi);
    # Property 5 (J L = 0) is checked where it can fail: tests/test_oracles.py, reduced model vs DAE
    x, y = model.arm.forward_kinematics(q1, model.sigma(q1))
    assert_allclose(model.surface.phi(x, y), 0.0, atol=1e-12)
    if isinstance(model.surface, Circle):
        assert_allclose(np.hypot(x - model.surface.centre[0], y - model.surface.centre[1]), model.surface.radius, atol=1e-12)


def _parabola_phi_float64(x, y):  # a user's function that gives NumPy scalars for floats
    return np.float64(_parabola_phi(x, y))


@pytest.mark.parametrize("surface", [MODELS["ellipse"].surface, Ellipse((1.6, 1.2), (0.1, -0.2), 0.3, elbow=-1),
                                     MODELS["parabola"].surface, Circle(1.2, (0.3, -0.4), elbow=-1),
                                     UserSurface(_parabola_phi_float64, _parabola_grad, _parabola_hess, name="float64")])
def test_the_numeric_solve_gives_a_float_the_bits_of_an_array(surface):
    """The numeric solve on one point (floats, the single env's call) runs its Newton steps on
    floats and on a batch on arrays: the same bits, NaN out of reach (4001 values of q1)."""
    arm = ArmParams.paper()
    q1 = np.concatenate([np.linspace(-np.pi, np.pi, 2001), np.random.default_rng(3).uniform(-np.pi, np.pi, 2000)])
    batch = surface.solve_sigma(arm, q1)
    one = np.array([surface.solve_sigma(arm, float(x)) for x in q1])
    assert np.isfinite(batch).sum() > 2000
    assert np.array_equal(one, batch, equal_nan=True)
    ex, ey = 0.6 * q1, 0.4 * q1  # from the origin, where a link of 0.7 m reaches none of them, to 2.3 m out
    batch = surface.last_link_angle(ex, ey, 0.7)
    assert 500 < np.isfinite(batch).sum() < q1.size - 500
    assert np.array_equal([surface.last_link_angle(float(a), float(b), 0.7) for a, b in zip(ex, ey)], batch, equal_nan=True)


def test_a_user_function_that_makes_arrays_of_floats_still_gets_its_numeric_solve():
    """A user's phi and grad that give ``(1,)`` arrays for floats turn the float path's steps into
    array steps: the answer is the array one's, not an error."""
    def one(v):
        return np.asarray(v)[None] if np.ndim(v) == 0 else np.asarray(v)

    s = UserSurface(lambda x, y: one(_parabola_phi(x, y)), lambda x, y: tuple(map(one, _parabola_grad(x, y))), _parabola_hess)
    beta = s.last_link_angle(0.5, 0.5, 0.7)
    assert beta.shape == (1,) and np.array_equal(beta, MODELS["parabola"].surface.last_link_angle(np.array([0.5]), np.array([0.5]), 0.7))


@pytest.mark.parametrize("surface", [Circle(radius=0.9, centre=(0.6, 0.3)), Circle(1.2, (0.3, -0.4), elbow=-1),
                                     Wall.table(1.2), Wall((-1.0, -0.5), -1.1, elbow=-1)])
def test_explicit_sigma_equals_the_numeric_solve(surface):
    """The closed-form sigma of circles and walls and the bracketed Newton solve of the other
    surfaces agree (both branches), to 1e-12 rad where the surface is in reach."""
    arm = ArmParams.paper()
    q1 = np.linspace(-np.pi, np.pi, 2001)
    explicit, numeric = surface.sigma(arm, q1), surface.solve_sigma(arm, q1)
    ok = np.isfinite(explicit)
    assert ok.sum() > 200
    # at the rim of the reachable arc the two crossings merge: the grid may miss them there
    inner = ok & np.roll(ok, 3) & np.roll(ok, -3)
    assert_allclose(wrap_angle(numeric[inner] - explicit[inner]), 0.0, atol=1e-12)
    assert np.all(np.isnan(numeric[~ok]))


def test_ellipse_with_equal_axes_is_the_circle():
    arm, circle = ArmParams.paper(), Circle(0.9, (0.6, 0.3))
    ellipse = Ellipse(axes=(0.9, 0.9), centre=(0.6, 0.3), angle=0.7)
    q1 = np.linspace(-1.0, 1.0, 50)
    a, b = ConstrainedModel(arm, circle), ConstrainedModel(arm, ellipse)
    assert_allclose(b.sigma(q1), a.sigma(q1), atol=1e-12)
    q2 = a.sigma(q1)
    assert_allclose(b.forward(q1, 0.7, 3.0, -2.0), a.forward(q1, 0.7, 3.0, -2.0), rtol=1e-10, atol=1e-10)
    assert_allclose(b.jacobian(q1, q2), a.jacobian(q1, q2), atol=1e-12)


@pytest.mark.parametrize("name", [k for k in MODELS if k != "paper"])
def test_other_surfaces_have_nontrivial_L(name):
    """Off the paper's special case L varies: its lower entry is not constant (and L' != 0)."""
    model = MODELS[name]
    q1 = reachable_q1(model, np.random.default_rng(6), 20)
    _, L = model.constraint_matrices(np.stack([q1, model.sigma(q1)], -1))
    assert np.ptp(L[:, 1, 0]) > 1e-2
    (_, _, _, l2_dot, *_), _ = model._entries(q1, model.sigma(q1), np.ones_like(q1))
    assert np.all(np.abs(l2_dot) > 1e-6)


@pytest.mark.parametrize("name", MODELS)
def test_L_is_the_derivative_of_sigma(name):
    model = MODELS[name]
    q1 = reachable_q1(model, np.random.default_rng(3), 20)
    h = 1e-6
    dsigma = (model.sigma(q1 + h) - model.sigma(q1 - h)) / (2 * h)
    _, L = model.constraint_matrices(np.stack([q1, model.sigma(q1)], -1))
    assert_allclose(L[:, 1, 0], dsigma, atol=1e-6)


@pytest.mark.parametrize("name", MODELS)
def test_multiplier_matches_full_equation_1(name):
    """lambda of the reduced model equals the one solved from the full DAE (1)-(2):
    J D^-1 J^T lambda = -J' q' - J D^-1 (u - B q' - G), and q'' agrees too."""
    model = MODELS[name]
    rng = np.random.default_rng(4)
    for q1 in reachable_q1(model, rng, 30):
        qd1, u = rng.uniform(-3, 3), rng.uniform(-20, 20, 2)
        qdd1, lam = model.forward(q1, qd1, *u)
        q = np.array([q1, model.sigma(q1)])
        J, L = model.constraint_matrices(q)
        qd = (L @ [qd1]).ravel()
        terms = model.terms_at(q, qd)
        Dinv = np.linalg.inv(terms.D)
        h = 1e-7  # J' by a central difference along q': independent of the model's own J'

        Jp, _ = model.constraint_matrices(q + h * qd)
        Jm, _ = model.constraint_matrices(q - h * qd)
        J_dot = (Jp - Jm) / (2 * h)
        rhs = -J_dot @ qd - J @ Dinv @ (u - terms.B @ qd - terms.G)
        lam_full = np.linalg.solve(J @ Dinv @ J.T, rhs)
        qdd_full = Dinv @ (u + J.T @ lam_full - terms.B @ qd - terms.G)
        assert_allclose(lam, lam_full[0], rtol=1e-6, atol=1e-6)
        assert_allclose(qdd1, qdd_full[0], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("gravity", [0.0, 9.8])
@pytest.mark.parametrize("name", MODELS)
def test_energy_conserved_with_zero_torque(gravity, name):
    """The constraint does no work: with u = 0 the energy (kinetic, plus potential when g > 0)
    is conserved. Tolerance 1e-6 relative over 2 s: RK4 at h = 1 ms has a local error ~h^5."""
    base = MODELS[name]
    model = ConstrainedModel(ArmParams.paper().replace(g=gravity), base.surface)
    # Off the circles the reachable arc ends (where sigma stops existing, J2 = 0): start at the
    # bottom of the potential along it (the middle without gravity), slowly enough to stay inside.
    lo, hi = model.surface.reachable_range(model.params)
    grid = np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), 401)
    q1 = (lo + hi) / 2 if gravity == 0 else float(grid[np.argmin(model.arm.potential_energy(grid, model.sigma(grid)))])
    qd1 = 1.5 if isinstance(model.surface, Circle) else 0.3
    backend = AnalyticBackend(model, control_period=0.002, n_substeps=2)
    backend.reset(q1, qd1)

    def energy():
        (a, b), (c, d) = backend.q, backend.qd
        return float(model.arm.kinetic_energy(b, c, d) + model.arm.potential_energy(a, b))

    e0 = energy()
    for _ in range(1000):
        backend.step(0.0, 0.0)
    assert energy() == pytest.approx(e0, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"m1": 0.0}, "m1 must be a positive"),
        ({"l2": -1.0}, "l2 must be a positive"),
        ({"l1": float("nan")}, "l1 must be a positive"),
        ({"g": float("inf")}, "g must be a finite"),
        ({"rotor_inertia": (-1.0, 0.0)}, "rotor_inertia"),
    ],
)
def test_invalid_arm_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ArmParams(**kwargs)


def test_unreachable_circle():
    with pytest.raises(ValueError, match="out of the arm's reach"):
        ConstrainedModel(ArmParams.paper(), Circle(radius=2.0))
    with pytest.raises(ValueError, match="No configuration"):
        ConstrainedModel(ArmParams.paper(), Circle(radius=0.3, centre=(5.0, 0.0)))
    with pytest.raises(ValueError, match="radius must be"):
        Circle(radius=0.0)


def test_batched_and_scalar_forward_agree():
    rng = np.random.default_rng(6)
    q1, qd1, u1, u2 = rng.uniform(-3, 3, (4, 50))
    qdd, lam = PAPER.forward(q1, qd1, u1, u2)
    for i in range(50):
        a, b = PAPER.forward(float(q1[i]), float(qd1[i]), float(u1[i]), float(u2[i]))
        assert a == pytest.approx(qdd[i], rel=1e-12, abs=1e-12)
        assert b == pytest.approx(lam[i], rel=1e-12, abs=1e-12)


def test_the_elementary_functions_give_the_c_librarys_bits_on_this_cpu():
    """The batched model's ``arccos``, ``arctan2``, ``sin``, ``cos`` and ``sqrt`` are :mod:`math`'s
    to the last bit (exact equality), so a batch gives the same episodes on every CPU (crobot_gym/model/_scalar.py: NumPy's AVX-512 loops of ``arccos`` and ``arctan2``
    are other implementations, and a switching controller's episode amplifies the difference)."""
    from crobot_gym.model import _scalar as xp

    rng = np.random.default_rng(27)
    c = np.concatenate([rng.uniform(-1.0, 1.0, 3000), [-1.0, 1.0, 0.0, -0.0, 1.5, -2.0, np.nan, np.inf]])
    expect = [math.acos(v) if -1.0 <= v <= 1.0 else math.nan for v in c.tolist()]
    assert np.array_equal(xp.arccos_or_nan(c), expect, equal_nan=True)
    assert np.array_equal(xp.arccos_or_nan(c.reshape(2, -1)), np.reshape(expect, (2, -1)), equal_nan=True)
    assert xp.arccos_or_nan(np.array(0.3)).shape == () and xp.arccos_or_nan(0.3) == math.acos(0.3)
    y, x = rng.normal(0.0, 3.0, (2, 3000))
    assert np.array_equal(xp.arctan2(y, x), [math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())])
    assert np.array_equal(xp.arctan2(y[:3, None], 1.0), [[math.atan2(a, 1.0)] for a in y[:3].tolist()])
    t = rng.uniform(-20.0, 20.0, 3000)
    for fn, ref in ((xp.sin, math.sin), (xp.cos, math.cos), (xp.sqrt, math.sqrt)):
        arg = np.abs(t) if fn is xp.sqrt else t
        assert np.array_equal(fn(arg), [ref(v) for v in arg.tolist()]), fn.__name__


def test_the_process_runs_the_published_tables_blas_kernels():
    """OpenBLAS's Haswell kernels, which every published table was measured with (crobot_gym/_blas.py:
    AVX-512's SkylakeX kernels move the three-link tables), are the test process's: an import of
    NumPy before the package's, here or in conftest.py, would leave them to the CPU."""
    from crobot_gym._blas import CORETYPE, blas_kernels

    kernels = blas_kernels()
    if kernels is None or platform.machine() not in ("x86_64", "AMD64"):
        pytest.skip(f"no OpenBLAS on x86-64 here (kernels {kernels!r}, machine {platform.machine()})")
    assert kernels == CORETYPE


@pytest.mark.parametrize(
    "surface, points",
    [
        (Circle(0.9, (0.6, 0.3)), [(1.5, 0.3), (0.6, 1.2), (0.6 - 0.9 / math.sqrt(2), 0.3 - 0.9 / math.sqrt(2))]),
        (Wall((0.6, -0.8), -1.1), [(-0.66, 0.88), (0.2, 1.525), (-1.0, 0.625)]),
        (Ellipse((1.5, 1.1), (0.2, 0.1), 0.0), [(1.7, 0.1), (0.2, 1.2), (-1.3, 0.1)]),  # its vertices
    ],
    ids=["circle", "wall", "ellipse"],
)
def test_moved_surfaces_move_delta_away_from_the_material(surface, points):
    """``moved(delta)`` (what RadiusError applies) moves the surface ``delta`` along its normal
    away from the material (towards the side of positive distance, the arm's): a point ``p`` of
    the surface, shifted by ``delta`` along the unit normal, lies on the moved surface (exact for
    the circle and the wall, and at an ellipse's vertices, where the normal is an axis)."""
    for x, y in points:
        assert surface.distance(x, y) == pytest.approx(0.0, abs=1e-12)
        gx, gy = surface.grad(x, y)
        nx, ny = np.array([gx, gy]) / math.hypot(gx, gy)
        for delta in (0.05, -0.03):
            moved = surface.moved(delta)
            assert moved.phi(x + delta * nx, y + delta * ny) == pytest.approx(0.0, abs=1e-12), (x, y, delta)
            assert moved.distance(x, y) * delta < 0  # the old surface is now inside the material


@pytest.mark.parametrize("axes", [(0.0, 1.0), (1.0, 0.0), (-1.0, 1.0)])
def test_an_ellipse_needs_two_positive_axes(axes):
    with pytest.raises(ValueError, match="axes must be two positive numbers"):
        Ellipse(axes, (0.0, 0.0))


def test_a_user_surfaces_optional_functions_are_functions_or_none():
    """sigma_fn and moved_fn may be left out or given as functions; anything else is named."""
    fns = (_parabola_phi, _parabola_grad, _parabola_hess)
    s = UserSurface(*fns, sigma_fn=lambda arm, q1: q1, moved_fn=lambda d: None)
    assert s.sigma(ArmParams.paper(), 0.5) == 0.5
    assert UserSurface(*fns).sigma_fn is None
    for key in ("sigma_fn", "moved_fn"):
        with pytest.raises(ValueError, match=f"UserSurface.{key} must be a function or None"):
            UserSurface(*fns, **{key: 1.0})
    with pytest.raises(NotImplementedError, match="no moved_fn"):
        UserSurface(*fns).moved(0.1)


def test_a_wall_normal_is_made_unit_and_a_bad_elbow_is_named():
    w = Wall((3.0, -4.0), -1.1)
    assert w.normal == pytest.approx((0.6, -0.8), abs=1e-15)
    assert w.distance(0.0, 1.375) == pytest.approx(0.0, abs=1e-12)  # 0.6 * 0 - 0.8 * 1.375 = -1.1
    assert Wall((0.6, -0.8), -1.1).normal == (0.6, -0.8)  # a unit normal is kept bit for bit
    for cls, args in ((Wall, ((0.0, -1.0), -1.2)), (Circle, (0.9,)), (Ellipse, ((1.0, 0.5),))):
        with pytest.raises(ValueError, match=rf"^{cls.__name__}\.elbow must be \+1 or -1"):
            cls(*args, elbow=0)


def test_a_table_is_depth_below_joint_1_and_an_ellipse_names_a_bad_centre():
    for depth in (1.2, 1.5):
        t = Wall.table(depth)
        assert (t.normal, t.offset) == ((0.0, -1.0), -depth) and t.distance(0.3, depth) == 0.0
    with pytest.raises(ValueError, match=r"^Ellipse\.centre must be two finite numbers \[m\], got \(nan, 0\.0\)\.$"):
        Ellipse((1.0, 1.0), (float("nan"), 0.0))
