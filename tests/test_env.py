"""ConstrainedArm-v1 against the Gymnasium contract and its own spec."""

import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import crobot_gym  # noqa: F401
from crobot_gym.envs.constrained_arm import ConstrainedArmEnv
from crobot_gym.policy import OBS_NAMES
from crobot_gym.references import ArrayReference, PaperTrajectory, RandomTrajectory, UserReference

# Expected, by design: both checkers recommend a [-1, 1] action box, and ours is the torque in
# N m (residual wrappers normalise it); Gymnasium flags the unbounded observations, and the
# angles are unwrapped and lambda unbounded on purpose (the docstring's table says so).
EXPECTED = re.compile(
    r"symmetric and normalized (Box action space|space \(range=\[-1, 1\])"
    r"|Box observation space (maximum|minimum) value is -?infinity"
)


def _check_no_unexpected(caught):
    unexpected = [str(w.message) for w in caught if not EXPECTED.search(str(w.message))]
    assert not unexpected, unexpected


@pytest.mark.parametrize("env_id, scenario", [("ConstrainedArm-v1", "paper"), ("ConstrainedArm-v1", "random_reference"),
                                              ("ConstrainedArmWall-v1", "paper"), ("ConstrainedArmWall-v1", "train"),
                                              ("ConstrainedArmOffsetCircle-v1", "paper"), ("ConstrainedArmOffsetCircle-v1", "test")])
def test_gymnasium_check_env(env_id, scenario):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, scenario=scenario, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    _check_no_unexpected(caught)


@pytest.mark.parametrize("env_id", ["ConstrainedArm-v1", "ConstrainedArmWall-v1", "ConstrainedArmOffsetCircle-v1"])
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(env_id).unwrapped, warn=True)
    _check_no_unexpected(caught)


def test_the_checkers_give_exactly_the_documented_advice_and_rescale_action_answers_sb3s():
    """docs/environment.md says which advice remains (a [-1, 1] action box, finite observation bounds):
    each is given, nothing else is, and after RescaleAction SB3 has no advice on the actions."""
    from gymnasium.utils.env_checker import check_env as gym_check
    from gymnasium.wrappers import RescaleAction
    from stable_baselines3.common.env_checker import check_env as sb3_check

    for env_id in ("ConstrainedArm-v1", "ConstrainedArm3Wall-v1"):
        env = gym.make(env_id).unwrapped
        # float32 torques (SB3 advises it; a float64 box draws its "cast errors" advice), float64 observations
        assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float64
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check(env)
            sb3_check(env, warn=True)
        said = " ".join(str(w.message) for w in caught)
        _check_no_unexpected(caught)
        assert "normalized space (range=[-1, 1]" in said and "symmetric and normalized Box action space" in said
        assert "minimum value is -infinity" in said and "maximum value is infinity" in said
        wrapped = RescaleAction(gym.make(env_id), np.float32(-1.0), np.float32(1.0))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sb3_check(wrapped, warn=True)
        assert not [w for w in caught if "action" in str(w.message).lower()], [str(w.message) for w in caught]
        obs, _ = wrapped.reset(seed=0)
        _, _, _, _, info = wrapped.step(np.ones(env.action_space.shape))
        np.testing.assert_allclose(info["torque"], env.action_space.high)  # +1 is the full torque


def _rollout(env, seed, n=300):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-5, 5, 2))
        out.append(np.append(obs, r))
        if te or tr:
            break
    return np.concatenate(out)


@pytest.mark.parametrize("scenario", ["paper", "random_reference"])
def test_same_seed_same_rollout(scenario):
    a = _rollout(gym.make("ConstrainedArm-v1", scenario=scenario), 7)
    b = _rollout(gym.make("ConstrainedArm-v1", scenario=scenario), 7)
    assert np.array_equal(a, b)


def test_random_reference_depends_on_seed():
    env = gym.make("ConstrainedArm-v1", scenario="random_reference")
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert not np.array_equal(o1, o2)


def test_a_pickled_env_is_rebuilt_from_its_arguments_and_replays_the_same_episodes():
    """Pickling (Gymnasium's EzPickle, as its MuJoCo envs) rebuilds the env from its constructor
    arguments: a clone taken mid-episode does not carry the episode, it replays any seed the same."""
    env = ConstrainedArmEnv(scenario="easy")
    env.reset(seed=3)
    for _ in range(10):
        env.step(np.array([1.0, -2.0]))
    clone = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError, match=r"^Call reset\(\) before step\(\)\.$"):
        clone.step(np.array([3.0, 1.0]))  # the episode did not come along
    clone.reset(seed=3)
    env.reset(seed=3)
    for _ in range(20):
        a, b = env.step(np.array([3.0, 1.0])), clone.step(np.array([3.0, 1.0]))
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]


def test_reward_is_sum_of_terms_and_info_is_consistent():
    env = gym.make("ConstrainedArm-v1")
    obs, _ = env.reset(seed=0)
    assert obs[4] == 0.0  # measured lambda at reset, as in the paper
    assert_allclose(np.degrees(obs[:2]), [-90.0, 80.0])
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs, r, te, tr, info = env.step(rng.uniform(-20, 20, 2))
        assert r == pytest.approx(info["reward_tracking"] + info["reward_force"] + info["reward_torque"], rel=1e-12)
        assert info["tracking_error"] == pytest.approx(obs[0] - obs[5])
        assert info["force_error"] == pytest.approx(obs[4] - obs[8])
        r_circle = env.unwrapped.plant.surface.radius
        assert info["normal_force"] == pytest.approx(2 * r_circle * obs[4])  # 2 r lambda
        if te or tr:
            break


def test_docstring_observation_table_matches_code():
    doc = ConstrainedArmEnv.__doc__
    rows = re.findall(r"^\s*\|\s*(\d+)\s*\|\s*`([^`]+)`", doc, flags=re.M)
    assert [int(i) for i, _ in rows] == list(range(len(OBS_NAMES)))
    assert tuple(name for _, name in rows) == OBS_NAMES
    assert ConstrainedArmEnv().observation_space.shape == (len(OBS_NAMES),)


def test_truncates_at_the_end_of_the_reference():
    env = gym.make("ConstrainedArm-v1", duration=0.05, control_period=0.005)
    env.reset(seed=0)
    steps = 0
    while True:
        *_, te, tr, info = env.step(np.zeros(2))
        steps += 1
        if te or tr:
            break
    assert tr and not te and steps == 10 and info["t"] == pytest.approx(0.05)


def test_terminates_on_tracking_error_with_reason():
    env = gym.make("ConstrainedArm-v1", max_tracking_error=math.radians(5))
    env.reset(seed=0)
    for _ in range(2000):
        *_, te, tr, info = env.step(np.zeros(2))
        if te or tr:
            break
    assert te and info["termination"] == "tracking_error"
    assert abs(info["tracking_error_deg"]) > 5


def test_actions_are_clipped_and_flagged():
    env = gym.make("ConstrainedArm-v1", torque_limit=10.0)
    env.reset(seed=0)
    *_, info = env.step(np.array([50.0, -3.0]))
    assert info["saturated"] and info["torque"].tolist() == [10.0, -3.0]


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_non_finite_action_raises(bad):
    env = gym.make("ConstrainedArm-v1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array(bad))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"control_period": 0.0}, "control_period must be a positive"),
        ({"duration": -1.0}, "duration must be a positive"),
        ({"params": None, "surface": crobot_gym.Circle(radius=3.0)}, "out of the arm's reach"),
        ({"n_substeps": 0}, "n_substeps must be an integer"),
        ({"reference": "nope"}, "Unknown reference"),
        ({"scenario": "nope"}, "Unknown scenario .nope.. Known scenarios: .*paper"),
    ],
)
def test_bad_construction_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ConstrainedArm-v1", **kwargs)


def test_render_rgb_array():
    env = gym.make("ConstrainedArm-v1", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2))
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # background, circle, links, force...


# ------------------------------------------------------------------ references
def test_paper_trajectory_is_velocity_continuous():
    ref = PaperTrajectory()
    ts = math.pi / 1.26
    assert math.degrees(ref(0.0)[0]) == pytest.approx(-90.0)
    assert math.degrees(ref(ts + 1)[0]) == pytest.approx(15.0)
    assert ref(ts - 1e-9)[1] == pytest.approx(0.0, abs=1e-6)


def test_random_trajectory_respects_bounds():
    spec = RandomTrajectory()
    for seed in range(5):
        traj = spec.sample(np.random.default_rng(seed), 5.0)
        t = np.linspace(0, 5, 5001)
        pos, vel, acc = np.array([traj(x) for x in t]).T
        lo, hi = spec.q1_range
        assert pos.min() >= lo - 1e-12 and pos.max() <= hi + 1e-12
        assert np.abs(vel).max() <= spec.max_velocity * (1 + 1e-6)
        assert np.abs(acc).max() <= spec.max_acceleration * (1 + 1e-3)
        assert_allclose(np.gradient(pos, t)[5:-5], vel[5:-5], atol=2e-3)  # vel is d pos/dt


def test_user_and_array_references():
    fn = lambda t: (-1.0 + 0.1 * t, 0.1, 0.0, 8.0)  # noqa: E731
    env = gym.make("ConstrainedArm-v1", reference=fn, duration=0.1)
    obs, _ = env.reset(seed=0)
    assert obs[0] == pytest.approx(-1.0) and obs[8] == 8.0
    t = np.linspace(0, 1, 11)
    arr = ArrayReference(t, -1 + 0 * t, 0 * t, 0 * t, 5 + t)
    env = gym.make("ConstrainedArm-v1", reference=arr, duration=0.5)
    obs, _ = env.reset(seed=0)
    assert obs[8] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="4 finite numbers"):
        UserReference(lambda t: (0.0, float("nan"), 0.0, 1.0))(0.0)
    with pytest.raises(ValueError, match="strictly increase"):
        ArrayReference(t[::-1], t, t, t, t)


def test_bad_actions_numbers_and_overflow_give_clear_outcomes():
    """Masked actions raise; NumPy scalars are accepted as a control period and a bool is not;
    stepping after the end warns; arithmetic that overflows ends the episode as non_finite."""
    import copy
    import warnings

    import gymnasium as gym

    from crobot_gym.model import ArmParams

    env = gym.make("ConstrainedArm-v1", control_period=np.float32(0.002)).unwrapped
    assert env.dt == pytest.approx(0.002)
    with pytest.raises(ValueError, match="positive finite number"):
        gym.make("ConstrainedArm-v1", control_period=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="masked"):
        env.step(np.ma.masked_array([0.0, 0.0], mask=[True, False]))
    clone = copy.deepcopy(env)  # a copy in the same state, not an unreset env
    np.testing.assert_array_equal(clone.step(np.zeros(2))[0], env.step(np.zeros(2))[0])
    short = gym.make("ConstrainedArm-v1", duration=0.004).unwrapped
    short.reset(seed=0)
    short.step(np.zeros(2))
    assert short.step(np.zeros(2))[3]  # truncated
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        short.step(np.zeros(2))
    assert any("after the episode ended" in str(w.message) for w in caught)
    huge = gym.make("ConstrainedArm-v1", params=ArmParams.paper().replace(g=1e30), nominal_params=ArmParams.paper()).unwrapped
    huge.reset(seed=0)
    *_, terminated, _, info = huge.step(np.zeros(2))
    assert terminated and info["termination"] == "non_finite" and np.all(np.isfinite(huge._obs))


@pytest.mark.parametrize("action", [np.zeros((1, 2)), np.zeros((2, 1)), np.zeros(3), np.array([1 + 1j, 0]), np.array(["a", "b"])])
def test_actions_of_the_wrong_shape_or_type_raise(action):
    import gymnasium as gym

    env = gym.make("ConstrainedArm-v1").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape \\(2,\\)"):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"nominal_params": 3}, "nominal_params must be a ArmParams (or a mapping of its fields), got int 3."),
        ({"params": "x"}, "params must be a ArmParams (or a mapping of its fields), got str 'x'."),
        ({"reward_weights": 5}, "reward_weights must be a RewardWeights (or a mapping of its fields), got int 5."),
        ({"max_joint_speed": 0}, "max_joint_speed must be a positive finite number, got 0."),
        ({"control_period": float("nan")}, "Scenario.control_period must be a positive finite number, got nan."),
        ({"surface": crobot_gym.Circle(radius=0.1)},
         "Circle radius 0.1 m is out of the arm's reach: a circle centred on joint 1 needs |l1 - l2| < r < l1 + l2, i.e. "
         "0.2 < r < 1.8 m (at the limits the constraint Jacobian is singular). Change Circle.radius or the link lengths."),
    ],
)
def test_construction_errors_say_exactly_what_is_wrong(kwargs, message):
    """The whole message, not a fragment of it: it names the argument, what it must be and what it got."""
    import re

    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        gym.make("ConstrainedArm-v1", **kwargs)
