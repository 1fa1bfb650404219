"""The three-link arm as an env (``ConstrainedArm3Wall-v1``, crobot_gym.envs.planar_arm): both
checkers, the batched env against SyncVectorEnv on the suite's scenarios and families, the
perturbations on three joints, and the closed loop against the model."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from test_env import _check_no_unexpected
from test_vector import TOL, _NanPush, _run

import crobot_gym
import crobot_gym.perturbations as P
from crobot_gym.envs import env_id, make_vector_env
from crobot_gym.envs.planar_arm import PlanarArmEnv, PlanarArmVectorEnv
from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel, integrate_reduced
from crobot_gym.model.surfaces import Circle, Wall
from crobot_gym.references import ConstantForce, JointReference, PaperTrajectory, Reference
from crobot_gym.scenarios import Scenario

ID = "ConstrainedArm3Wall-v1"
# Every level, every single factor whose hook acts on the analytic backend, and both families.
SCENARIOS = ["paper", "easy", "medium", "hard", "payload", "friction", "disturbance", "sensor_noise", "delay",
             "saturation", "radius_error", "test", "train"]  # fmt: skip


def test_the_id_is_registered_with_a_spec_and_the_task_family_lists_it():
    assert ID in crobot_gym.ENV_IDS and crobot_gym.tasks.get_task("wall3").env_id == ID
    env = gym.make(ID)
    doc = type(env.unwrapped).__doc__
    for section in ("## Action Space", "## Observation Space", "## Rewards", "## Episode End", "## Version History"):
        assert section in doc
    assert env.action_space.shape == (3,) and env.observation_space.shape == (14,)
    assert env.spec.max_episode_steps is None  # the env alone owns the horizon
    obs, info = env.reset(seed=0)
    assert info["scenario"] == "wall3:paper"
    np.testing.assert_allclose(np.degrees(obs[:2]), [55.0, -30.0])  # at rest on the reference
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    assert abs(model.psi(obs[:3])) < 1e-12 and obs[13] == 20.0 and obs[6] == 0.0  # on the table, lambda 0 at reset
    assert env_id(task="wall3") == ID and env_id(scenario="wall3:test") == ID and env_id(scenario="wall:paper") != ID


@pytest.mark.parametrize("scenario", ["paper", "train"])
def test_gymnasium_and_sb3_checkers_are_clean(scenario):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(ID, scenario=scenario, duration=0.2).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(ID, scenario=scenario, duration=0.2).unwrapped, warn=True)
    _check_no_unexpected(caught)


def _pair(scenario, n, mode="next_step", **kw):
    v = gym.make_vec(ID, num_envs=n, autoreset_mode=mode, scenario=scenario, **kw)
    sync_mode = gym.vector.AutoresetMode.SAME_STEP if mode == "same_step" else gym.vector.AutoresetMode.NEXT_STEP
    s = gym.make_vec(ID, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": sync_mode},
                     scenario=scenario, **kw)  # fmt: skip
    assert isinstance(v, PlanarArmVectorEnv)
    return v, s


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_batched_matches_sync_vector_env(scenario):
    """Step for step through next-step autoresets, terminations and truncations both exercised
    (a 0.06 s episode, a 0.3 deg bound on the error norm, random torques)."""
    v, s = _pair(scenario, 3, duration=0.06, max_tracking_error=math.radians(0.3))
    ends, terminations = _run(v, s, 70, low=-30, high=60)
    assert ends > 4 and terminations > 0


def test_same_step_autoreset_matches_sync():
    v, s = _pair("test", 3, mode="same_step", duration=0.04, max_tracking_error=math.radians(0.3))
    ends, _ = _run(v, s, 50, low=-30, high=60)
    assert ends > 4


def test_misuse_raises_clearly():
    v, s = _pair("paper", 2)
    for env in (v, s):
        with pytest.raises(ResetNeeded):
            env.step(np.zeros((2, 3)))
        with pytest.raises(ValueError, match="length must match num_envs=2"):
            env.reset(seed=[0])
    v.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        v.step(np.zeros((2, 2)))  # two torques for a three-joint arm
    single = gym.make(ID)
    with pytest.raises(RuntimeError, match="reset"):
        single.unwrapped.step(np.zeros(3))
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        single.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        single.step(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="analytic backend only"):
        gym.make(ID, backend="mujoco")
    with pytest.raises(ValueError, match="starts at rest on its reference"):
        gym.make(ID, scenario=Scenario("s", initial_q1=0.5), task="wall3").reset(seed=0)
    with pytest.raises(ValueError, match="needs 7 .*JointReference"):
        gym.make(ID, reference=Reference()).reset(seed=0)  # a one-joint reference for two free joints
    # One batched env runs every arm too: the class itself, given the three-link task
    direct = crobot_gym.envs.vector.ConstrainedArmVectorEnv(2, task="wall3")
    np.testing.assert_array_equal(direct.reset(seed=3)[0], gym.make_vec(ID, num_envs=2).reset(seed=3)[0])
    # The single env runs every arm: ConstrainedArm-v1 given the three-link task is that arm (no rendering yet)
    other = gym.make("ConstrainedArm-v1", task="wall3")
    assert other.observation_space.shape == (14,)
    np.testing.assert_array_equal(other.reset(seed=3)[0], gym.make(ID).reset(seed=3)[0])
    with pytest.raises(ValueError, match="An arm of 3 links does not render yet"):
        gym.make("ConstrainedArm-v1", task="wall3", render_mode="rgb_array")
    batched = gym.make_vec("ConstrainedArm-v1", num_envs=2, task="wall3")  # and batched, as make_vec's entry point picks
    assert isinstance(batched, PlanarArmVectorEnv) and batched.single_observation_space.shape == (14,)
    np.testing.assert_array_equal(batched.reset(seed=3)[0], gym.make_vec(ID, num_envs=2).reset(seed=3)[0])
    from agents.vec_env import ResidualVecEnv

    with pytest.raises(ValueError, match="Residual RL runs on the two-link tasks"):
        ResidualVecEnv(2, scenario="wall3:train")


def test_the_single_env_is_one_arm_of_the_batch_and_is_deterministic():
    a = gym.make(ID, scenario="test_hard", duration=0.2)
    b = gym.make(ID, scenario="test_hard", duration=0.2)
    v = make_vector_env(2, scenario="test_hard", task="wall3", duration=0.2)
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    ov, _ = v.reset(seed=[7, 8])
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_allclose(oa, ov[0], atol=TOL, rtol=0)
    u = np.array([5.0, -2.0, 1.0])
    for _ in range(50):
        ra, rb, rv = a.step(u), b.step(u), v.step(np.stack([u, u]))
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_allclose(ra[0], rv[0][0], atol=TOL, rtol=0)
        assert ra[1] == pytest.approx(rv[1][0], abs=TOL)


def test_per_joint_values_extend_to_the_third_joint():
    """A pair given for the paper's two joints holds its last value for joint 3; a number holds for all."""
    rt = P.JointFriction(viscous=(0.2, 0.5), coulomb=0.0).runtime(1, 0.002, 1.0, joints=3)
    assert rt.torque(0, 0.0, (0.0, 0.0, 0.0), (1.0, 1.0, 2.0)) == pytest.approx((-0.2, -0.5, -1.0))
    rt = P.StepDisturbance(torque=(5.0, 1.0), t_start=0.0).runtime(2, 0.002, 1.0, joints=3)
    assert [float(x[0]) for x in rt.torque(np.arange(2), np.zeros(2), (0,) * 3, (0,) * 3)] == [5.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="up to 3 finite numbers"):
        P.StepDisturbance(torque=(1.0, 2.0, 3.0, 4.0)).runtime(1, 0.002, 1.0, joints=3)
    with pytest.raises(ValueError, match="up to 2 finite numbers"):
        P.StepDisturbance(torque=(1.0, 2.0, 3.0)).runtime(1, 0.002, 1.0)  # three values on the two-link arm
    three = PlanarArmParams.three_link()
    assert P.Payload(0.5).plant(three).masses == (0.5, 0.5, 0.8)  # on the end-effector, the last tip
    assert P.MassMismatch(m1_scale=1.5, m2_scale=2.0).plant(three).masses == (0.75, 1.0, 0.6)
    assert P.LengthMismatch(l1_scale=1.1).plant(three).lengths == pytest.approx((1.1, 0.8, 0.6))
    assert P.RotorInertia((0.05, 0.01)).plant(three).rotor_inertia == (0.05, 0.01, 0.01)
    env = gym.make(ID, scenario="test")
    env.reset(seed=0)
    assert env.unwrapped.plant is env.unwrapped.task.plants[env.unwrapped.members.index(env.unwrapped.scenario)]
    env = gym.make(ID, scenario="hard")
    assert env.unwrapped.plant.params.masses == (0.75, 0.5, 0.8)  # m1 x 1.5, the payload of 0.5 kg on the last tip
    assert env.unwrapped.control_context.nominal.params == three  # controllers are told the nominal arm


def test_sensor_and_actuator_runtimes_cover_every_joint():
    env = gym.make(ID, scenario=Scenario("s", perturbations=(P.EncoderNoise(1e-3, 1e-2), P.Delay(1),
                                                                  P.ActuatorLag(0.01))), task="wall3")  # fmt: skip
    obs, _ = env.reset(seed=0)
    clean = gym.make(ID)
    c, _ = clean.reset(seed=0)
    assert np.all(obs[:6] != c[:6]) and obs[6] == 0.0  # noise on all three angles and speeds; none on lambda
    _, _, _, _, info = env.step(np.array([10.0, 10.0, 10.0]))
    alpha = 1 - math.exp(-0.002 / 0.01)
    np.testing.assert_allclose(info["torque"], alpha * 10.0)  # the lag acts on the third joint too


def test_a_plant_torque_inside_the_integrator_equals_the_same_held_torque():
    """integrate_reduced's perturbation torques enter the dynamics like the command (and lambda)."""
    model = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    q1, qd1, u = np.radians([[55.0, -30.0]]), np.array([[0.2, -0.1]]), np.array([[3.0, 1.0, -2.0]])
    extra = (1.0, -0.5, 0.25)
    a = integrate_reduced(model, q1, qd1, u + np.array(extra), 0.002, 2)
    b = integrate_reduced(model, q1, qd1, u, 0.002, 2, torque_fn=lambda t, q, qd: extra)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-13, rtol=0)


def test_a_joint_reference_tabulates_what_it_gives_pointwise():
    ref = JointReference((PaperTrajectory(), PaperTrajectory(start=0.1, amplitude=0.2)), ConstantForce(3.0)).sample(None, 5.0)
    t = np.array([0.0, 1.0, 3.0])
    np.testing.assert_allclose(ref.table(t), [ref(x) for x in t])
    assert len(ref(0.0)) == 7
    with pytest.raises(ValueError, match="one per free joint"):
        JointReference(())


def test_planar_env_takes_planar_params():
    longer = PlanarArmParams(lengths=(1.0, 0.8, 0.7), masses=(0.5, 0.5, 0.3))
    env = PlanarArmEnv(params=longer, task="wall3", duration=0.1)
    env.reset(seed=0)
    assert env.plant.params == longer and env.control_context.nominal.params == PlanarArmParams.three_link()


class _PushArm0(_NanPush):
    """A plant torque of inf N m on every joint of arm 0 alone."""

    kind, value, arm = "push_arm0", np.inf, 0


def test_a_non_finite_step_rolls_back_only_the_arm_that_overflowed():
    """A plant torque of inf N m on arm 0 overflows its step (a torque limit of 3e38 did, before
    limits were capped at 1e6): arm 0 ends as non_finite with the state and observation it had
    before the step; arm 1 of the same member steps on, exactly as alone."""
    from crobot_gym.scenarios import Scenario

    sc = Scenario("push_arm0", perturbations=(_PushArm0(),))
    v = PlanarArmVectorEnv(2, task="wall3", scenario=sc, duration=0.1)
    alone = PlanarArmVectorEnv(1, task="wall3", duration=0.1)
    obs0, _ = v.reset(seed=0)
    alone.reset(seed=0)
    q0, qd0 = v.q1.copy(), v.qd1.copy()
    obs, reward, term, trunc, info = v.step(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    obs1, reward1, *_ = alone.step(np.array([[1.0, 0.0, 0.0]]))
    assert list(term) == [True, False] and list(info["termination"]) == ["non_finite", None]
    np.testing.assert_array_equal(v.q1[0], q0[0])
    np.testing.assert_array_equal(v.qd1[0], qd0[0])
    np.testing.assert_array_equal(obs[0, :7], obs0[0, :7])  # q, q' and lambda as before the step
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    np.testing.assert_array_equal(obs[1], obs1[0])
    assert reward[1] == reward1[0] and not np.array_equal(v.q1[1], q0[1])


def test_the_single_env_rolls_a_non_finite_step_back_as_the_batched_env():
    """The single env of an arm of n joints (ConstrainedArmEnv on PlanarBackend) given the same
    inf plant torque: the step ends as non_finite, back on the state and observation of before it,
    with the batched env's observation, reward and info (a batch of one arm, the same calls); the
    next reset starts a finite episode."""
    from crobot_gym.scenarios import Scenario

    sc = Scenario("push_arm0", perturbations=(_PushArm0(),))
    single = gym.make(ID, scenario=sc, duration=0.1).unwrapped
    batched = PlanarArmVectorEnv(1, task="wall3", scenario=sc, duration=0.1)
    obs0, _ = single.reset(seed=0)
    batched.reset(seed=0)
    state0 = single.backend.get_state()
    obs, reward, term, trunc, info = single.step(np.array([1.0, 0.0, 0.0]))
    bobs, breward, bterm, _, binfo = batched.step(np.array([[1.0, 0.0, 0.0]]))
    assert term and not trunc and info["termination"] == "non_finite" == binfo["termination"][0]
    np.testing.assert_array_equal(single.backend.q1, state0[0])
    np.testing.assert_array_equal(obs[:7], obs0[:7])  # q, q' and lambda as before the step
    np.testing.assert_array_equal(obs, bobs[0])
    assert reward == breward[0] and np.isfinite(reward)
    for key in ("tracking_error", "constraint_residual", "normal_force", "reward_termination"):
        assert info[key] == binfo[key][0], key
    np.testing.assert_array_equal(info["tracking_errors"], binfo["tracking_errors"][0])
    assert np.all(np.isfinite(single.reset(seed=1)[0]))


def test_the_per_joint_tracking_errors_are_the_free_joints_errors():
    """info["tracking_errors"]: the free joints' errors (2,) [rad]; tracking_error is their norm."""
    env = gym.make(ID, scenario="test_hard", duration=0.1)
    env.reset(seed=3)
    for _ in range(20):
        *_, info = env.step(np.array([5.0, -3.0, 1.0]))
    e = info["tracking_errors"]
    assert e.shape == (2,) and np.all(e != 0)
    assert info["tracking_error"] == pytest.approx(math.hypot(*e), rel=1e-12)
    assert info["tracking_error_deg"] == pytest.approx(math.degrees(info["tracking_error"]), rel=1e-12)


def test_the_registered_three_link_envs_default_to_the_wall3_task():
    from crobot_gym.envs.planar_arm import ConstrainedArm3WallEnv, ConstrainedArm3WallVectorEnv

    assert ConstrainedArm3WallEnv().scenario.name == "wall3:paper"
    assert [m.name for m in ConstrainedArm3WallVectorEnv(2).members] == ["wall3:paper"]
    with pytest.raises(ValueError, match="An arm of more than two links runs on the analytic backend only"):
        PlanarArmEnv(task="wall3", backend="mujoco")


def test_the_planar_env_and_model_name_what_they_cannot_take():
    assert PlanarArmVectorEnv is crobot_gym.envs.vector.ConstrainedArmVectorEnv  # one batched env: any arm
    assert PlanarArmVectorEnv(2, task="wall").single_observation_space.shape == (9,)
    with pytest.raises(ValueError, match=r"^No configuration of PlanarArmParams\(.*\) puts the end-effector on "
                                         r"Circle\(radius=5.0, .*\); move it within reach\.$"):  # fmt: skip
        PlanarConstrainedModel(PlanarArmParams.three_link(), Circle(5.0, (9.0, 0.0)))


def test_the_planar_models_residual_and_force_scale_on_a_circle_and_a_table():
    """(psi, |grad phi|) at the tip: on a circle of radius r, |grad phi| = 2 |p - c| (2 r on it)."""
    ring = PlanarConstrainedModel(PlanarArmParams.three_link(), Circle(1.2, (0.3, 0.2)))
    q = np.array([[0.3, -0.4, 0.5], [1.0, 0.2, -0.3]])
    x, y = ring.arm.forward_kinematics(q)
    psi, scale = ring.residual_and_force_scale(q)
    np.testing.assert_allclose(psi, (x - 0.3) ** 2 + (y - 0.2) ** 2 - 1.44, atol=1e-12)
    np.testing.assert_allclose(scale, 2 * np.hypot(x - 0.3, y - 0.2), atol=1e-12)
    table = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    psi, scale = table.residual_and_force_scale(q)
    np.testing.assert_allclose(psi, 1.5 - table.arm.forward_kinematics(q)[1], atol=1e-12)
    np.testing.assert_allclose(scale, 1.0, atol=1e-15)
