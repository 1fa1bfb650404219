"""The paper's model and controllers for n joints (crobot_gym.model.planar): the two-link arm as an
instance of the general form (to 1e-12), the three-link arm's physics, and every controller on a
three-link arm pressing on a wall (two free joints), in the general form the paper states."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

import crobot_gym  # noqa: F401
from baselines import CONTROLLERS
from crobot_gym.model import ArmParams, Circle, ConstrainedModel, Ellipse, Wall, wrap_angle
from crobot_gym.model.planar import PlanarArm, PlanarArmParams, PlanarConstrainedModel
from crobot_gym.policy import ControlContext, observation_size

SURFACES = {"paper": Circle.paper(), "offset_circle": Circle(0.9, (0.6, 0.3)), "table": Wall.table(1.2),
            "ellipse": Ellipse((1.5, 1.1), (0.2, 0.1), 0.4)}  # fmt: skip
THREE = PlanarArmParams.three_link()
TABLE3 = Wall.table(1.5)


def _free_states(surface, rng, size, arm=ArmParams.paper()):
    lo, hi = surface.reachable_range(arm)
    if hi - lo > 6:
        return rng.uniform(-3, 3, size)
    return rng.uniform(lo + 0.2, hi - 0.2, size)


@pytest.mark.parametrize("name", SURFACES)
def test_the_two_link_arm_is_an_instance_of_the_general_form(name):
    """D, G, J, L, L', B q', B1 q1', sigma and the forward dynamics of the general form equal the
    paper's entry-by-entry two-link model to 1e-12 (B itself is another factorisation of the
    Coriolis torque: only B q' must agree, and it does)."""
    surface, arm = SURFACES[name], ArmParams.paper()
    a, b = ConstrainedModel(arm, surface), PlanarConstrainedModel(arm, surface)
    assert (b.n, b.k, b.m) == (2, 1, 1)
    rng = np.random.default_rng(0)
    q1 = _free_states(surface, rng, 60)
    q2 = a.sigma(q1)
    assert_allclose(wrap_angle(b.sigma(q1[:, None]) - q2), 0.0, atol=1e-12)
    q, qd = np.stack([q1, q2], -1), rng.normal(size=(60, 2))
    ta, tb = a.terms_at(q, qd), b.terms_at(q, qd)
    for key in ("D", "G", "J", "L", "L_dot"):
        assert_allclose(getattr(tb, key), getattr(ta, key), atol=1e-12, err_msg=key)
    assert_allclose(np.einsum("nij,nj->ni", tb.B, qd), np.einsum("nij,nj->ni", ta.B, qd), atol=1e-12)
    assert_allclose(tb.B1[..., 0] * qd[:, :1], ta.B1[..., 0] * qd[:, :1], atol=1e-12)
    u = rng.normal(size=(60, 2)) * 10
    qdd_a, lam_a = a.forward(q1, qd[:, 0], u[:, 0], u[:, 1])
    qdd_b, lam_b = b.forward(q1[:, None], qd[:, :1], u)
    assert_allclose(qdd_b[:, 0], qdd_a, rtol=1e-12, atol=1e-11)
    assert_allclose(lam_b, lam_a, rtol=1e-12, atol=1e-11)


@pytest.mark.parametrize("params", [PlanarArmParams.from_two_link(ArmParams.paper()), THREE], ids=["n2", "n3"])
def test_regressor_is_linear_in_the_masses_and_rotors(params):
    arm = PlanarArm(params.__class__(params.lengths, params.masses, params.g, tuple(0.1 * (i + 1) for i in range(params.n))))
    rng = np.random.default_rng(1)
    q, qd, v, a = (rng.normal(size=(40, arm.n)) for _ in range(4))
    lhs = np.einsum("nij,j->ni", arm.regressor(q, qd, v, a), arm.theta())
    rhs = np.einsum("nij,nj->ni", arm.inertia_matrix(q), a) + np.einsum("nij,nj->ni", arm.coriolis_matrix(q, qd), v) + arm.gravity_vector(q)
    assert_allclose(lhs, rhs, atol=1e-12)


def test_three_link_skew_symmetry_and_gravity_from_the_potential():
    """D' - 2B skew with D' by central differences; G the gradient of the potential (1e-6)."""
    arm = PlanarArm(THREE)
    rng = np.random.default_rng(2)
    q, qd = rng.uniform(-np.pi, np.pi, (50, 3)), rng.uniform(-3, 3, (50, 3))
    h = 1e-5
    D_dot = (arm.inertia_matrix(q + h * qd) - arm.inertia_matrix(q - h * qd)) / (2 * h)
    N = D_dot - 2 * arm.coriolis_matrix(q, qd)
    assert_allclose(N + np.swapaxes(N, -1, -2), 0.0, atol=1e-6)
    assert np.abs(N).max() > 0.1
    G_fd = np.stack([(arm.potential_energy(q + h * e) - arm.potential_energy(q - h * e)) / (2 * h) for e in np.eye(3)], -1)
    assert_allclose(arm.gravity_vector(q), G_fd, atol=1e-6)
    assert np.all(np.linalg.eigvalsh(arm.inertia_matrix(q)) > 0)


def test_three_link_reduced_model_against_the_full_dae():
    """On the table, with two free joints: J L = 0, L = d sigma/d q1 (finite differences), and
    the reduced q1'' and lambda equal the KKT solution of the full DAE with J' by central
    differences of J along q' (1e-6)."""
    model = PlanarConstrainedModel(THREE, TABLE3)
    rng = np.random.default_rng(3)
    q1 = np.stack([np.radians(rng.uniform(55, 80, 30)), np.radians(rng.uniform(-35, -25, 30))], -1)
    q = model.full(q1)
    assert np.all(np.isfinite(q))
    J, L = model.constraint_matrices(q)
    assert_allclose(J @ L, 0.0, atol=1e-12)
    h = 1e-6
    for c in range(2):
        e = np.zeros(2)
        e[c] = h
        dsig = (model.sigma(q1 + e) - model.sigma(q1 - e)) / (2 * h)
        assert_allclose(L[:, 2, c], dsig, atol=1e-6)
    qd1, u = rng.normal(size=(30, 2)), rng.normal(size=(30, 3)) * 10
    qdd1, lam = model.forward(q1, qd1, u)
    for i in range(30):
        qd = L[i] @ qd1[i]
        t = model.terms_at(q[i], qd)
        Jp, _ = model.constraint_matrices(q[i] + 1e-6 * qd)
        Jm, _ = model.constraint_matrices(q[i] - 1e-6 * qd)
        Jd = (Jp - Jm) / 2e-6
        kkt = np.block([[t.D, -J[i].T], [J[i], np.zeros((1, 1))]])
        sol = np.linalg.solve(kkt, np.concatenate([u[i] - t.B @ qd - t.G, -Jd @ qd]))
        assert_allclose(sol[:2], qdd1[i], rtol=1e-6, atol=1e-6)
        assert sol[3] == pytest.approx(lam[i], rel=1e-6, abs=1e-6)
        assert_allclose(sol[2], (t.L @ qdd1[i] + t.L_dot @ qd1[i])[2], atol=1e-5)  # q3'' = L q1'' + L' q1'


# Tracking (deg) and force (N) RMS bounds from 0.5 s to 2 s, about 3x the measured values
# (one RK4 step per 2 ms period): computed torque 0.032 deg and 0.0024 N, the regressor law
# The closed loop of ConstrainedArm3Wall-v1 on the paper scenario (2 s, errors from 0.5 s on), as
# docs/tasks.md publishes it (python benchmarks/three_link.py). Computed torque and the regressor law
# have the exact nominal model: their errors are the sampled loop's. Tolerance 2 % of each value: a
# broken gain, sign or model term moves these by far more, rounding by less than 1e-6 of them. The
# paper's fixed gains, held at rho_d = (3.5, 3.5, 20), chatter on the three-link wall as on the
# two-link one, worse (the torque saturates at 150 N m, the force error is 223 N RMS, tracking
# 11 deg): chaotic, so only bounded (it stays on the table without blowing up).
PUBLISHED = {"computed_torque": (0.0447, 0.00244), "regressor_adaptive": (1.0e-04, 0.00226),
             "adaptive_vsc": (2.86, 3.39), "pd_gravity": (0.464, 0.153)}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_in_general_form_on_a_three_link_arm_on_a_wall(name):
    """The baselines, unchanged, on the three-link arm (n = 3, k = 2) of ConstrainedArm3Wall-v1:
    observations of 14, three torques, gains as k x k and n x n matrices. Each holds the arm on
    the table and tracks the two-joint reference with the published errors."""
    from benchmarks.three_link import closed_loop

    assert observation_size(3, 1) == 14
    track, force, umax = closed_loop(name)
    if name == "fixed_vsc":
        assert track < 24.0 and force < 700.0 and umax <= 150.0
    else:
        np.testing.assert_allclose([track, force], PUBLISHED[name], rtol=0.02, err_msg=name)


def test_controllers_refuse_an_observation_of_the_wrong_arm():
    model = PlanarConstrainedModel(THREE, TABLE3)
    ctrl = CONTROLLERS["adaptive_vsc"](ControlContext(nominal=model, control_period=0.002, torque_limit=150.0))
    with pytest.raises(ValueError, match=r"shape \(14,\)"):
        ctrl(np.zeros(9))


@pytest.mark.parametrize("name", ["adaptive_vsc", "fixed_vsc", "computed_torque", "pd_gravity"])
def test_the_paper_numbers_are_unchanged_when_the_controllers_get_the_general_model(name):
    """The paper scenario, each law given the general-form nominal model instead of the two-link
    one: every metric equal to 1e-9 (relative). regressor_adaptive is left out: the general
    regressor adapts the masses and rotors (4 parameters for two links), the two-link one its 7
    base parameters (length products included), so the two adapt differently by design."""
    import gymnasium as gym

    from crobot_gym.metrics import compute_metrics
    from crobot_gym.rollout import run_episode

    env = gym.make("ConstrainedArm-v1")
    ctx = env.unwrapped.control_context
    general = ControlContext(PlanarConstrainedModel(ctx.nominal.params, ctx.nominal.surface), ctx.control_period, ctx.torque_limit)
    a = compute_metrics(run_episode(env, CONTROLLERS[name](ctx), seed=0))
    b = compute_metrics(run_episode(env, CONTROLLERS[name](general), seed=0))
    for key in ("tracking_rms_deg", "tracking_max_deg", "force_rms", "force_max", "torque_rms", "chattering", "cost"):
        assert b[key] == pytest.approx(a[key], rel=1e-9, abs=1e-12), key


def test_rotor_inertias_carry_into_the_general_form():
    """An arm with rotors: from_two_link keeps them, and D (with the rotors on its diagonal) and the
    forward dynamics equal the two-link model's to 1e-12."""
    arm = ArmParams(rotor_inertia=(0.03, 0.02))
    gen = PlanarArmParams.from_two_link(arm)
    assert tuple(gen.rotor_inertia) == (0.03, 0.02)
    a, b = ConstrainedModel(arm, Circle.paper()), PlanarConstrainedModel(arm, Circle.paper())
    rng = np.random.default_rng(3)
    q1, qd1, u = rng.uniform(-2, 2, 20), rng.normal(size=20), rng.normal(size=(20, 2)) * 10
    q = np.stack([q1, a.sigma(q1)], -1)
    assert_allclose(b.terms_at(q, q).D, a.terms_at(q, q).D, atol=1e-12)
    qdd_a, lam_a = a.forward(q1, qd1, u[:, 0], u[:, 1])
    qdd_b, lam_b = b.forward(q1[:, None], qd1[:, None], u)
    assert_allclose(qdd_b[:, 0], qdd_a, rtol=1e-12, atol=1e-11)
    assert_allclose(lam_b, lam_a, rtol=1e-12, atol=1e-11)


def test_the_n_joint_integrator_is_the_two_link_one_under_time_varying_torques():
    """integrate_reduced (n joints) and ConstrainedModel.integrate (two links) step the same
    rule: the same RK4 stages at the same times. Under a torque that varies fast in time and with
    the state, over several substeps from t0 = 0.3 s, the two give the same state and force to 1e-10."""
    from crobot_gym.model.planar import integrate_reduced

    arm, surface = ArmParams.paper(), Circle.paper()
    a, b = ConstrainedModel(arm, surface), PlanarConstrainedModel(arm, surface)

    def torque(t, q, qd):  # both take and give one value per joint
        return 3.0 * np.sin(400.0 * t) + 0.5 * qd[0], 2.0 * np.cos(300.0 * t) - q[1]

    q1, qd1, u = np.array([0.4, -0.2]), np.array([0.7, -1.1]), np.array([[5.0, -2.0], [-3.0, 4.0]])
    qa, va, la, _ = a.integrate(q1, qd1, u[:, 0], u[:, 1], 0.01, 4, torque, t0=0.3)
    qb, vb, lb = integrate_reduced(b, q1[:, None], qd1[:, None], u, 0.01, 4, torque, t0=0.3)
    assert_allclose(qb[:, 0], qa, atol=1e-10)
    assert_allclose(vb[:, 0], va, atol=1e-10)
    assert_allclose(lb, la, rtol=1e-10, atol=1e-10)
    # and the time dependence matters at this tolerance: the same torques read 1 ms late differ
    ql, _, _ = integrate_reduced(b, q1[:, None], qd1[:, None], u, 0.01, 4, torque, t0=0.301)
    assert np.abs(ql[:, 0] - qa).max() > 1e-8


def test_both_arm_parameter_classes_share_one_interface_and_model_of_chooses_the_model():
    """ArmParams and PlanarArmParams answer the same questions (n, lengths, masses, with_links),
    so the perturbations and the env need no branch on the class; model_of picks the model."""
    from crobot_gym.model import model_of

    two = ArmParams(l1=0.9, m2=0.7, rotor_inertia=(0.01, 0.02))
    as_planar = PlanarArmParams.from_two_link(two)
    assert (two.n, two.lengths, two.masses) == (as_planar.n, as_planar.lengths, as_planar.masses) == (2, (0.9, 0.8), (0.5, 0.7))
    for change in ({"masses": (0.6, 0.9)}, {"lengths": (1.1, 0.7)}, {"rotor_inertia": (0.0, 0.3)}):
        assert PlanarArmParams.from_two_link(two.with_links(**change)) == as_planar.with_links(**change), change
    three = PlanarArmParams.three_link().with_links(masses=(0.5, 0.5, 0.9))
    assert three.masses == (0.5, 0.5, 0.9) and three.lengths == PlanarArmParams.three_link().lengths
    assert type(model_of(two)) is ConstrainedModel
    assert type(model_of(three, Wall.table(1.5))) is PlanarConstrainedModel
    # an arm of two links takes the two-link fast path whichever class describes it
    fast = model_of(as_planar, Wall.table(1.2))
    assert type(fast) is ConstrainedModel and fast.params == two and as_planar.as_two_link() == two
    with pytest.raises(ValueError, match="3 links, not two"):
        three.as_two_link()
    with pytest.raises(ValueError):
        model_of(PlanarArmParams.three_link(), Wall.table(9.0))  # out of reach


def test_a_two_link_arm_given_as_a_planar_arm_runs_the_paper_episode_bit_for_bit():
    """gym.make(..., params=PlanarArmParams.from_two_link(...)) raised an obscure shape error (the
    env took its two-link path, the model was the n-joint one); now it is the paper's episode."""
    import gymnasium as gym

    planar = PlanarArmParams.from_two_link(ArmParams.paper())
    runs = []
    for params in (None, planar):
        env = gym.make("ConstrainedArm-v1", params=params, scenario="test_medium")
        obs, _ = env.reset(seed=3)
        out = [obs]
        for k in range(200):
            obs, reward, *_ = env.step(np.array([4.0 * np.sin(0.05 * k), -3.0]))
            out += [obs, np.array([reward])]
        runs.append(np.concatenate(out))
    assert np.array_equal(runs[0].view(np.int64), runs[1].view(np.int64))


@pytest.mark.parametrize("task", ["circle", "offset_circle", "wall", "wall3"])
def test_both_models_answer_one_period_call_with_their_own_bits(task):
    """model.advance (what the batched env steps every arm with) gives each model's own period
    and end state bit for bit: the two-link model's integrate with dependent_state's q2 and q2'
    (taken from the integrator's L: equal to the bit), the n-joint model's advance_reduced; its
    carry passed back gives the same next period; state_at is the end state of any state."""
    from crobot_gym.model import model_of
    from crobot_gym.model.planar import advance_reduced
    from crobot_gym.tasks import get_task

    t = get_task(task)
    model = model_of(t.plant, t.surface)
    rng = np.random.default_rng(3)
    n, k = 64, model.n - 1
    q0 = np.array(t.reference.sample(rng, 1.0)(0.0)[0] if k == 1 else [np.radians(55.0), np.radians(-30.0)])
    q1 = q0 + rng.uniform(-0.2, 0.2, (n,) if k == 1 else (n, k))
    qd1 = rng.normal(0.0, 1.0, q1.shape)
    u = rng.normal(0.0, 10.0, (n, model.n))
    t0 = np.full(n, 0.5)
    end, carry = model.advance(q1, qd1, u, 0.002, 2, None, t0)
    if k == 1:
        q, v, lam, terms = model.integrate(q1, qd1, u[:, 0], u[:, 1], 0.002, 2, None, t0)
        q2, qd2 = model.dependent_state(q, v)
        expected = (q, v, lam, np.column_stack((q, q2)), np.column_stack((v, qd2)), *model.residual_and_force_scale(q, q2))
        nxt, _ = model.advance(end.q1, end.qd1, u, 0.002, 2, None, t0 + 0.002, carry)
        alone = model.integrate(end.q1, end.qd1, u[:, 0], u[:, 1], 0.002, 2, None, t0 + 0.002)
        for a, b in zip(nxt[:3], alone[:3]):
            np.testing.assert_array_equal(a, b)
    else:
        assert carry is None
        expected = advance_reduced(model, q1, qd1, u, 0.002, 2, None, t0)
    for name, a, b in zip(end._fields, end, expected):
        np.testing.assert_array_equal(a, b, err_msg=name)
    for a, b in zip(model.state_at(end.q1, end.qd1), (end.q, end.qd, end.psi, end.scale)):
        np.testing.assert_array_equal(a, b)
