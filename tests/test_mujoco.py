"""MuJoCo backend: the model, agreement with the analytic backend, contact, determinism."""

import builtins
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
import crobot_gym.perturbations as P
from baselines import CONTROLLERS
from crobot_gym.metrics import compute_metrics
from crobot_gym.model import ArmParams, Circle, ConstrainedModel, Wall
from crobot_gym.rollout import run_episode

mujoco = pytest.importorskip("mujoco")
from crobot_gym.envs.mujoco_backend import MujocoBackend, MujocoParams  # noqa: E402


def _no_warnings(data):
    return int(np.sum(data.warning.number)) == 0


@pytest.mark.parametrize("surface_model", ["bilateral", "contact"])
def test_model_compiles_steps_without_warnings_and_matches_the_dataclasses(surface_model):
    params = ArmParams(l1=1.1, l2=0.7, m1=0.6, m2=0.4, g=9.81, rotor_inertia=(0.3, 0.1))
    plant = ConstrainedModel(params, Circle.through_elbow_angle(params, np.radians(75)))
    b = MujocoBackend(plant, 0.002, surface_model, torque_limit=77.0)
    m = b.mjmodel
    body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
    assert m.body_mass[body("link1")] == pytest.approx(params.m1)
    assert m.body_mass[body("link2")] == pytest.approx(params.m2)
    assert m.body_ipos[body("link1")][0] == pytest.approx(params.l1)  # point mass at the tip
    assert m.body_pos[body("link2")][0] == pytest.approx(params.l1)
    assert m.body_ipos[body("link2")][0] == pytest.approx(params.l2)
    assert m.dof_armature.tolist() == pytest.approx(list(params.rotor_inertia))
    assert m.opt.gravity.tolist() == pytest.approx([0.0, params.g, 0.0])  # +y, as in the paper
    assert m.actuator_ctrlrange.tolist() == [[-77.0, 77.0]] * 2
    for name in ("joint1", "joint2"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name) >= 0
    # The mass matrix MuJoCo builds is D(q) of (27) with the rotor inertias.
    b.reset(-0.7, 0.0)
    M = np.zeros((2, 2))
    mujoco.mj_fullM(m, b.data, M)
    np.testing.assert_allclose(M, plant.arm.inertia_matrix(np.array(b.q)), atol=1e-8)
    if surface_model == "bilateral":
        assert m.tendon_length0[0] == pytest.approx(params.l1 + params.l2)
    for _ in range(200):
        b.step(3.0, 8.0)
    assert _no_warnings(b.data)


def _replay(surface_model, torques):
    env = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model=surface_model)
    env.reset(seed=0)
    obs = [env.step(u)[0] for u in torques]
    return np.array(obs), env


@pytest.fixture(scope="module")
def analytic_runs():
    env = gym.make("ConstrainedArm-v1")
    ctx = env.unwrapped.control_context
    return {name: run_episode(env, f(ctx), seed=0) for name, f in CONTROLLERS.items()}


def test_bilateral_matches_analytic_under_the_same_torques(analytic_runs):
    """Open loop: the analytic run's torques replayed in MuJoCo. The equality has
    solimp = 0.9999 (1e-4 of the constraint left to the regulariser) and a 0.5 ms time constant,
    at a 0.25 ms RK4 step; measured differences are ~1e-8 rad and ~1e-8 N/m. Tolerances,
    100 times that: 1e-6 rad on q, 1e-6 rad/s on q', 1e-5 N/m on lambda after the first step."""
    ref = analytic_runs["fixed_vsc"]
    obs, env = _replay("bilateral", ref.u)
    np.testing.assert_allclose(obs[:, :2], ref.obs[:, :2], atol=1e-6)
    np.testing.assert_allclose(obs[:, 2:4], ref.obs[:, 2:4], atol=1e-6)
    np.testing.assert_allclose(obs[1:, 4], ref.obs[1:, 4], atol=1e-5)
    assert _no_warnings(env.unwrapped.backend.data)


# Closed loop, each baseline. Bilateral: 0.1% + 1e-4 absolute (the open-loop agreement above).
# Contact: 3% + 2e-3 absolute: the drum's compliance (about 0.1 mm at lambda = 10) changes the
# force loop slightly; computed torque's tiny force error (0.003 N/m) moves by 3%.
TOL = {"mujoco": (1e-3, 1e-4), "mujoco_contact": (3e-2, 2e-3)}
KEYS = ("tracking_rms_deg", "tracking_max_deg", "force_rms", "force_max", "torque_rms")


@pytest.mark.parametrize("backend", list(TOL))
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_baselines_give_the_same_metrics_on_mujoco(analytic_runs, backend, name):
    assert_same_metrics(analytic_runs[name], "paper", backend, name, *TOL[backend])


def assert_same_metrics(reference_run, scenario, backend, name, rel, abs_):
    """``name``'s episode on ``backend`` has the reference run's metrics within ``rel`` + ``abs_``."""
    from crobot_gym.evaluation import make_env

    env = make_env(scenario, backend)
    r = run_episode(env, CONTROLLERS[name](env.unwrapped.control_context), seed=0)
    assert r.truncated and not r.terminated
    a, b = compute_metrics(reference_run), compute_metrics(r)
    for k in KEYS:
        assert abs(a[k] - b[k]) <= rel * abs(a[k]) + abs_, (k, a[k], b[k])


def test_contact_lambda_nonnegative_and_lift_off_is_reported():
    env = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact")
    env.reset(seed=0)
    ctrl = CONTROLLERS["fixed_vsc"](env.unwrapped.control_context)
    obs, _ = env.reset(seed=0)
    for _ in range(500):
        obs, *_, info = env.step(ctrl(obs))
        assert info["in_contact"] and obs[4] >= 0.0
        assert 0.0 <= info["penetration"] < 1e-3
    for _ in range(50):  # a negative u2 pulls the end-effector off the drum
        obs, _, te, tr, info = env.step(np.array([0.0, -30.0]))
        assert obs[4] >= 0.0
        if not info["in_contact"]:
            break
    # Reported, the sensor reads 0, and by default the episode goes on.
    assert not info["in_contact"] and obs[4] == 0.0 and info["penetration"] == 0.0
    assert not te and info["termination"] is None

    env = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact", terminate_on_contact_loss=True)
    env.reset(seed=0)
    for _ in range(200):
        *_, te, tr, info = env.step(np.array([0.0, -30.0]))
        if te:
            break
    assert te and info["termination"] == "contact_lost"


@pytest.mark.parametrize("surface_model", ["bilateral", "contact"])
def test_mujoco_determinism(surface_model):
    def run():
        env = gym.make("ConstrainedArm-v1", scenario="random_reference", backend="mujoco", surface_model=surface_model)
        obs, _ = env.reset(seed=11)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(200):
            out.append(env.step(rng.uniform(-10, 10, 2))[0])
        return np.array(out)

    assert np.array_equal(run(), run())


def test_gymnasium_check_env_on_mujoco():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(normalized|infinity).*")  # as in test_env.py
        check_env(gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact").unwrapped, skip_render_check=True)


def test_render_falls_back_to_the_drawing_with_a_message(monkeypatch):
    env = gym.make("ConstrainedArm-v1", backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0)

    def broken():
        raise RuntimeError("no OpenGL context")

    monkeypatch.setattr(env.unwrapped.backend, "render", broken)
    with pytest.warns(UserWarning, match="MUJOCO_GL=egl"):
        frame = env.render()
    assert frame.shape == (400, 400, 3)


def test_missing_mujoco_gives_install_hint(monkeypatch):
    from gymnasium.error import DependencyNotInstalled

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("No module named 'mujoco'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(DependencyNotInstalled, match=r'^The MuJoCo backend needs the mujoco package: pip install -e "\.\[mujoco\]" in the '
                                                     r'crobot-gym folder \(the analytic backend, backend="analytic", works without it\)\.$'):
        gym.make("ConstrainedArm-v1", backend="mujoco")
    env = gym.make("ConstrainedArm-v1")  # the analytic backend does not need it
    env.reset(seed=0)
    env.step(np.zeros(2))


def test_bad_mujoco_options():
    with pytest.raises(ValueError, match="whole number of MuJoCo time steps"):
        gym.make("ConstrainedArm-v1", backend="mujoco", control_period=0.0021)
    with pytest.raises(ValueError, match="surface_model must be one of"):
        gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="soft")
    with pytest.raises(ValueError, match=r"^surface_model='contact' needs backend='mujoco': the analytic backend is the exact bilateral constraint\.$"):
        gym.make("ConstrainedArm-v1", surface_model="contact")
    with pytest.raises(ValueError, match="Unknown backend"):
        gym.make("ConstrainedArm-v1", backend="bullet")
    with pytest.raises(ValueError, match="contact_stiffness"):
        MujocoParams(contact_stiffness=-1.0)


def test_friction_option_runs_without_warnings():
    env = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact",
                   mujoco_params=MujocoParams(friction=0.5))  # fmt: skip
    r = run_episode(env, CONTROLLERS["fixed_vsc"](env.unwrapped.control_context), seed=0, max_steps=500)
    assert 'condim="3"' in env.unwrapped.backend.xml
    assert np.all(r.obs[:, 4] >= 0) and _no_warnings(env.unwrapped.backend.data)
    # Friction along the surface resists the motion: the tracking error grows.
    free = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact")
    r0 = run_episode(free, CONTROLLERS["fixed_vsc"](free.unwrapped.control_context), seed=0, max_steps=500)
    assert compute_metrics(r)["tracking_rms_deg"] > compute_metrics(r0)["tracking_rms_deg"]


def test_mjcf_printer(capsys):
    from crobot_gym.envs.mujoco_backend import main

    main(["--surface-model", "contact"])
    xml = capsys.readouterr().out
    assert mujoco.MjModel.from_xml_string(xml).ngeom >= 4
    main(["--scenario", "wall:paper"])  # the scenario's surface: the wall's slider
    assert mujoco.MjModel.from_xml_string(capsys.readouterr().out).nv == 3


class _HugePlantTorque(P.Perturbation):
    """A plant torque of 1e20 N m on joint 1 (the env's torque limit, at most 1e6, cannot reach
    MuJoCo's 1e10 bound on a control; a disturbance can)."""

    kind = "huge_plant_torque"

    def runtime(self, n, dt, duration, joints=2):
        class _Rt(P.Runtime):
            has_torque = True

            def torque(self, idx, t, q, qd):
                return 1e20 + 0.0 * qd[0], 0.0 * qd[1]

        return _Rt(n, dt, duration, joints)


def test_mujoco_warnings_end_the_episode_and_write_no_log_file(tmp_path, monkeypatch):
    """A torque of 1e20 N m makes MuJoCo's accelerations blow up (mjWARN_BADQACC: it resets the
    state): the episode ends with a reason instead of running on, and MUJOCO_LOG.TXT is not
    written in the working directory."""
    import warnings

    from crobot_gym.scenarios import Scenario

    monkeypatch.chdir(tmp_path)
    env = gym.make("ConstrainedArm-v1", backend="mujoco", scenario=Scenario("huge", perturbations=(_HugePlantTorque(),))).unwrapped
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        *_, terminated, _, info = env.step(np.zeros(2))
    assert terminated and info["termination"] == "simulator_warning" and info["simulator_warning"] == "mjWARN_BADQACC"
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_contact_multiplier_with_friction_reads_the_whole_pyramid():
    """With friction (condim 3, pyramidal cone) the drum's normal force is the sum of the
    pyramid's edge forces: lambda = F_n / |grad phi| and the contact flag follow it even when the
    first edge carries nothing (the old reading gave lambda = 0 and no contact there). Without
    friction lambda still equals the joint-space projection of qfrc_constraint."""
    env = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact",
                   mujoco_params=MujocoParams(friction=0.5)).unwrapped  # fmt: skip
    obs, _ = env.reset(seed=0)
    ctrl = CONTROLLERS["fixed_vsc"](env.control_context)
    r = env.plant.surface.radius
    first_edge_empty = 0
    for _ in range(60):
        obs, *_, info = env.step(ctrl(obs))
        d = env.backend.data
        edges = [d.efc_force[c.efc_address:c.efc_address + 2 * (c.dim - 1)] for c in (d.contact[i] for i in range(d.ncon))]
        normal = float(sum(e.sum() for e in edges))
        assert info["in_contact"] == (normal > 0)
        # |grad phi| at the end-effector is 2 |p - c|, which the soft contact's penetration
        # (below 1e-3 r here) keeps just under 2 r: hence the relative 1e-3.
        assert info["lambda"] == pytest.approx(normal / (2 * r), rel=1e-3, abs=1e-9)
        first_edge_empty += int(normal > 0 and edges[0][0] == 0.0)
    assert first_edge_empty > 0  # the case the old reading got wrong occurred
    free = gym.make("ConstrainedArm-v1", backend="mujoco", surface_model="contact").unwrapped
    obs, _ = free.reset(seed=0)
    ctrl = CONTROLLERS["fixed_vsc"](free.control_context)
    for _ in range(50):
        obs, *_, info = free.step(ctrl(obs))
        b = free.backend
        J1, J2 = b.model.jacobian(*b.q)
        f = b.data.qfrc_constraint
        assert info["lambda"] == pytest.approx((J1 * f[0] + J2 * f[1]) / (J1 * J1 + J2 * J2), rel=1e-9, abs=1e-9)


# ----------------------------------------------------------------------- the wall task
WALL_TOL = {"mujoco": (5e-2, 2e-3), "mujoco_contact": (5e-2, 2e-3)}


@pytest.fixture(scope="module")
def wall_analytic_runs():
    from crobot_gym.evaluation import make_env

    env = make_env("wall:paper")
    ctx = env.unwrapped.control_context
    return {name: run_episode(env, f(ctx), seed=0) for name, f in CONTROLLERS.items()}


@pytest.mark.parametrize("backend", list(WALL_TOL))
@pytest.mark.parametrize("name", [n for n in CONTROLLERS if n != "fixed_vsc"])
def test_baselines_give_the_same_metrics_on_the_mujoco_wall(wall_analytic_runs, backend, name):
    """The table as MuJoCo's slider-and-connect equality (bilateral) or a box pressed on (contact),
    closed loop, every baseline: 5% + 2e-3 absolute (deg, N). The bilateral slider (1e-3 kg, see
    MujocoParams.slider_mass) is the largest error: measured at most 4.4% of computed torque's
    0.03 deg largest tracking error and 6.7% of its 0.002 N force error (1.3e-4 N); 0.01% elsewhere. fixed_vsc is left out: with the paper's
    fixed gains it chatters on the table (force error RMS 19.8 N against lambda_d = 20 N), and a
    chattering switch amplifies the last bits (its metrics differ by 5-60% between backends)."""
    assert_same_metrics(wall_analytic_runs[name], "wall:paper", backend, name, *WALL_TOL[backend])


@pytest.mark.parametrize("surface_model", ["bilateral", "contact"])
def test_wall_mjcf_has_the_slider_or_the_table(surface_model):
    env = gym.make("ConstrainedArmWall-v1", backend="mujoco", surface_model=surface_model)
    env.reset(seed=0)
    b = env.unwrapped.backend
    m = b.mjmodel
    if surface_model == "bilateral":
        assert m.nv == 3 and m.neq == 1  # the slider's joint and the connect equality
        assert b.data.qpos[2] == pytest.approx(b.data.site_xpos[b._ee_site][0])  # the slider starts at the end-effector
    else:
        assert m.nv == 2 and m.neq == 0
        box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "drum")
        assert m.geom_type[box] == mujoco.mjtGeom.mjGEOM_BOX
    for _ in range(100):  # no torque: gravity (+y) lays the arm on the table
        _, _, term, _, info = env.step(np.zeros(2))
        assert not term
    assert abs(info["constraint_residual"]) < 1e-3 and info["in_contact"] and info["lambda"] > 0
    assert _no_warnings(b.data)


def test_other_surfaces_are_refused_by_mujoco_with_a_clear_error():
    from crobot_gym.model.surfaces import Ellipse

    with pytest.raises(ValueError, match="circles and walls"):
        gym.make("ConstrainedArm-v1", backend="mujoco", surface=Ellipse(axes=(1.5, 1.2)))


@pytest.mark.parametrize("surface_model", ["bilateral", "contact"])
def test_three_link_mjcf_is_the_general_model(surface_model):
    """build_planar_mjcf for the three-link arm on the table: MuJoCo's mass matrix is the general
    model's D (1e-8: the point masses' 1e-9 inertia), its bias force is B q' + G (1e-9), and, on
    the bilateral wall, its constrained accelerations and lambda are the reduced model's within 2%
    and 5% (measured 1.4% and 3.2%: the 1e-3 kg slider and the soft constraint, the errors the
    two-link wall has too, see test_baselines_give_the_same_metrics_on_the_mujoco_wall)."""
    from crobot_gym.envs.mujoco_backend import build_planar_mjcf
    from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel

    model = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    m = mujoco.MjModel.from_xml_string(build_planar_mjcf(model, surface_model, MujocoParams(), 150.0))
    d = mujoco.MjData(m)
    q1, qd1, u = np.radians([60.0, -28.0]), np.array([0.3, -0.2]), np.array([5.0, -3.0, 2.0])
    q = model.full(q1)
    J, L = model.constraint_matrices(q)
    qd = L @ qd1
    d.qpos[:3], d.qvel[:3], d.ctrl[:] = q, qd, u
    if surface_model == "bilateral":  # the slider where the end-effector is, moving with it
        assert m.nv == 4
        d.qpos[3] = model.arm.forward_kinematics(q)[0]
        d.qvel[3] = (model.arm.ee_jacobian(q) @ qd)[0]
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    t = model.terms_at(q, qd)
    np.testing.assert_allclose(M[:3, :3], t.D, atol=1e-8)
    np.testing.assert_allclose(d.qfrc_bias[:3], t.B @ qd + t.G, atol=1e-9)
    if surface_model == "bilateral":
        qdd1, lam = model.forward(q1, qd1, u)
        qdd = t.L @ qdd1 + t.L_dot @ qd1
        assert np.abs(d.qacc[:3] - qdd).max() <= 0.02 * np.abs(qdd).max()
        Jv = J.ravel()
        assert Jv @ d.qfrc_constraint[:3] / (Jv @ Jv) == pytest.approx(lam, rel=0.05)
    for _ in range(200):
        mujoco.mj_step(m, d)
    assert _no_warnings(d)


def test_the_three_link_mjcf_names_its_links_and_refuses_an_unknown_surface_model():
    from crobot_gym.envs.mujoco_backend import build_planar_mjcf
    from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel

    model = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    m = mujoco.MjModel.from_xml_string(build_planar_mjcf(model, "bilateral", MujocoParams(), 150.0))
    links = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link{i}") for i in (1, 2, 3)]
    assert min(links) > 0 and m.body_parentid[links[1]] == links[0] and m.body_parentid[links[2]] == links[1]
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link4") == -1
    for i in (1, 2, 3):  # a motor per joint, named after it and driving it
        motor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"joint{i}")
        assert m.actuator_trnid[motor, 0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
    ring = PlanarConstrainedModel(PlanarArmParams.three_link(), Circle(1.2))  # the contact model's drum
    mc = mujoco.MjModel.from_xml_string(build_planar_mjcf(ring, "contact", MujocoParams(), 150.0))
    ee = mujoco.mj_name2id(mc, mujoco.mjtObj.mjOBJ_GEOM, "ee")
    assert ee >= 0 and mc.geom_type[ee] == mujoco.mjtGeom.mjGEOM_SPHERE and mc.geom_contype[ee] == 1
    with pytest.raises(ValueError, match=r"surface_model must be one of \('bilateral', 'contact'\), got 'soft'"):
        build_planar_mjcf(model, "soft", MujocoParams(), 150.0)


@pytest.mark.parametrize("integrator", ["RK4", "implicitfast", "implicit", "Euler"])
def test_each_mujoco_integrator_is_accepted_and_used(integrator):
    env = gym.make("ConstrainedArm-v1", backend="mujoco", mujoco_params=MujocoParams(integrator=integrator), duration=0.02)
    env.reset(seed=0)
    assert f'integrator="{integrator}"' in env.unwrapped.backend.xml
    assert env.unwrapped.backend.mjmodel.opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    with pytest.raises(ValueError, match="MujocoParams.integrator must be"):
        MujocoParams(integrator="rk4")


def test_the_wall_slider_starts_moving_with_the_end_effector():
    """Reset with the free joint moving: the slider's speed is the end-effector's speed along the
    table (MuJoCo's own velocity of the end-effector site), so the connect equality starts at rest."""
    env = gym.make("ConstrainedArmWall-v1", backend="mujoco")
    env.reset(seed=0)
    b = env.unwrapped.backend
    b.reset(float(b.data.qpos[0]), 0.8)
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(b.mjmodel, b.data, mujoco.mjtObj.mjOBJ_SITE, b._ee_site, vel, 0)
    assert abs(vel[3]) > 0.1  # the end-effector moves along the table (normal (0, -1): along x)
    assert b.data.qvel[2] == pytest.approx(vel[3], abs=1e-12)


def test_a_copied_mujoco_env_continues_identically_and_independently():
    import copy

    env = gym.make("ConstrainedArm-v1", backend="mujoco").unwrapped
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([10.0, -5.0]))
    clone = copy.deepcopy(env)
    assert clone.backend.data is not env.backend.data and clone.backend.mjmodel is not env.backend.mjmodel
    a = [clone.step(np.array([3.0, 1.0]))[0] for _ in range(20)]
    b = [env.step(np.array([3.0, 1.0]))[0] for _ in range(20)]
    np.testing.assert_array_equal(a, b)
