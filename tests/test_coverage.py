"""What no other test touched: the non-finite rollback, the joint-speed termination, reward
weights, the nominal surface, the force profiles' values, human rendering, SB3VecEnv's
get_attr / env_method."""

import math
from dataclasses import fields, replace

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
from crobot_gym.envs.task import RewardWeights
from crobot_gym.model import ArmParams, Circle
from crobot_gym.references import RampForce, RandomForce, SineForce, StepForce


def test_a_non_finite_step_rolls_back_to_the_last_finite_state():
    """g = 1e30 overflows in the first step: the env ends it as non_finite, puts the plant back
    where it was before the step and returns that (finite) observation with a finite reward."""
    env = gym.make("ConstrainedArm-v1", params=ArmParams.paper().replace(g=1e30), nominal_params=ArmParams.paper()).unwrapped
    obs0, _ = env.reset(seed=0)
    before = env.backend.get_state()
    obs, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated and info["termination"] == "non_finite"
    assert env.backend.get_state()[:2] == before[:2]  # the joint state came back
    np.testing.assert_array_equal(obs[:4], obs0[:4])
    assert math.isfinite(reward) and np.all(np.isfinite(obs))


def test_joint_speed_past_the_limit_terminates_with_its_reason():
    env = gym.make("ConstrainedArm-v1", max_joint_speed=0.5, max_tracking_error=math.radians(170)).unwrapped
    env.reset(seed=0)
    for k in range(500):
        obs, _, terminated, _, info = env.step(np.array([150.0, 150.0]))
        if terminated:
            break
    assert terminated and info["termination"] == "joint_speed"
    assert max(abs(obs[2]), abs(obs[3])) > 0.5 and k > 0  # it ran until the speed passed the limit


def test_reward_weights_scale_each_term_and_bad_weights_raise():
    w = RewardWeights(tracking=2.0, force=0.5, torque=0.0)
    base = gym.make("ConstrainedArm-v1").unwrapped
    weighted = gym.make("ConstrainedArm-v1", reward_weights=w).unwrapped
    base.reset(seed=0)
    weighted.reset(seed=0)
    a = np.array([10.0, 20.0])
    for _ in range(20):
        _, r0, *_, i0 = base.step(a)
        _, r1, *_, i1 = weighted.step(a)
    assert i1["reward_tracking"] == pytest.approx(2.0 * i0["reward_tracking"], rel=1e-12)
    assert i1["reward_force"] == pytest.approx(0.5 * i0["reward_force"], rel=1e-12)
    assert i1["reward_torque"] == 0.0 and i0["reward_torque"] < 0
    assert r1 == pytest.approx(2.0 * i0["reward_tracking"] + 0.5 * i0["reward_force"], rel=1e-12)
    dict_w = gym.make("ConstrainedArm-v1", reward_weights={"tracking": 2.0, "force": 0.5, "torque": 0.0}).unwrapped
    assert dict_w.reward_weights == w
    for bad in ({"tracking": -1.0}, {"force": float("nan")}, {"torque": float("inf")}):
        with pytest.raises(ValueError, match="RewardWeights"):
            RewardWeights(**bad)


def test_nominal_surface_is_what_controllers_are_told_and_the_plant_keeps_its_own():
    from crobot_gym.episodes import get_scenario

    told = Circle(radius=1.40, centre=(0.05, 0.0))  # off joint 1: L(q1) differs from the true [1 0]
    sc = replace(get_scenario("paper"), name="told_other_circle", nominal_surface=told)
    env = gym.make("ConstrainedArm-v1", scenario=sc).unwrapped
    assert env.control_context.nominal.surface == told
    assert env.plant.surface.radius == pytest.approx(math.sqrt(1.9178), abs=1e-4)
    paper = gym.make("ConstrainedArm-v1").unwrapped
    assert paper.control_context.nominal.surface == paper.plant.surface  # None: the true surface
    from baselines import computed_torque

    def cost(e):
        obs, _ = e.reset(seed=0)
        ctrl, total = computed_torque(e.control_context), 0.0
        for _ in range(300):
            obs, r, *_ = e.step(ctrl(obs))
            total -= r
        return total

    assert cost(env) > 2 * cost(paper)  # a controller told the wrong circle pays for it (2.9x measured)


def test_force_profiles_give_their_documented_values():
    s = StepForce(initial=10.0, times=(1.0, 2.0), values=(15.0, 5.0))
    assert [s(t) for t in (0.0, 0.999, 1.0, 1.5, 2.0, 9.0)] == [10.0, 10.0, 15.0, 15.0, 5.0, 5.0]
    np.testing.assert_array_equal(s.table(np.array([0.0, 1.0, 2.5])), [10.0, 15.0, 5.0])
    r = RampForce(start_value=5.0, end_value=15.0, t_start=1.0, t_end=3.0)
    assert [r(t) for t in (0.0, 1.0, 2.0, 3.0, 4.0)] == [5.0, 5.0, 10.0, 15.0, 15.0]
    np.testing.assert_allclose(r.table(np.array([0.5, 1.5, 3.5])), [5.0, 7.5, 15.0])
    w = SineForce(mean=10.0, amplitude=3.0, frequency=0.5, phase=0.0)
    assert w(0.0) == 10.0 and w(0.5) == pytest.approx(13.0) and w(1.5) == pytest.approx(7.0)
    np.testing.assert_allclose(w.table(np.array([0.5, 1.0])), [13.0, 10.0], atol=1e-12)
    rf = RandomForce()
    kinds, t = set(), np.linspace(0, 5, 501)
    for seed in range(40):
        prof = rf.sample(np.random.default_rng(seed), 5.0)
        kinds.add(type(prof).__name__)
        values = prof.table(t)
        assert values.min() >= 5.0 - 1e-12 and values.max() <= 15.0 + 1e-12  # inside value_range
        np.testing.assert_allclose(values, [prof(x) for x in t], atol=1e-12)  # table == scalar call
    assert kinds == {"ConstantForce", "StepForce", "RampForce", "SineForce"}
    assert rf.sample(np.random.default_rng(3), 5.0) == rf.sample(np.random.default_rng(3), 5.0)
    for bad in ({"kinds": ("zigzag",)}, {"kinds": ()}, {"value_range": (5.0, 5.0)}):
        with pytest.raises(ValueError, match="RandomForce"):
            RandomForce(**bad)


def test_human_rendering_runs_headless(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # no display: the window is drawn off screen
    shown = []
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "pause", lambda s: shown.append(s))
    env = gym.make("ConstrainedArm-v1", render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([30.0, 0.0]))
    assert len(shown) == 4 and shown[0] == pytest.approx(1 / 50)  # reset and 3 steps, at render_fps
    window = env.unwrapped._renderer
    from crobot_gym.envs.rendering import draw_arm

    u = env.unwrapped
    expected = draw_arm(u.plant, u._obs, u._last_info)
    np.testing.assert_array_equal(window._im.get_array(), expected)  # the window shows the latest frame
    assert not window._ax.axison  # a picture, not a plot
    number = window._fig.number
    env.close()
    assert not plt.fignum_exists(number) and u._renderer is None


def test_sb3_vecenv_get_attr_and_env_method_address_every_index():
    pytest.importorskip("stable_baselines3")
    from agents.vec_env import SB3VecEnv

    venv = SB3VecEnv(4, seed=0, duration=0.02)
    calls = []
    venv.venv.probe = lambda *a, **k: calls.append((a, k)) or len(calls)
    assert venv.env_method("probe", 1, x=2) == [1, 2, 3, 4] and calls == [((1,), {"x": 2})] * 4
    calls.clear()
    assert venv.env_method("probe", indices=[1, 3]) == [1, 2] and len(calls) == 2
    assert venv.get_attr("dt") == [0.002] * 4 and venv.get_attr("num_envs", indices=[0, 2]) == [4, 4]


def test_an_initial_angle_of_many_turns_is_refused():
    """Found by tests/fuzz.py: initial_q1 = -5.6e16 rad reached a division by zero at reset (the
    trigonometry of such an angle has no digits left). Angles beyond two turns are refused."""
    from crobot_gym.scenarios import Scenario

    with pytest.raises(ValueError, match="initial_q1 must be an angle"):
        Scenario(name="x", initial_q1=-5.5620263342842936e16)
    assert Scenario(name="x", initial_q1=-4 * math.pi + 1e-9).initial_q1 < -12


def test_normal_force_is_lambda_times_the_gradient_norm():
    """2 r lambda on the paper's circle; on an off-centre circle, |grad phi| = 2 |p - c|: the
    same as the env's info["normal_force"] (computed another way, from residual_and_force_scale)."""
    from crobot_gym.model import ConstrainedModel

    paper = ConstrainedModel(ArmParams.paper())
    q1 = -1.0
    q2 = paper.sigma(q1)
    assert paper.normal_force(q1, q2, 3.0) == pytest.approx(2 * paper.surface.radius * 3.0, rel=1e-12)
    off = ConstrainedModel(ArmParams.paper(), Circle(radius=0.9, centre=(0.6, 0.3)))
    q2 = off.sigma(0.3)
    x, y = off.arm.forward_kinematics(0.3, q2)
    assert off.normal_force(0.3, q2, -2.0) == pytest.approx(-2.0 * 2 * math.hypot(x - 0.6, y - 0.3), rel=1e-12)
    env = gym.make("ConstrainedArm-v1").unwrapped
    env.reset(seed=0)
    obs, *_, info = env.step(np.array([10.0, 20.0]))
    assert info["normal_force"] == pytest.approx(env.plant.normal_force(obs[0], obs[1], info["lambda"]), rel=1e-12)


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_backend_state_round_trips_and_a_deep_copy_continues_identically(backend):
    """set_state(get_state()) puts the plant back exactly (joints, time, step count), so the same
    torques replay the same motion; a deep copy of a running env steps exactly as the original
    and independently of it."""
    import copy

    if backend == "mujoco":
        pytest.importorskip("mujoco")
    env = gym.make("ConstrainedArm-v1", backend=backend, scenario="easy").unwrapped
    env.reset(seed=1)
    for _ in range(5):
        env.step(np.array([5.0, 10.0]))
    be = env.backend
    saved, joints = be.get_state(), be.joint_state()
    first = []
    for _ in range(3):
        be.step(4.0, 9.0)
        first.append(be.joint_state())
    assert be.joint_state() != joints
    be.set_state(saved)
    assert be.joint_state() == joints and be.get_state()[-1] == saved[-1]
    again = []
    for _ in range(3):
        be.step(4.0, 9.0)
        again.append(be.joint_state())
    assert again == first
    be.set_state(saved)
    twin = copy.deepcopy(env)
    np.testing.assert_array_equal(env.step(np.array([1.0, 2.0]))[0], twin.step(np.array([1.0, 2.0]))[0])
    twin.step(np.array([50.0, 50.0]))  # the copy moves on alone
    assert twin.backend.joint_state() != env.backend.joint_state()


def test_the_drawing_puts_each_part_where_the_model_says():
    """The 2-D frame, checked by geometry: the joints, the links, the circle, the desired
    end-effector, the force arrow and the background, each at the pixel of its world position."""
    from crobot_gym.envs import rendering as R
    from crobot_gym.model import ConstrainedModel

    model = ConstrainedModel(ArmParams.paper())
    q1, q1d, lam = -1.2, -0.7, 20.0
    q2, q2d = model.sigma(q1), model.sigma(q1d)
    obs = np.array([q1, q2, 0.0, 0.0, lam, q1d, 0.0, 0.0, 10.0])
    size = 300
    img = R.draw_arm(model, obs, {}, size=size)
    assert img.shape == (size, size, 3) and img.dtype == np.uint8
    p = model.params
    extent = 1.15 * max(p.l1 + p.l2, model.surface.radius)
    scale = size / (2 * extent)

    def at(x, y):
        return tuple(int(v) for v in img[int((y + extent) * scale), int((x + extent) * scale)])

    elbow = (p.l1 * math.cos(q1), p.l1 * math.sin(q1))  # by hand, not through the model
    ee = (elbow[0] + p.l2 * math.cos(q1 + q2), elbow[1] + p.l2 * math.sin(q1 + q2))
    gx, gy = model.surface.grad(*ee)
    n = math.hypot(gx, gy)
    side = 4.0 / scale  # 4 px across the force arrow (2.5 px wide), inside the joint's dot (6 px)
    assert at(0.0, 0.0) == R._JOINT and at(*elbow) == R._JOINT
    assert at(ee[0] - side * gy / n, ee[1] + side * gx / n) == R._JOINT
    assert at(0.5 * elbow[0], 0.5 * elbow[1]) == R._LINK
    assert at(0.5 * (elbow[0] + ee[0]), 0.5 * (elbow[1] + ee[1])) == R._LINK
    assert at(*model.arm.forward_kinematics(q1d, q2d)) == R._DES
    a = 2.5  # a point of the circle far from the arm
    assert at(model.surface.radius * math.cos(a), model.surface.radius * math.sin(a)) == R._SURF
    tip = 0.02 * lam * 0.7  # along the arrow, past the end-effector's dot
    assert at(ee[0] + tip * gx / n, ee[1] + tip * gy / n) == R._FORCE
    assert at(-0.95 * extent, -0.95 * extent) == R._BG and at(0.95 * extent, 0.95 * extent) == R._BG
    assert R.draw_arm(model, obs, {}).shape == (R.SIZE, R.SIZE, 3)


def test_small_model_helpers_give_their_documented_values():
    from baselines.vsc import modulation
    from crobot_gym.model import wrap_angle
    from crobot_gym.model.arm import TwoLinkArm

    x = np.array([-np.pi, -3 * np.pi / 2, 0.0, np.pi, 3 * np.pi / 2, 7.0])
    np.testing.assert_allclose(wrap_angle(x), [-np.pi, np.pi / 2, 0.0, -np.pi, -np.pi / 2, 7.0 - 2 * np.pi], atol=1e-15)
    assert np.all((wrap_angle(np.linspace(-20, 20, 101)) >= -np.pi) & (wrap_angle(np.linspace(-20, 20, 101)) < np.pi))
    arm = TwoLinkArm(ArmParams.paper())
    assert arm.elbow(-1.2) == pytest.approx((1.0 * math.cos(-1.2), 1.0 * math.sin(-1.2)), rel=1e-15)
    # at q2 = 0 (stretched arm) the Coriolis factor is 0 and every matrix stays finite
    q, qd = np.array([0.3, 0.0]), np.array([1.0, -2.0])
    for m in (arm.inertia_matrix(q), arm.coriolis_matrix(q, qd), arm.inertia_dot_matrix(q, qd)):
        assert np.all(np.isfinite(m))
    np.testing.assert_array_equal(arm.coriolis_matrix(q, qd), 0.0)
    # modulation: 0 up to inner, linear, 1 from outer; a float for a float, an array for an array
    assert [modulation(v, 0.2, 0.4) for v in (0.0, 0.2, 0.3, 0.4, 9.0)] == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])
    assert isinstance(modulation(0.3, 0.2, 0.4), float)
    out = modulation(np.array([0.1, 0.3, 0.5]), 0.2, 0.4)
    assert isinstance(out, np.ndarray) and out == pytest.approx([0.0, 0.5, 1.0])


def test_every_metric_against_its_documented_formula_on_a_hand_made_rollout():
    """crobot_gym.metrics on a rollout whose answers are worked out by hand (the table in the
    module docstring): the final tracking error is the last step's, the force figures leave out
    t <= 0.1 s, chattering is the torque's total variation per second. Exact to rounding."""
    from crobot_gym.metrics import chattering, compute_metrics
    from crobot_gym.rollout import Rollout

    n, dt = 100, 0.002
    t = np.arange(1, n + 1) * dt
    e_deg = np.ones(n)
    e_deg[-2], e_deg[-1] = 2.0, -4.0
    f = np.where(t > 0.1 + 1e-9, np.where(np.arange(n) % 2 == 0, 1.0, -1.0), 10.0)  # 10 N/m before 0.1 s, +-1 after
    u = np.column_stack([np.where(np.arange(n) % 2 == 0, 3.0, -3.0), np.full(n, 4.0)])
    psi = np.zeros(n)
    psi[7] = -3e-6
    r = Rollout(t=t, obs=np.zeros((n, 9)), u=u, reward=np.full(n, -0.01), tracking_error=np.radians(e_deg),
                force_error=f, normal_force=2.0 * f + 5.0, normal_force_d=np.full(n, 5.0), constraint_residual=psi)  # fmt: skip
    m = compute_metrics(r)
    expected = {
        "tracking_rms_deg": math.sqrt((98 * 1 + 4 + 16) / 100), "tracking_max_deg": 4.0, "tracking_final_deg": 4.0,
        "force_rms": 1.0, "force_max": 1.0, "force_max_all": 10.0, "normal_force_rms_N": 2.0,
        "torque_rms": 5.0, "torque_max": 4.0, "chattering": 99 * 6.0 / (t[-1] - t[0]),
        "constraint_residual_max": 3e-6, "cost": 1.0,
    }  # fmt: skip
    assert set(m) == set(expected)
    for k, v in expected.items():
        assert m[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
    def first(steps):  # the rollout's first steps, every per-step field cut alike
        return replace(r, **{f.name: getattr(r, f.name)[:steps] for f in fields(r) if np.ndim(getattr(r, f.name)) >= 1})

    short = first(10)
    assert math.isnan(compute_metrics(short)["force_rms"])  # no step after the settling time
    assert chattering(replace(r, t=t[:1], u=u[:1])) == 0.0  # one step: no variation
    assert chattering(replace(r, t=t[:2], u=u[:2])) == pytest.approx(6.0 / dt, rel=1e-12)  # two steps: one jump of 6 N m
    one = compute_metrics(first(1))
    assert one["tracking_final_deg"] == pytest.approx(1.0) and one["torque_rms"] == pytest.approx(5.0)
    with pytest.raises(ValueError, match=r"^The rollout has no steps; run at least one step before computing metrics\.$"):
        compute_metrics(replace(r, t=t[:0]))


def test_the_drawing_puts_each_part_where_the_geometry_says():
    """draw_arm's frame, read back pixel by pixel: both links in the link colour at their
    midpoints, the joints in the joint colour, the surface's colour on the circle away from the
    arm, the force along the surface normal from the end-effector, and background past the elbow
    along link 1 and past the end-effector along link 2 (a link drawn too long would be there).
    The picture spans 1.15 times the arm's reach each way from the surface's focus, +y down."""
    from baselines import CONTROLLERS
    from crobot_gym.envs import rendering as R

    env = gym.make("ConstrainedArm-v1", render_mode="rgb_array").unwrapped
    obs, _ = env.reset(seed=0)
    ctrl = CONTROLLERS["computed_torque"](env.control_context)
    for _ in range(50):  # pressing with the reference's 20 N/m: a 40 cm arrow
        obs = env.step(ctrl(obs))[0]
    frame, model = env.render(), env.plant
    p = model.params
    extent = 1.15 * max(p.l1 + p.l2, sum(map(abs, model.surface.focus)) + model.surface.size)
    scale = R.SIZE / (2 * extent)

    def colour(x, y):
        return tuple(frame[int((y + extent) * scale), int((x + extent) * scale)])

    base, elbow = np.zeros(2), np.asarray(model.arm.elbow(obs[0]))
    ee = np.asarray(model.arm.forward_kinematics(obs[0], obs[1]))
    assert colour(*(0.5 * (base + elbow))) == R._LINK and colour(*(0.5 * (elbow + ee))) == R._LINK
    assert colour(*base) == R._JOINT and colour(*elbow) == R._JOINT  # the force is drawn over the end-effector
    assert colour(*(base + 1.5 * (elbow - base))) == R._BG
    assert colour(*(elbow + 1.6 * (ee - elbow))) == R._BG
    g = np.asarray(model.surface.grad(*ee))
    assert obs[4] > 5 and colour(*(ee + 0.02 * obs[4] * 0.6 * g / np.hypot(*g))) == R._FORCE
    far = np.asarray(model.surface.focus) + model.surface.size * np.array([0.0, -1.0])  # the circle's top
    assert colour(*far) == R._SURF


def test_the_mutation_sample_is_seeded_stratified_and_scored_by_its_formula():
    """tests/mutation_sample.py on made-up results: each part gets its share (at least `least`,
    all of a small part), the same seed draws the same names, and the score weights each part's
    kill rate by its number of mutants (timeouts count as killed; no-test and survived do not)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from mutation_sample import sample, score

    codes = {f"crobot_gym.model.m__mutmut_{i}": (1 if i % 4 else 0) for i in range(400)}  # 75% killed
    codes |= {f"baselines.b__mutmut_{i}": (36 if i < 50 else 33) for i in range(100)}  # 50% (timeouts), 50% no test
    codes |= {f"elsewhere.x__mutmut_{i}": 1 for i in range(10)}  # not a part: never drawn
    drawn = sample(codes, 0.1, 20, seed=3)
    assert drawn == sample(codes, 0.1, 20, seed=3) and drawn != sample(codes, 0.1, 20, seed=4)
    assert sum(n.startswith("crobot_gym.model") for n in drawn) == 40 and sum(n.startswith("baselines") for n in drawn) == 20
    rows = {r["part"]: r for r in score(codes, list(codes)[:510])}
    assert rows["crobot_gym/model"]["score"] == 0.75 and rows["baselines/"]["score"] == 0.5
    assert rows["baselines/"]["no_tests"] == 50 and rows["crobot_gym/model"]["survived"] == 100
    whole = rows["all (weighted by mutants)"]
    assert whole["score"] == pytest.approx((400 * 0.75 + 100 * 0.5) / 500)
    assert whole["low"] == pytest.approx(whole["high"]) == pytest.approx(whole["score"])  # everything checked: no sampling error
