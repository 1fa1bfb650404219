"""The compiled kernels are the model's Python source run by numba: bit for bit the same numbers.

crobot_gym.model._jit compiles the model's formulas (written once, as plain functions) into
batched kernels. Each kernel is checked here against the same formulas run by Python on NumPy
arrays, with ``np.array_equal`` (no tolerance: the published tables were measured on the NumPy
path, and a switching controller amplifies a last-bit difference into its cost), on every
surface a kernel knows, a stack of a family's plants, and states far off the usual ones
(huge speeds, a singular Jacobian, NaN), where the division rules must stay NumPy's.
"""

import math
import time

import numpy as np
import pytest

from crobot_gym.model import ArmParams, Circle, ConstrainedModel, Ellipse, UserSurface, Wall
from crobot_gym.model.constrained import StackedModel, reduce_entries
from crobot_gym.model.surfaces import kernel_surface

SURFACES = {
    "paper circle": Circle.paper(),
    "offset circle": Circle(radius=0.9, centre=(0.6, 0.3)),
    "mirror circle": Circle(radius=0.9, centre=(0.6, 0.3), elbow=-1),
    "wall": Wall(normal=(0.0, -1.0), offset=-1.2),
    "slanted wall": Wall(normal=(0.3, -1.0), offset=-1.0),
    "ellipse": Ellipse(axes=(1.5, 1.2), centre=(0.1, -0.1), angle=0.4),
}


def _states(n=400, seed=0):
    rng = np.random.default_rng(seed)
    q1 = rng.uniform(-np.pi, np.pi, n)
    qd1 = rng.normal(0.0, 3.0, n)
    qd1[:5] = [1e150, -1e200, np.inf, np.nan, 0.0]  # overflow, non-finite and zero speeds
    q1[5:8] = [np.nan, 1e3, -1e-300]
    return q1, qd1


def _python(model, q1, qd1):
    """The model's formulas run by Python on arrays (the path a surface no kernel knows takes)."""
    q2 = model.sigma(q1) if model._q2_fixed is None else model._q2_fixed
    return reduce_entries(model._entries(q1, q2, qd1)[0], qd1)


@pytest.mark.parametrize("name", list(SURFACES))
def test_the_reduced_terms_kernel_gives_the_python_formulas_bits(name):
    model = ConstrainedModel(ArmParams(m2=0.7, rotor_inertia=(0.01, 0.02)), SURFACES[name])
    assert model._kernel_surface is not None
    q1, qd1 = _states()
    with np.errstate(all="ignore"):
        compiled, python = model.reduced_terms(q1, qd1), _python(model, q1, qd1)
    for j, (a, b) in enumerate(zip(compiled, python)):
        assert np.array_equal(a, np.broadcast_to(b, q1.shape), equal_nan=True), (name, j)


def test_a_stack_of_plants_gets_each_arms_own_constants_bit_for_bit():
    models = [ConstrainedModel(ArmParams(m2=m, l2=l)) for m, l in ((0.5, 0.8), (0.9, 0.8), (0.5, 0.75))]
    index = np.random.default_rng(1).integers(0, 3, 400)
    stacked = StackedModel(models, index)
    q1, qd1 = _states(seed=2)
    with np.errstate(all="ignore"):
        compiled, python = stacked.reduced_terms(q1, qd1), _python(stacked, q1, qd1)
        each = [models[m].reduced_terms(q1[i:i + 1], qd1[i:i + 1]) for i, m in enumerate(index)]
    for j, (a, b) in enumerate(zip(compiled, python)):
        assert np.array_equal(a, b, equal_nan=True), j
        assert np.array_equal(a, [t[j][0] for t in each], equal_nan=True), j


def test_a_surface_no_kernel_knows_runs_the_same_formulas_in_python():
    circle = Circle(radius=0.9, centre=(0.6, 0.3))
    user = UserSurface(circle.phi, circle.grad, circle.hess_times, lambda arm, q1: circle.sigma(arm, q1))
    assert kernel_surface(user) is None
    q1, qd1 = _states()
    with np.errstate(all="ignore"):
        by_user = ConstrainedModel(ArmParams(), user).reduced_terms(q1, qd1)
        by_kernel = ConstrainedModel(ArmParams(), circle).reduced_terms(q1, qd1)
    for a, b in zip(by_user, by_kernel):
        assert np.array_equal(a, b, equal_nan=True)


def test_one_arm_on_floats_stays_on_python_floats():
    """The single env's fast path: floats in, Python floats out (no kernel call per evaluation)."""
    model = ConstrainedModel(ArmParams(), SURFACES["offset circle"])
    terms = model.reduced_terms(0.9, 0.3)
    assert all(type(t) is float for t in terms)
    batch = model.reduced_terms(np.array([0.9]), np.array([0.3]))
    assert all(abs(a - b[0]) <= 1e-12 * max(1.0, abs(a)) for a, b in zip(terms, batch))  # the sum angle's rounding


@pytest.mark.parametrize("name", ["offset circle", "mirror circle", "wall", "slanted wall"])
def test_the_sigma_kernel_gives_the_python_formulas_bits(name):
    surface, arm = SURFACES[name], ArmParams(l2=0.75)
    model = ConstrainedModel(arm, surface)
    assert model._kernel_sigma is not None
    q1, _ = _states(2000, seed=3)
    q1[8:12] = [np.inf, -np.inf, 4 * np.pi, -7.5]
    with np.errstate(all="ignore"):
        compiled, python = model.sigma(q1), surface.sigma(arm, q1)
    assert np.isnan(compiled).any() and np.isfinite(compiled).sum() > 500  # out of reach and within it
    assert np.array_equal(compiled, python, equal_nan=True)
    assert np.array_equal(compiled[20:30], [surface.sigma(arm, float(v)) for v in q1[20:30]], equal_nan=True)


def _terms_at_python(model, q, qd):
    """terms_at by the same formulas run by Python on arrays (what a user surface gets)."""
    from crobot_gym.model.arm import _cols
    from crobot_gym.model.constrained import matrix_entries

    e = model._entries(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1])[0]
    return _cols(*matrix_entries(e, qd[..., 0], qd[..., 1]))


@pytest.mark.parametrize("name", list(SURFACES))
def test_the_terms_at_kernel_gives_the_python_formulas_bits(name):
    model = ConstrainedModel(ArmParams(m1=0.6, rotor_inertia=(0.01, 0.0)), SURFACES[name])
    rng = np.random.default_rng(4)
    q, qd = rng.uniform(-3, 3, (300, 2)), rng.normal(0, 2, (300, 2))
    q[0], qd[1], qd[2] = [np.nan, 0.1], [1e200, -1e200], [np.inf, 0.0]
    with np.errstate(all="ignore"):
        t, python = model.terms_at(q, qd), _terms_at_python(model, q, qd)
        one = model.terms_at(q[7], qd[7])  # one arm: the batch shape ()
    compiled = np.concatenate([t.D.reshape(300, 4), t.B.reshape(300, 4), t.G, t.J.reshape(300, 2), t.L.reshape(300, 2),
                               t.L_dot.reshape(300, 2), t.B1.reshape(300, 2)], axis=1)  # fmt: skip
    assert np.array_equal(compiled, python, equal_nan=True)
    assert one.D.shape == (2, 2) and one.J.shape == (1, 2) and one.L.shape == (2, 1) and one.G.shape == (2,)
    assert np.array_equal(one.B1, t.B1[7]) and np.array_equal(one.D, t.D[7])
    assert np.array_equal(t.L[:, 0, 0], np.ones(300)) and np.array_equal(t.L_dot[:, 0, 0], np.zeros(300))


@pytest.mark.parametrize("name", [n for n in SURFACES])
def test_the_constraint_matrices_kernel_gives_the_python_formulas_bits(name):
    """constraint_matrices (what the VSC laws read of the model) in one compiled call gives the
    bits of the model's jacobian run by Python: on arrays for a batch, on NumPy floats for one
    arm's ``(2,)`` state (float_trig's arithmetic, not the addition formulas')."""
    model = ConstrainedModel(ArmParams(l2=0.75), SURFACES[name])
    rng = np.random.default_rng(21)
    q = rng.uniform(-3, 3, (300, 2))
    q[0], q[1] = [np.nan, 0.1], [0.3, 0.0]  # NaN, and a singular J2 (q2 = 0 on the paper's circle)
    with np.errstate(all="ignore"):
        J, L = model.constraint_matrices(q)
        J1, J2 = model.jacobian(q[:, 0], q[:, 1])
        assert J.shape == (300, 1, 2) and L.shape == (300, 2, 1)
        for a, b in ((J[:, 0, 0], J1), (J[:, 0, 1], J2), (L[:, 0, 0], np.ones(300)), (L[:, 1, 0], -J1 / J2)):
            assert np.array_equal(a, b, equal_nan=True)
        for i in range(2, 40):
            J, L = model.constraint_matrices(q[i])
            J1, J2 = model.jacobian(q[i, 0], q[i, 1])
            assert J.shape == (1, 2) and L.shape == (2, 1)
            assert (J[0, 0], J[0, 1], L[1, 0]) == (J1, J2, -J1 / J2)
        grid = model.constraint_matrices(q[:12].reshape(3, 4, 2))
        assert grid[0].shape == (3, 4, 1, 2)
        flat = model.constraint_matrices(q[:12])[1]
        assert np.array_equal(grid[1].reshape(12, 2), flat.reshape(12, 2), equal_nan=True)


def test_the_regressor_kernel_gives_the_python_formulas_bits():
    """TwoLinkArm.regressor in one compiled call (math's cos and sin) gives the bits of its
    formulas run by NumPy on arrays, for a batch, a grid and one arm's (2,) state."""
    from crobot_gym.model.arm import TwoLinkArm, _cols, regressor_entries

    def python(q, qd, v, a):
        c1, c2, s2, c12 = np.cos(q[..., 0]), np.cos(q[..., 1]), np.sin(q[..., 1]), np.cos(q[..., 0] + q[..., 1])
        y = _cols(*regressor_entries(c1, c2, s2, c12, *(x[..., j] for x in (qd, v, a) for j in (0, 1))))
        return y.reshape(y.shape[:-1] + (2, 7))

    arm = TwoLinkArm(ArmParams())
    rng = np.random.default_rng(22)
    q, qd = rng.uniform(-4, 4, (300, 2)), rng.normal(0, 3, (300, 2))
    v, a = rng.normal(0, 3, (300, 2)), rng.normal(0, 9, (300, 2))
    q[0], qd[1], v[2] = [np.nan, 0.3], [1e200, -1e200], [np.inf, 0.0]
    with np.errstate(all="ignore"):
        Y = arm.regressor(q, qd, v, a)
        assert Y.shape == (300, 2, 7) and np.array_equal(Y, python(q, qd, v, a), equal_nan=True)
        grid = arm.regressor(*(x[:12].reshape(3, 4, 2) for x in (q, qd, v, a)))
        assert grid.shape == (3, 4, 2, 7) and np.array_equal(grid.reshape(12, 2, 7), Y[:12], equal_nan=True)
        for i in range(3, 30):
            one = arm.regressor(q[i], qd[i], v[i], a[i])
            assert one.shape == (2, 7) and np.array_equal(one, python(q[i], qd[i], v[i], a[i]))
    s = slice(3, None)  # Y theta = D a + B v + G (floating-point order: 1e-9 of the torque's scale)
    D, B, G = arm.inertia_matrix(q[s]), arm.coriolis_matrix(q[s], qd[s]), arm.gravity_vector(q[s])
    torque = (D @ a[s][..., None])[..., 0] + (B @ v[s][..., None])[..., 0] + G
    assert np.allclose(Y[s] @ arm.theta(), torque, rtol=1e-9, atol=1e-9 * np.abs(torque).max())


def test_a_kernels_disk_cache_is_stamped_with_every_model_file(monkeypatch):
    """An edit of a formula in arm.py or surfaces.py must recompile constrained.py's kernels, and
    one in the model or the perturbations the plant torques' period kernels: numba's own stamp is
    the kernel's file only, so the kernels carry a digest of every model and perturbations file."""
    from crobot_gym.model import _jit
    from crobot_gym.model.constrained import _reduced_terms_kernel
    from crobot_gym.perturbations import compiled, runtime

    assert _reduced_terms_kernel._cache._cache_file._source_stamp == _jit._STAMP == _jit._sources_stamp()
    for k in (compiled._torque_period_kernel, compiled._planar_torque_period_kernel, runtime._pulse_kernel):
        assert k._cache._cache_file._source_stamp == _jit._STAMP
    read = _jit.Path.read_bytes
    for name in ("model/arm.py", "perturbations/compiled.py", "perturbations/runtime.py"):  # an edit of each moves it
        with monkeypatch.context() as m:
            edited = lambda p, name=name: read(p) + (b"#" if p.as_posix().endswith(name) else b"")  # noqa: E731
            m.setattr(_jit.Path, "read_bytes", edited)
            assert _jit._sources_stamp() != _jit._STAMP, name


def _python_floats(fn, *args):
    """``fn(*args)`` on Python floats, NaN where Python's float arithmetic raises (a kernel, like
    NumPy, gives inf or NaN there; the single env treats both as a non-finite step)."""
    try:
        return fn(*args)
    except (ZeroDivisionError, OverflowError, ValueError):
        return None


@pytest.mark.parametrize("name", list(SURFACES))
def test_one_arm_on_floats_gets_the_python_float_formulas_bits(name):
    """The single env's path: floats in, Python floats out, the arithmetic of the same formulas
    run by Python on floats (math's functions, the sum angle's own cos and sin)."""
    surface, arm = SURFACES[name], ArmParams(l2=0.75, rotor_inertia=(0.0, 0.01))
    model = ConstrainedModel(arm, surface)
    q1s, qd1s = _states(300, seed=5)
    checked = 0
    for q1, qd1 in zip(q1s.tolist(), qd1s.tolist()):
        with np.errstate(all="ignore"):
            terms = model.reduced_terms(q1, qd1)
        assert all(type(t) is float for t in terms)
        q2 = model._q2_fixed if model._q2_fixed is not None else _python_floats(surface.sigma, arm, q1)
        python = None if q2 is None else _python_floats(lambda: reduce_entries(model._entries(q1, q2, qd1)[0], qd1))
        if python is None:  # Python raised: the kernel's numbers are not all finite
            assert not all(np.isfinite(terms))
            continue
        assert np.array_equal(terms, python, equal_nan=True), (q1, qd1)
        checked += 1
    assert checked > 150


# ------------------------------------------------------------------ a whole control period
def _python_period(model, q1, qd1, u1, u2, t0, terms0=None):
    """The period by the RK4 in Python, its stage the model's methods (the path a torque
    perturbation or a surface no kernel knows takes)."""
    from crobot_gym.model.constrained import _python_stage
    from crobot_gym.model.integrator import rk4_period

    return rk4_period(_python_stage, (model, u1, u2), q1, qd1, 0.002, 2, t0, terms0, terms0 is not None)


@pytest.mark.parametrize("name", [n for n in SURFACES if n != "ellipse"])
def test_the_period_kernel_gives_the_python_rk4s_bits(name):
    """A whole control period in one compiled call (rk4_period compiled with the model's stage)
    gives the Python RK4's bits, with and without the previous period's terms."""
    model = ConstrainedModel(ArmParams(m2=0.7, rotor_inertia=(0.01, 0.02)), SURFACES[name])
    assert model._period_args is not None
    q1, qd1 = _states(seed=8)
    rng = np.random.default_rng(9)
    u1, u2, t0 = rng.normal(0, 20, q1.shape), rng.normal(0, 20, q1.shape), rng.uniform(0, 3, q1.shape)
    with np.errstate(all="ignore"):
        terms0 = model.reduced_terms(q1, qd1)
        for cached in (None, terms0):
            compiled = model.integrate(q1, qd1, u1, u2, 0.002, 2, None, t0, cached)
            python = _python_period(model, q1, qd1, u1, u2, t0, cached)
            for j, (a, b) in enumerate(zip(compiled, python)):
                assert np.array_equal(a, np.broadcast_to(b, np.shape(a)), equal_nan=True), (name, j)
    assert np.isfinite(compiled[2]).sum() > 100  # of 400: not only NaN equal to NaN (random states can be out of reach)


def test_the_period_kernel_on_a_stack_and_on_one_arm_gives_the_python_bits():
    """A family's stacked plants (each arm its own constants) and one arm on floats (the single
    env: float_trig's arithmetic, Python floats out)."""
    models = [ConstrainedModel(ArmParams(m2=m, l2=l)) for m, l in ((0.5, 0.8), (0.9, 0.8), (0.5, 0.75))]
    index = np.random.default_rng(1).integers(0, 3, 200)
    stacked = StackedModel(models, index)
    q1, qd1 = _states(200, seed=10)
    u = np.random.default_rng(11).normal(0, 20, (2, 200))
    with np.errstate(all="ignore"):
        compiled = stacked.integrate(q1, qd1, u[0], u[1], 0.002, 2, None, 0.5)
        python = _python_period(stacked, q1, qd1, u[0], u[1], 0.5)
    for a, b in zip(compiled, python):
        assert np.array_equal(a, b, equal_nan=True)
    model = ConstrainedModel(ArmParams(), SURFACES["slanted wall"])
    for q, v in ((0.9, 0.3), (1.1, -2.0)):
        terms = model.reduced_terms(q, v)
        for t in (None, terms):
            one = model.integrate(q, v, 3.0, -1.5, 0.002, 2, None, 0.25, t)
            assert all(type(x) is float for x in one[:3]) and all(type(x) is float for x in one[3])
            assert one == _python_period(model, q, v, 3.0, -1.5, 0.25, t)


@pytest.mark.parametrize("surfaces", [
    tuple(Wall(normal=(0.3, -1.0), offset=d) for d in (-1.0, -1.01, -1.0)),
    tuple(Circle(radius=r, centre=(0.6, 0.3)) for r in (0.9, 0.905, 0.9)),
], ids=["walls", "offset circles"])  # fmt: skip
def test_a_stack_off_the_centred_circle_gives_each_arm_its_own_plants_bits(surfaces):
    """StackedModel on a wall's or an off-centre circle's family (other masses, lengths, the surface
    moved along its normal): each arm gets the bits of its own plant alone, through the compiled
    period and the Python RK4 (a plant torque), state_at, sigma and the residual; plants whose
    surfaces have another kind or gradient, or that mix a centred circle in, do not stack."""
    arms = (ArmParams(), ArmParams(m2=0.7), ArmParams(l2=0.75))
    plants = [ConstrainedModel(a, s) for a, s in zip(arms, surfaces)]
    index = np.array([0, 2, 1, 1, 0, 2, 2, 1])
    stacked = StackedModel(plants, index)
    rng = np.random.default_rng(19)
    q1 = rng.uniform(0.9, 1.3, 8)
    qd1, u, t0 = rng.normal(0, 0.5, 8), rng.normal(0, 5, (8, 2)), rng.uniform(0, 2, 8)
    torque = lambda t, q, qd: (-0.1 * qd[0], -0.2 * qd[1] + 0.01 * q[1])  # noqa: E731
    with np.errstate(all="ignore"):
        for fn in (None, torque):
            end, terms = stacked.advance(q1, qd1, u, 0.002, 2, fn, t0)
            again, _ = stacked.advance(end.q1, end.qd1, u, 0.002, 2, fn, t0 + 0.002, terms)  # the carry
            for i, m in enumerate(index):
                one = slice(i, i + 1)
                alone, t = plants[m].advance(q1[one], qd1[one], u[one], 0.002, 2, fn, t0[one])
                next_alone, _ = plants[m].advance(alone.q1, alone.qd1, u[one], 0.002, 2, fn, t0[one] + 0.002, t)
                for field, a, b, c, d in zip(end._fields, end, alone, again, next_alone):
                    assert np.array_equal(a[i], b[0]) and np.array_equal(c[i], d[0]), (fn, i, field)
        q, qd, psi, scale = stacked.state_at(q1, qd1)
        for i, m in enumerate(index):
            assert np.array_equal(stacked.sigma(q1)[i], plants[m].sigma(float(q1[i])))
            for a, b in zip((q, qd, psi, scale), plants[m].state_at(q1[i : i + 1], qd1[i : i + 1])):
                assert np.array_equal(a[i], b[0])
    assert np.isfinite(end.lam).all()
    assert len({float(stacked.sigma(np.full(8, 1.1))[i]) for i in range(8)}) == 3  # each arm its own sigma
    with pytest.raises(ValueError, match="one angle per arm"):
        stacked.sigma(q1[:3])
    first = surfaces[0]
    other = (Wall(normal=(0.0, -1.0), offset=-1.0) if isinstance(first, Wall) else Circle(radius=0.9, centre=(0.5, 0.3)))
    for odd in (other, Circle.paper(), Ellipse(axes=(1.5, 1.2), centre=(0.1, -0.1), angle=0.4)):
        assert not StackedModel.stackable(plants + [ConstrainedModel(ArmParams(), odd)])
    assert StackedModel.stackable([ConstrainedModel(ArmParams(), Circle.paper()), ConstrainedModel(ArmParams(m2=0.6))])


@pytest.mark.parametrize("name", ["paper circle", "offset circle", "wall", "slanted wall"])
def test_the_residual_kernel_gives_the_python_formulas_bits(name):
    model = ConstrainedModel(ArmParams(l2=0.75), SURFACES[name])
    rng = np.random.default_rng(12)
    q1, q2 = rng.uniform(-3, 3, 300), rng.uniform(-3, 3, 300)
    q1[0] = np.nan
    psi, scale = model.residual_and_force_scale(q1, q2)
    x, y = model.arm.forward_kinematics(q1, q2)
    gx, gy = model.surface.grad(x, y)
    assert np.array_equal(psi, model.surface.phi(x, y), equal_nan=True)
    assert np.array_equal(scale, np.sqrt(gx * gx + gy * gy), equal_nan=True)


# ------------------------------------------------------------------ the n-joint model
from crobot_gym.model import planar  # noqa: E402
from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel  # noqa: E402

PLANAR_SURFACES = {"table": Wall.table(1.5), "slanted wall": Wall(normal=(0.3, -1.0), offset=-1.4),
                   "ring": Circle(radius=1.2, centre=(0.2, 0.1))}  # fmt: skip


def _planar_states(model, n=60, seed=6):
    rng = np.random.default_rng(seed)
    q1 = np.column_stack([rng.uniform(0.7, 1.3, n), rng.uniform(-0.7, -0.2, n)])
    qd1 = rng.normal(0.0, 2.0, (n, 2))
    qd1[0], q1[1] = [1e200, -1e200], [np.nan, 0.1]
    q, qd = model.dependent_state(q1, qd1)
    return q1, qd1, q, qd, rng.normal(0.0, 20.0, (n, 3))


@pytest.mark.parametrize("name", list(PLANAR_SURFACES))
def test_the_n_joint_kernels_give_the_python_run_of_their_functions_bits(name):
    """The n-joint model's kernels are its per-arm functions compiled: the Python run of the same
    functions (what an ellipse or a user surface gets) gives the same bits."""
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), PLANAR_SURFACES[name])
    assert model._loops[2] is planar._forward_kernel
    with np.errstate(all="ignore"):
        q1, qd1, q, qd, u = _planar_states(model)
        args = model._arm_args
        compiled = [model._loops[0](*args, q, qd), model._loops[1](args[0], args[4], q1, qd1),
                    model._loops[2](*args, q1, qd1, u), (model._loops[3](args[0], args[4], q1),)]  # fmt: skip
        py = (*args[:4], model.surface)  # Python runs them with the surface itself
        terms, state, forward, sigma = planar._PYTHON_LOOPS
        python = [terms(*py, q, qd), state(py[0], py[4], q1, qd1), forward(*py, q1, qd1, u), (sigma(py[0], py[4], q1),)]
    for c, p in zip(compiled, python):
        for a, b in zip(c, p):
            assert np.array_equal(a, b, equal_nan=True), name
    assert np.isfinite(compiled[2][1]).sum() > 30  # most of the states reach the surface (the others give NaN)


@pytest.mark.parametrize("name", list(PLANAR_SURFACES))
def test_the_n_joint_period_and_residual_kernels_give_the_python_bits(name):
    """integrate_reduced's compiled period (rk4_period with planar_stage, arm by arm) against
    the RK4 in Python over the batch; the residual kernel against the NumPy formulas."""
    from crobot_gym.model.integrator import rk4_period

    model = PlanarConstrainedModel(PlanarArmParams.three_link(), PLANAR_SURFACES[name])
    with np.errstate(all="ignore"):
        q1, qd1, _, _, u = _planar_states(model, seed=13)
        t0 = np.random.default_rng(14).uniform(0, 2, len(q1))
        compiled = planar.integrate_reduced(model, q1, qd1, u, 0.002, 2, None, t0)
        stage = lambda data, t, x, v, cache, cached: (*model.forward(x, v, u, None, t), None)  # noqa: E731
        python = rk4_period(stage, None, q1, qd1, 0.002, 2, t0, None, False)[:3]
        q, _ = model.dependent_state(compiled[0], compiled[1])
        psi, scale = model.residual_and_force_scale(q)
        x, y = model.arm.forward_kinematics(q)
        gx, gy = model.surface.grad(x, y)
    for a, b in zip(compiled, python):
        assert np.array_equal(a, b, equal_nan=True), name
    assert np.isfinite(compiled[2]).sum() > 30
    assert np.array_equal(psi, model.surface.phi(x, y), equal_nan=True)
    assert np.array_equal(scale, np.sqrt(gx * gx + gy * gy), equal_nan=True)


@pytest.mark.parametrize("name", list(PLANAR_SURFACES))
def test_advance_reduced_gives_the_period_and_the_state_an_env_reads_there(name):
    """advance_reduced's one kernel call: the period's end, every joint's state and the residual
    there, the bits of integrate_reduced, dependent_state and residual_and_force_scale one by one;
    the same for rows passed as they are (a batch's contiguous arrays), for one arm of shape
    ``(k,)``, and through the Python RK4 (a plant torque)."""
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), PLANAR_SURFACES[name])
    with np.errstate(all="ignore"):
        q1, qd1, _, _, u = _planar_states(model, seed=15)
        t0 = np.random.default_rng(16).uniform(0, 2, len(q1))
        end = planar.advance_reduced(model, q1, qd1, u, 0.002, 2, None, t0)
        three = planar.integrate_reduced(model, q1, qd1, u, 0.002, 2, None, t0)
        q, qd = model.dependent_state(three[0], three[1])
        by_one = (*three, q, qd, *model.residual_and_force_scale(q))
        strided = planar.advance_reduced(model, q1[::-1][::-1], np.asfortranarray(qd1), u.tolist(), 0.002, 2, None, list(t0))
        one = planar.advance_reduced(model, q1[3], qd1[3], u[3], 0.002, 2, None, t0[3])
        torque = planar.advance_reduced(model, q1, qd1, u, 0.002, 2, lambda t, q, qd: (0.0, 0.0, 0.0), t0)
    assert isinstance(end, planar.PeriodEnd) and end.q.shape == (len(q1), 3) and end.psi.shape == (len(q1),)
    for field, a, b, c, d in zip(end._fields, end, by_one, strided, torque):
        for x in (b, c, d):
            assert np.array_equal(a, x, equal_nan=True), (name, field)
    for a, b in zip(one, end):
        assert np.array_equal(a, b[3], equal_nan=True)
    assert np.isfinite(end.psi).sum() > 20  # not all NaN (the states out of reach are)


def test_a_stacked_n_joint_model_gives_each_arm_its_own_plants_bits():
    """StackedPlanarModel: a family's plants (other masses, lengths, a moved table) in one call,
    each arm the bits of its own plant alone, through the compiled period and the Python RK4 (a
    plant torque), forward, dependent_state, sigma and the residual; a call with another number
    of arms than it stacks is refused."""
    from crobot_gym.model import Wall

    three = PlanarArmParams.three_link()
    plants = [PlanarConstrainedModel(three, Wall.table(1.5)),
              PlanarConstrainedModel(three.with_links(masses=(0.6, 0.5, 0.8)), Wall.table(1.495)),
              PlanarConstrainedModel(three.with_links(lengths=(1.1, 0.8, 0.6)), Wall.table(1.5))]  # fmt: skip
    index = np.array([0, 2, 1, 1, 0, 2, 2])
    stacked = planar.StackedPlanarModel(plants, index)
    rng = np.random.default_rng(17)
    q1 = np.column_stack([rng.uniform(0.8, 1.1, 7), rng.uniform(-0.6, -0.3, 7)])
    qd1, u, t0 = rng.normal(0, 0.5, (7, 2)), rng.normal(0, 5, (7, 3)), rng.uniform(0, 2, 7)
    torque = lambda t, q, qd: tuple(-0.1 * x for x in qd)  # noqa: E731
    with np.errstate(all="ignore"):
        for fn in (None, torque):
            end = planar.advance_reduced(stacked, q1, qd1, u, 0.002, 2, fn, t0)
            for i, m in enumerate(index):
                alone = planar.advance_reduced(plants[m], q1[i : i + 1], qd1[i : i + 1], u[i : i + 1], 0.002, 2, fn,
                                               t0[i : i + 1])  # fmt: skip
                for field, a, b in zip(end._fields, end, alone):
                    assert np.array_equal(a[i], b[0]), (fn, i, field)
        q = stacked.dependent_state(q1, qd1)[0]
        for i, m in enumerate(index):
            assert np.array_equal(stacked.forward(q1, qd1, u)[1][i], plants[m].forward(q1[i], qd1[i], u[i])[1])
            assert np.array_equal(stacked.sigma(q1)[i], plants[m].sigma(q1[i]))
            assert np.array_equal(stacked.residual_and_force_scale(q)[0][i], plants[m].residual_and_force_scale(q[i])[0])
    assert np.isfinite(end.lam).all()
    with pytest.raises(ValueError, match="one row per arm"):
        stacked.forward(q1[:3], qd1[:3], u[:3])
    assert not planar.StackedPlanarModel.stackable(plants + [PlanarConstrainedModel(three, planar_circle())])


def planar_circle():
    from crobot_gym.model import Circle

    return Circle(radius=1.3, centre=(0.0, 1.0))


@pytest.mark.parametrize("n", [2, 3, 4, 7])
def test_a_workspaces_views_are_distinct_arrays_of_its_memory(n):
    """Every array the n-joint functions write in a workspace is a view of it, of the shape the
    functions take, and no two share an element (the vectors are rows after the matrices, however
    many joints: a miscounted row would make two of them one)."""
    ws = planar.workspace.py_func(n)
    views = planar.workspace_views.py_func(ws)
    k = n - 1
    shapes = [(n,), (n,), (n, 2), (n, 2, n), (n, 2, n), (n, n), (n, n), (n,), (n,), (n,), (n,), (n, k), (n, k), (n, k),
              (n,), (k,), (n, k), (k, k), (k, k)]  # fmt: skip
    assert [v.shape for v in views] == shapes
    for a in views:
        assert any(np.shares_memory(a, w) for w in ws)
    for i, a in enumerate(views):
        for b in views[i + 1 :]:
            assert not np.shares_memory(a, b), (a.shape, b.shape)


@pytest.mark.parametrize("name", list(PLANAR_SURFACES))
def test_what_a_workspace_held_before_does_not_reach_the_results(name):
    """The batched loops' compiled functions (``*_rows``, without reference counts) given a
    workspace full of NaN write the bits of the kernels that make a new one: each ``*_into``
    function zeroes what it sums into."""
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), PLANAR_SURFACES[name])
    l, mass, rotor, g, surface = model._arm_args
    with np.errstate(all="ignore"):
        q1, qd1, q, qd, u = _planar_states(model)
        N = len(q1)

        def dirty():
            ws = planar.workspace.py_func(3)
            for a in ws:
                a.fill(np.nan)
            return ws

        qdd1, lam = np.full((N, 2), np.nan), np.full(N, np.nan)
        planar._forward_rows(l, mass, rotor, g, surface, q1, qd1, u, dirty(), qdd1, lam)
        terms = [np.full(x.shape, np.nan) for x in planar._terms_kernel(*model._arm_args, q, qd)]
        planar._terms_rows(l, mass, rotor, g, surface, q, qd, dirty(), *terms)
        state = np.full((N, 3), np.nan), np.full((N, 3), np.nan)
        planar._state_rows(l, surface, q1, qd1, dirty(), *state)
        res = np.full((2, N), np.nan)
        planar._residual_rows(l, surface, q, dirty(), res)
        fresh = [*planar._forward_kernel(*model._arm_args, q1, qd1, u), *planar._terms_kernel(*model._arm_args, q, qd),
                 *planar._state_kernel(l, surface, q1, qd1), planar._residual_kernel(l, surface, q)]  # fmt: skip
    for a, b in zip([qdd1, lam, *terms, *state, res], fresh):
        assert np.array_equal(a, b, equal_nan=True), name
    assert np.isfinite(lam).sum() > 30


@pytest.mark.parametrize("name", list(PLANAR_SURFACES))
def test_the_functions_of_one_arm_give_their_rows_of_the_batched_kernels(name):
    """forward_of, constrained_terms, manifold_state and arm_kinematics with arm_dynamics, the
    model's functions of one arm (each makes its own workspace), run by Python on one arm: the bits
    of that arm's rows of the compiled batched kernels."""
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), PLANAR_SURFACES[name])
    l, mass, rotor, g, _ = model._arm_args
    one = planar._python_twins(planar._ONE_ARM, tuple(getattr(planar, f).py_func for f in
                                                      ("forward_of", "constrained_terms", "manifold_state", "arm_kinematics",
                                                       "arm_dynamics")))  # fmt: skip
    forward_of, constrained_terms, manifold_state, arm_kinematics, arm_dynamics = one
    with np.errstate(all="ignore"):
        q1, qd1, q, qd, u = _planar_states(model)
        batch = (planar._forward_kernel(*model._arm_args, q1, qd1, u), planar._terms_kernel(*model._arm_args, q, qd),
                 planar._state_kernel(l, model._arm_args[4], q1, qd1), planar._arm_kernel(l[0], mass[0], rotor[0], g[0], q, qd))  # fmt: skip
        for i in range(0, len(q1), 7):
            kin = arm_kinematics(l[0], q[i])
            arm = (kin[2], kin[3], *arm_dynamics(l[0], mass[0], rotor[0], g[0], kin[0], kin[1], kin[3], qd[i]))
            alone = (forward_of(l[0], mass[0], rotor[0], g[0], model.surface, q1[i], qd1[i], u[i]),
                     constrained_terms(l[0], mass[0], rotor[0], g[0], model.surface, q[i], qd[i]),
                     manifold_state(l[0], model.surface, q1[i], qd1[i]), arm)  # fmt: skip
            for rows, values in zip(batch, alone):
                for a, b in zip(rows, values):
                    assert np.array_equal(a[i], b, equal_nan=True), (name, i)


def test_the_batched_loops_run_without_reference_counts():
    """The n-joint model's loops over a batch's arms (the RK4 stage's among them) are compiled
    uncounted (docs/speed.md: the counts were a third of the three-link period's time)."""
    for name in ("_arm_rows", "_terms_rows", "_state_rows", "_forward_rows", "_sigma_rows", "_residual_rows"):
        assert getattr(planar, name).targetoptions.get("_nrt") is False, name
    assert planar._forward_kernel.targetoptions.get("_nrt", True) is True  # the loops that make the outputs count


def test_an_ellipse_runs_the_n_joint_functions_in_python():
    from crobot_gym.model import Ellipse

    model = PlanarConstrainedModel(PlanarArmParams.three_link(), Ellipse(axes=(1.6, 1.3)))
    assert model._loops is planar._PYTHON_LOOPS
    qdd1, lam = model.forward(np.array([[1.0, -0.4]]), np.zeros((1, 2)), np.zeros((1, 3)))
    assert qdd1.shape == (1, 2) and lam.shape == (1,) and np.isfinite(qdd1).all() and np.isfinite(lam).all()


def test_the_small_solve_matches_numpy_and_gives_inf_not_an_exception_when_singular():
    rng = np.random.default_rng(7)
    for k in (1, 2, 3, 5):
        A, b = rng.normal(size=(k, k)) + k * np.eye(k), rng.normal(size=k)
        np.testing.assert_allclose(planar.solve_into(A, b, np.empty((k, k)), np.empty(k)), np.linalg.solve(A, b), rtol=1e-12,
                                   atol=1e-12)  # fmt: skip
    with np.errstate(all="ignore"):
        x = planar.solve_into(np.zeros((2, 2)), np.ones(2), np.empty((2, 2)), np.empty(2))
    assert not np.isfinite(x).all()


def test_compile_kernels_compiles_the_one_version_of_each_kernel_the_package_calls():
    """Each kernel has one compiled version (the methods pass contiguous, writable float64
    arrays: a strided or read-only array would compile another), and compile_kernels compiles
    it: episodes of every env and engine add none (what the suite's warm-up relies on)."""
    import gymnasium as gym

    from crobot_gym import perturbations
    from crobot_gym.evaluation import evaluate
    from crobot_gym.model import compile_kernels, constrained, surfaces
    from crobot_gym.perturbations import compiled, runtime

    def versions():
        return {f"{m.__name__}.{n}": len(f.signatures) for m in (constrained, planar, surfaces, compiled, runtime)
                for n, f in vars(m).items() if hasattr(f, "signatures") and hasattr(f, "py_func")}  # fmt: skip

    compile_kernels()
    perturbations.compile_kernels()
    before = versions()
    # (a function a cached kernel calls is loaded with it: 0)
    assert before and max(before.values()) == 1
    with np.errstate(all="ignore"):
        for engine in ("batched", "serial"):
            evaluate(["computed_torque", "regressor_adaptive"], ["test_hard", "wall:test_hard", "wall3:test_hard"], seeds=[0],
                     env_kwargs={"duration": 0.01}, engine=engine)  # fmt: skip
        for env_id in ("ConstrainedArm-v1", "ConstrainedArmOffsetCircle-v1", "ConstrainedArm3Wall-v1"):
            env, vec = gym.make(env_id), gym.make_vec(env_id, num_envs=3)
            env.reset(seed=0), vec.reset(seed=0)
            env.step(env.action_space.sample()), vec.step(vec.action_space.sample())
    assert versions() == before


IMPORT_PROBE = """
import sys, crobot_gym, crobot_gym.cli
from crobot_gym.model import constrained, planar, surfaces
from crobot_gym.perturbations import compiled, runtime
loaded = [f"{m.__name__}.{n}" for m in (constrained, planar, surfaces, compiled, runtime)
          for n, f in vars(m).items() if hasattr(f, "py_func") and f.signatures]
print(loaded, compiled._no_sequences.cache_info().currsize)
"""


def test_importing_the_package_loads_no_kernel_and_makes_no_typed_list():
    """Importing crobot_gym (and the CLI) loads no kernel: the first costs 0.3-0.5 s of numba's
    start-up, which a process that runs no episode (``--help``, ``--list``, crobot-report) would
    pay for nothing. The three-link task's reach check runs in Python until the kernel is loaded,
    and the empty noise list is made at its first use."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", IMPORT_PROBE], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["[]", "0"], out


ALARM_PROBE = """
import signal, sys, time
from pathlib import Path
from crobot_gym.model import _jit
{setup}
def interrupt(s, f):
    raise KeyboardInterrupt

signal.signal(signal.SIGALRM, interrupt)
t0 = time.perf_counter()
signal.setitimer(signal.ITIMER_REAL, float(sys.argv[1]))
try:
    {call}
    time.sleep(2.0)  # a signal that came after the call ends this sleep
    print("not interrupted")
except KeyboardInterrupt:
    print("interrupted", f"{{time.perf_counter() - t0:.3f}}", bool({kernel}.signatures))
"""
#: SIGALRM ``argv[1]`` s into numba's start-up: interrupted, and ``True`` if its kernel is loaded.
START_PROBE = ALARM_PROBE.format(setup="", call="_jit.start()", kernel="_jit._start_kernel")
#: SIGALRM ``argv[1]`` s into a new kernel's compiling (a module written in ``argv[2]``), numba started.
LOAD_PROBE = ALARM_PROBE.format(setup="""
_jit.start()  # numba's own start-up first: what is timed is one kernel's compiling
sys.path.insert(0, sys.argv[2])
Path(sys.argv[2], "probe_kernel.py").write_text(
    "import numpy as np\\nfrom crobot_gym.model._jit import kernel\\n"
    "@kernel\\ndef probe(x):\\n    return np.cos(x).sum() + np.sin(x).prod()\\n")
from probe_kernel import probe
""", call='probe(__import__("numpy").ones(3))', kernel="probe")


def _assert_interrupted_once_loaded(*args: str) -> None:
    """Run an alarm probe: it was interrupted, and only after its kernel was loaded."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", *args], capture_output=True, text=True, check=False, timeout=120)
    words = out.stdout.split()
    assert out.returncode == 0 and words[:1] == ["interrupted"], (out.stdout, out.stderr[-2000:])
    assert words[2] == "True", f"interrupted {words[1]} s in, before the kernel was loaded"


@pytest.mark.parametrize("delay", [0.05, 0.15])
def test_a_signal_while_numba_starts_is_an_interrupt_once_it_has_started(delay):
    """A signal while numba starts (``crobot_gym.model._jit.start``: its runtime compiled by LLVM,
    and the loading of the first kernel, which calls back into Python) waits until the start-up
    is done: the interrupt comes then, with the kernel loaded. Before, its handler ran inside the
    start-up, which it broke off with the kernel not loaded (here, a ``SIGALRM`` 50 or 150 ms in:
    the start-up takes 0.3-0.5 s, and the alarm must not fall before ``unsignalled`` has swapped
    the handlers, a few us after it is set), or inside one of LLVM's callbacks, where it was
    printed and lost."""
    _assert_interrupted_once_loaded(START_PROBE, str(delay))


def test_a_signal_while_a_kernel_compiles_or_loads_is_an_interrupt_once_it_is_loaded(tmp_path):
    """A signal while a kernel compiles or loads from numba's cache at its first call (LLVM's
    calls) waits until the kernel is loaded: the interrupt comes then, before the kernel runs.
    Before, its handler ran inside numba and LLVM, which it broke off with the kernel not loaded
    (here: a ``SIGALRM`` 20 ms into a new kernel's compiling, which takes 0.1 s or more); in a
    signalled ``crobot-eval``, a Ctrl-C raised inside llvmlite and the process died of a
    segmentation fault."""
    _assert_interrupted_once_loaded(LOAD_PROBE, "0.02", str(tmp_path))


# ------------------------------------------------------------------ the step's rules
def test_the_step_outcome_kernel_gives_the_single_envs_rules_bits():
    """envs.task.step_outcome (reward_of and termination_of compiled over a batch, with the infos
    computed from them) against the same rules run by Python on one arm's floats, as the single
    env runs them: every reward term, the reward and the info values bit for bit and every
    termination code, across the bounds, with non-finite arms; the truncation at the horizon and
    at a step limit."""
    from crobot_gym.envs.task import OUTCOME_ROWS, make_task, reward_terms, step_info, step_outcome, termination_code

    task = make_task(scenario="paper")
    rng = np.random.default_rng(15)
    n = 500
    e_m = rng.normal(0.0, task.max_tracking_error, n)
    lam, lam_d, scale = rng.normal(0.0, 30.0, n), rng.normal(0.0, 30.0, n), rng.uniform(0.5, 3.0, n)
    u = rng.normal(0.0, task.torque_limit, (n, 2))
    speed = np.abs(rng.normal(0.0, task.max_joint_speed, n))
    finite = rng.random(n) > 0.1
    k = rng.integers(task.n_steps - 3, task.n_steps + 2, n)
    speed[:3], e_m[3:5] = task.max_joint_speed, [task.max_tracking_error, -task.max_tracking_error]  # on the bounds
    e_m[5], u[5], lam[5], lam_d[5] = 0.0, 0.0, 1.0, 1.0  # every term -0.0: the reward +0.0, as the single env sums it
    e_lam = lam - lam_d
    out = step_outcome(task, e_m, lam, lam_d, scale, u, finite, speed, k)
    rows = dict(zip(OUTCOME_ROWS, out.rows))
    for i in range(n):
        one = reward_terms(task.reward_weights, task.dt, float(e_m[i]), float(lam[i] - lam_d[i]), float(u[i, 0]),
                           float(u[i, 1]))  # fmt: skip
        assert (rows["reward_tracking"][i], rows["reward_force"][i], rows["reward_torque"][i]) == one, i
        reward = one[0] + one[1] + one[2] + 0.0
        assert rows["reward"][i] == reward and math.copysign(1.0, rows["reward"][i]) == math.copysign(1.0, reward), i
        code = termination_code(bool(finite[i]), float(e_m[i]), float(speed[i]), task.max_tracking_error,
                                task.max_joint_speed)  # fmt: skip
        assert out.code[i] == code and out.terminated[i] == (code != 0), i
        assert out.truncated[i] == (code == 0 and k[i] >= task.n_steps), i
        info = step_info(int(k[i]) * task.dt, float(e_m[i]), float(e_lam[i]), float(lam[i]), float(lam_d[i]),
                         float(scale[i]), None, None, None, None, {}, one + (0.0,), None)  # fmt: skip
        for key in ("t", "tracking_error", "tracking_error_deg", "force_error", "lambda_d", "normal_force",
                    "normal_force_d", "reward_termination"):  # fmt: skip
            assert rows[key][i] == info[key], (i, key)
    assert rows["reward"][5] == 0.0 and math.copysign(1.0, rows["reward"][5]) == 1.0
    assert set(out.code.tolist()) == {0, 1, 2, 3}  # every rule fired somewhere
    assert 0 < out.truncated.sum() < n
    arrays = termination_code(finite, e_m, speed, task.max_tracking_error, task.max_joint_speed)
    assert np.array_equal(arrays, out.code)
    limited = step_outcome(task, e_m, lam, lam_d, scale, u, finite, speed, k, max_episode_steps=task.n_steps - 2)
    assert np.array_equal(limited.truncated, k >= task.n_steps - 2)  # as TimeLimit: terminated or not


# ------------------------------------------------------------------ the plant torques' period
def test_numpys_own_tanh_loop_is_found_and_checked(monkeypatch):
    """The friction's tanh in the kernels is NumPy's own loop, by its address in the ufunc's table
    (crobot_gym.model._ufunc): found here (CPython, 64 bits), and giving np.tanh's bits on
    arguments the probe did not see; a ufunc of two arguments, or a loop it lacks, gives 0 (the
    kernels then call np.tanh back in Python), as does a debug build of CPython (whose objects' header
    is longer), and a loop that gives other bits fails the probe."""
    from crobot_gym.model._ufunc import _gives_the_ufuncs_bits, _probe, loop_of

    address = loop_of(np.tanh)
    assert address != 0
    x = np.random.default_rng(3).normal(0.0, 10.0, (3, 1001))
    out = np.empty_like(x)
    _probe(address, x, out)
    assert out.tobytes() == np.tanh(x).tobytes()
    assert loop_of(np.add, "dd->d") == 0 and loop_of(np.tanh, "q->q") == 0
    sin = loop_of(np.sin)
    assert sin not in (0, address) and not _gives_the_ufuncs_bits(np.tanh, sin)
    import sys

    monkeypatch.setattr(sys, "gettotalrefcount", lambda: 0, raising=False)  # a debug build: other offsets
    assert loop_of.__wrapped__(np.tanh) == 0


TANH_PATHS = [("ConstrainedArm-v1", "loop"), ("ConstrainedArmWall-v1", "loop"), ("ConstrainedArmOffsetCircle-v1", "loop"),
              ("ConstrainedArm3Wall-v1", "loop"), ("ConstrainedArmWall-v1", "objmode"), ("ConstrainedArm3Wall-v1", "objmode")]


@pytest.mark.parametrize("env_id, tanh", TANH_PATHS)
def test_the_compiled_torque_period_gives_the_python_integrations_bits(env_id, tanh, monkeypatch):
    """A control period under the test family's plant torques in one compiled call
    (crobot_gym.perturbations.compiled, the stacked torques' ``period``) against the integrator
    run by Python with the same torque function (``rk4_period`` of ``_torque_stage``, what a
    function without a plan gets): the end state and the terms bit for bit, at 600 periods of
    random states, torques and start times (half inside test_hard's pulses), with and without
    the last period's terms; every member's arms (friction, step, pulses and noise, in each
    member's order) on a circle centred on joint 1, a wall and an off-centre circle, and the
    three-link arm's family on its table (the n-joint model's period). The friction's tanh both
    ways: NumPy's loop called from the kernel, and np.tanh called back in Python (where the loop
    is not had)."""
    import gymnasium as gym

    from crobot_gym.perturbations import compiled

    if tanh == "objmode":
        monkeypatch.setattr(compiled, "tanh_loop", lambda: 0)

    env = gym.make_vec(env_id, num_envs=8, scenario="test", arm_members=np.arange(8) % 4).unwrapped
    env.reset(seed=5)
    live = env._all_arms
    groups = list(env._groups(live))
    model, fn = env._stacked_model(live), env._stacked_torques(live, groups)
    joints = env.n_joints
    assert fn.planar_period is not None and (joints == 3 or fn.period is not None)
    python = lambda t, q, qd: fn(t, q, qd)  # noqa: E731 - the same torques without the plan: the Python integration
    pulses = next(r for r in env._perts[3].torques if type(r).__name__ == "_Impulse")
    rng = np.random.default_rng(11)
    starts = pulses.start[groups[3][1]].ravel()
    inside = (rng.choice(starts, 300) + rng.uniform(0.0, pulses.p.width, 300)) / env.dt
    steps = np.concatenate([rng.integers(0, env.n_steps, 300), inside.astype(int)])
    terms = None
    for k in steps:
        q1, qd1 = env.q1 + rng.normal(0.0, 0.05, env.q1.shape), rng.normal(0.0, 1.5, env.q1.shape)
        u = rng.normal(0.0, 20.0, (8, joints))
        t0 = np.full(8, k * env.dt)
        got, got_terms = model.advance(q1, qd1, u, env.dt, env.n_substeps, fn, t0, terms)
        want, want_terms = model.advance(q1, qd1, u, env.dt, env.n_substeps, python, t0, terms)
        for a, b in zip(got, want):
            assert np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64)), k
        if joints == 2:  # (the n-joint model carries no terms)
            assert np.array_equal(np.asarray(got_terms).view(np.int64), np.asarray(want_terms).view(np.int64)), k
        terms = got_terms if rng.random() < 0.5 else None
    if joints == 3:
        assert len(compiled._planar_torque_period_kernel.signatures) == 1  # it ran the compiled period


@pytest.mark.parametrize("tanh", ["loop", "objmode"])
def test_a_signal_during_the_torque_period_is_an_interrupt_after_it(tanh, monkeypatch):
    """Python code runs during a period kernel's call: numba's reading of its arguments, and
    np.tanh called back (numba's objmode) where NumPy's loop is not had. A pending signal
    handler would run there, and its KeyboardInterrupt came out of the kernel as a SystemError
    or a TypeError ("add_friction expected 1 argument, got 0"; crobot-eval, signalled, then
    printed a traceback instead of saving what was done). The kernel runs with the signals held,
    so the handler runs as it returns: a signal 2 ms into a period of 20 000 arms is a
    KeyboardInterrupt, and the model's state is untouched (the period did not return)."""
    import signal

    from crobot_gym.perturbations import EpisodePerturbations, compiled, specs, stacked_torque_fn

    if tanh == "objmode":
        monkeypatch.setattr(compiled, "tanh_loop", lambda: 0)

    n = 20_000
    perts = EpisodePerturbations([specs.JointFriction()], n)
    arms = np.arange(n)
    fn = stacked_torque_fn([(perts, arms, arms)], n)
    model = ConstrainedModel(ArmParams(), Wall())
    x = np.full(n, 0.9)
    fn.period(model, x, x, x, x, 0.002, 2, x, None)  # loaded, and timed below
    t0 = time.perf_counter()
    fn.period(model, x, x, x, x, 0.002, 2, x, None)
    assert time.perf_counter() - t0 > 0.004, "the period is too short for the signal to fall inside it"

    def interrupt(*_):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            signal.setitimer(signal.ITIMER_REAL, 0.002)
            fn.period(model, x, x, x, x, 0.002, 2, x, None)
            time.sleep(1.0)  # (never reached: the handler ran as the period returned)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def test_the_batch_torque_clip_gives_numpys_values_and_says_whether_every_torque_is_finite():
    """envs.task.clip_batch (the batched env's compiled clip) against the NumPy expressions it
    replaced, ``np.minimum(np.maximum(u, -limit), limit)`` and ``(command != u).any(-1)``, bit for
    bit: -0.0 stays -0.0, NaN stays NaN, inf is clipped; and its flag is ``np.isfinite(u).all()``."""
    from crobot_gym.envs.task import clip_batch, clip_command

    rng = np.random.default_rng(4)
    u = rng.normal(0.0, 30.0, (400, 3))
    u[:5] = [[-0.0, 0.0, 20.0], [-20.0, 20.0000001, -20.0000001], [np.inf, -np.inf, 0.0], [np.nan, 1.0, 2.0],
             [-np.nan, np.nan, -0.0]]  # fmt: skip
    for x, finite in ((u, False), (u[5:], True)):
        command, saturated, flag = clip_batch(x, 20.0)
        want = np.minimum(np.maximum(x, -20.0), 20.0)
        assert np.array_equal(command.view(np.int64), want.view(np.int64)) and flag is finite
        assert np.array_equal(saturated, (want != x).any(axis=-1))
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(clip_command(x, 20.0), (want, saturated)))


def test_the_torque_period_takes_only_arms_its_plan_and_model_both_have():
    """The compiled period reads its arrays unchecked (numba does not check bounds): arms that the
    plan's and the model's rows do not both cover give None (the caller integrates in Python)."""
    import gymnasium as gym

    env = gym.make_vec("ConstrainedArm-v1", num_envs=8, scenario="test", arm_members=np.arange(8) % 4).unwrapped
    env.reset(seed=5)
    live = env._all_arms
    fn = env._stacked_torques(live, list(env._groups(live)))
    fewer = StackedModel(env.plants, np.arange(4))  # four arms' rows for a plan of eight
    x = np.full(8, 0.9)
    assert fn.period(fewer, x, x, x, x, env.dt, env.n_substeps, x, None) is None
    assert fn.period(env._stacked_model(live), x[:4], x[:4], x[:4], x[:4], env.dt, env.n_substeps, x[:4], None) is None
    assert fn.period(env._stacked_model(live), x, x, x, x, env.dt, env.n_substeps, x, None) is not None
