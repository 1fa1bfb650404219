"""Physics properties of the model, with stated tolerances."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from crobot_gym.envs.analytic import AnalyticBackend
from crobot_gym.model import ArmParams, Circle, ConstrainedModel

PAPER = ConstrainedModel(ArmParams.paper())
# An off-centre circle makes q2 = sigma(q1) vary and L != [1 0]^T: the general machinery.
OFFSET = ConstrainedModel(ArmParams.paper(), Circle(radius=0.9, centre=(0.6, 0.3)))
MODELS = {"paper": PAPER, "offset_circle": OFFSET}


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
    # sigma puts the end-effector on the circle, measured in Cartesian space (not through psi);
    # Property 5 (J L = 0) is checked where it can fail: tests/test_oracles.py, reduced model vs DAE
    x, y = model.arm.forward_kinematics(q1, model.sigma(q1))
    assert_allclose(np.hypot(x - model.surface.centre[0], y - model.surface.centre[1]), model.surface.radius, atol=1e-12)


def test_offset_circle_has_nontrivial_L():
    q1 = np.array([0.2, 0.5])
    _, L = OFFSET.constraint_matrices(np.stack([q1, OFFSET.sigma(q1)], -1))
    assert np.all(np.abs(L[:, 1, 0]) > 1e-2)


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
    q1 = reachable_q1(model, np.random.default_rng(5), 1)[0]
    backend = AnalyticBackend(model, control_period=0.002, n_substeps=2)
    backend.reset(q1, 1.5)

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
