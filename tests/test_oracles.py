"""Independent oracles: each quantity recomputed another way than the code computes it.

- skew symmetry of ``D' - 2C`` with ``D'`` by finite differences of ``D``;
- the reduced model (the analytic backend) against the full DAE written from scratch, on the
  paper's circle and on one whose centre is off joint 1 (``L(q1)`` varies);
- the reward recomputed from the observation and the action with the documented formula.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import crobot_gym  # noqa: F401
from crobot_gym.envs.analytic import AnalyticBackend
from crobot_gym.model import ArmParams, Circle, ConstrainedModel
from crobot_gym.model.surfaces import Ellipse, Wall

PAPER = ConstrainedModel(ArmParams.paper())
OFFSET = ConstrainedModel(ArmParams.paper(), Circle(radius=0.9, centre=(0.6, 0.3)))
MODELS = {
    "paper": PAPER,
    "offset_circle": OFFSET,
    "oblique_wall": ConstrainedModel(ArmParams.paper(), Wall(normal=(-1.0, -0.5), offset=-1.1)),
    "ellipse": ConstrainedModel(ArmParams.paper(), Ellipse(axes=(1.5, 1.1), centre=(0.2, 0.1), angle=0.4)),
}


def test_skew_symmetry_with_D_dot_by_finite_differences():
    """D' - 2C is skew symmetric, with D' by central differences of D along q' (not the model's
    own D', nor anything built from its Coriolis factor). Tolerance 1e-6: the quotient's error at
    h = 1e-5 is ~h^2 |D'''| < 1e-8 here; a wrong C (say F12 with sin q1) breaks it by ~1."""
    rng = np.random.default_rng(0)
    arm = PAPER.arm
    q, qd = rng.uniform(-np.pi, np.pi, (200, 2)), rng.uniform(-5, 5, (200, 2))
    h = 1e-5
    D_dot = (arm.inertia_matrix(q + h * qd) - arm.inertia_matrix(q - h * qd)) / (2 * h)
    assert_allclose(arm.inertia_dot_matrix(q, qd), D_dot, atol=1e-6)  # the model's own D' agrees
    N = D_dot - 2 * arm.coriolis_matrix(q, qd)
    assert_allclose(N + np.swapaxes(N, -1, -2), 0.0, atol=1e-6)
    x = rng.normal(size=(200, 2))
    assert_allclose(np.einsum("ni,nij,nj->n", x, N, x), 0.0, atol=1e-6)  # x^T (D' - 2C) x = 0
    assert np.abs(N).max() > 0.1  # N is not zero: the check has something to check


def _dae_rhs(model, q, qd, u, alpha=50.0):
    """The full DAE (1)-(2) in joint space: D q'' + C q' + G = u + J^T lambda, with
    J q'' = -q'^T H q' - 2 alpha J q' - alpha^2 psi (Baumgarte-stabilised). J and the curvature
    term q'^T H q' come from central differences of psi(q) alone. Returns (q'', lambda)."""
    arm = model.arm

    def psi(qq):
        return float(model.psi(qq[0], qq[1]))

    h, hk = 1e-5, 1e-4
    J = np.array([(psi(q + h * e) - psi(q - h * e)) / (2 * h) for e in np.eye(2)])
    curv = (psi(q + hk * qd) - 2 * psi(q) + psi(q - hk * qd)) / hk**2
    D, C, G = arm.inertia_matrix(q), arm.coriolis_matrix(q, qd), arm.gravity_vector(q)
    kkt = np.block([[D, -J[:, None]], [J[None, :], np.zeros((1, 1))]])
    rhs = np.concatenate([u - C @ qd - G, [-curv - 2 * alpha * (J @ qd) - alpha**2 * psi(q)]])
    sol = np.linalg.solve(kkt, rhs)
    return sol[:2], sol[2]


@pytest.mark.parametrize("name", MODELS)
def test_reduced_model_follows_the_full_dae(name):
    """The reduced model on the manifold (the analytic backend) against the full two-joint DAE
    integrated in joint space (RK4 at 0.1 ms), under the same torques held over 2 ms periods, for
    0.3 s. Off the paper's circle L(q1) varies, so a wrong L', sigma or Hessian term (the ellipse
    and the off-centre circle have one; the wall's is zero) moves q1 by far more than the
    tolerances (1e-6 rad, 1e-5 rad/s, 1e-4 N/m); the measured gap is ~1e-9."""
    model = MODELS[name]
    lo, hi = model.surface.reachable_range(model.params)
    q1_0 = {"paper": -1.2, "offset_circle": 0.3}.get(name, (lo + hi) / 2)
    assert math.isfinite(model.sigma(q1_0))
    qd1_0 = 0.8
    backend = AnalyticBackend(model, control_period=0.002, n_substeps=20)
    backend.reset(q1_0, qd1_0)
    h = 1e-6
    q = np.array([q1_0, model.sigma(q1_0)])
    qd = np.array([qd1_0, (model.sigma(q1_0 + h) - model.sigma(q1_0 - h)) / (2 * h) * qd1_0])
    dt, sub = 0.002, 20
    hh = dt / sub
    worst = 0.0
    for k in range(150):
        u = np.array([5.0 * math.sin(20 * k * dt), 2.0 + 3.0 * math.cos(15 * k * dt)])
        lam_reduced = backend.step(*u)
        for _ in range(sub):  # RK4 on (q, q')
            k1q, k1v = qd, _dae_rhs(model, q, qd, u)[0]
            k2q, k2v = qd + hh / 2 * k1v, _dae_rhs(model, q + hh / 2 * k1q, qd + hh / 2 * k1v, u)[0]
            k3q, k3v = qd + hh / 2 * k2v, _dae_rhs(model, q + hh / 2 * k2q, qd + hh / 2 * k2v, u)[0]
            k4q, k4v = qd + hh * k3v, _dae_rhs(model, q + hh * k3q, qd + hh * k3v, u)[0]
            q = q + hh / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        lam_dae = _dae_rhs(model, q, qd, u)[1]
        assert_allclose(backend.q, q, atol=1e-6)
        assert_allclose(backend.joint_state()[2:], qd, atol=1e-5)
        assert lam_reduced == pytest.approx(lam_dae, abs=1e-4)
        worst = max(worst, abs(backend.q[0] - q[0]))
    assert abs(q[0] - q1_0) > 0.05  # the arm moved along the surface
    if name != "paper":
        _, L = model.constraint_matrices(q[None])
        assert abs(L[0, 1, 0]) > 0.1  # L is not [1 0]^T: the general machinery was exercised


@pytest.mark.parametrize("scenario", ["paper", "nominal"])
def test_reward_from_the_observation_with_the_documented_formula(scenario):
    """r = -dt (e_m^2 [deg^2] + e_lambda^2 [(N/m)^2] + 1e-4 |u|^2) (docs/environment.md, "Reward"), computed
    from the observation after the step (q1 - q1d, lambda - lambda_d: exact sensors here) and the
    action, not from the env's info. Tolerance 1e-9 relative: floating-point order only. The
    tracking term in rad^2 would be off by (180/pi)^2 = 3283 times."""
    env = gym.make("ConstrainedArm-v1", scenario=scenario)
    dt = env.unwrapped.dt
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    from baselines import fixed_vsc

    ctrl = fixed_vsc(env.unwrapped.control_context)
    terms = np.zeros(3)
    for _ in range(400):
        a = ctrl(obs) + rng.uniform(-3, 3, 2)
        obs, r, terminated, truncated, _ = env.step(a)
        e_m, e_lam = math.degrees(obs[0] - obs[5]), obs[4] - obs[8]
        parts = np.array([e_m**2, e_lam**2, 1e-4 * float(a @ a)])
        assert r == pytest.approx(-dt * parts.sum(), rel=1e-9, abs=1e-15)
        terms += parts
        assert not (terminated or truncated)
    assert np.all(terms > 0)  # every term was exercised
