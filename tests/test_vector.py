"""The batched env against N copies of the single env (SyncVectorEnv), on every scenario and
family of the suite, and its misuse errors."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import crobot_gym
import crobot_gym.tasks
from crobot_gym.envs.vector import ConstrainedArmVectorEnv
from crobot_gym.episodes import expand_names

SUITE = expand_names(["all", "train", "test"]) + ["train", "test"]  # every scenario, and the two families
# Rounding: the batched arithmetic (addition formulas for the sum angle, array reductions) differs
# from the single env's floats by an ulp or two; 1e-9 leaves four orders of magnitude above what
# a full episode accumulates (2.8e-14 measured) and is far below any physical effect.
TOL = 1e-9


def _pair(scenario, n, mode="next_step", **kw):
    kw = dict(scenario=scenario, **kw)
    v = ConstrainedArmVectorEnv(n, autoreset_mode=mode, **kw)
    sync_mode = gym.vector.AutoresetMode.SAME_STEP if mode == "same_step" else gym.vector.AutoresetMode.NEXT_STEP
    s = gym.make_vec("ConstrainedArm-v1", num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": sync_mode}, **kw)
    return v, s


def _assert_close(x, y, err_msg="") -> None:
    """``np.testing.assert_allclose(x, y, atol=TOL, rtol=0)``, which it calls (for its message)
    only where a cheap check of the same rule does not pass: equal shapes, every pair within
    ``TOL``, equal (infinities of one sign) or both NaN. The runs below compare about 130 000
    arrays; assert_allclose took 75 us each, about half of this file's time (a cProfile of the
    quick suite on 2026-12-25)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape == y.shape:
        with np.errstate(invalid="ignore"):
            ok = (np.abs(x - y) <= TOL) | (x == y) | (np.isnan(x) & np.isnan(y))
        if ok.all():
            return
    np.testing.assert_allclose(x, y, atol=TOL, rtol=0, err_msg=err_msg)


def _same_infos(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key, y in b.items():
        x = a[key]
        if isinstance(y, dict):
            _same_infos(x, y)
        elif key.startswith("_"):
            assert np.array_equal(x, y), key
        elif y.dtype == object:
            mask = b["_" + key]
            for p, q in zip(x[mask], y[mask]):
                assert (np.allclose(p, q, atol=TOL, rtol=0) if isinstance(q, np.ndarray) else p == q), key
        else:
            assert x.dtype == y.dtype, key
            mask = b["_" + key]
            _assert_close(x[mask], y[mask], err_msg=key)


def _run(v, s, steps, seed=3, low=-40, high=80):
    o1, i1 = v.reset(seed=seed)
    o2, i2 = s.reset(seed=seed)
    _assert_close(o1, o2)
    _same_infos(i1, i2)
    rng = np.random.default_rng(1)
    ends = terminations = 0
    for _ in range(steps):
        a = rng.uniform(low, high, (v.num_envs, v.single_action_space.shape[0]))  # strong enough that some episodes terminate
        r1, r2 = v.step(a), s.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            _assert_close(x, y)
        _same_infos(r1[4], r2[4])
        ends += int(np.sum(r1[2] | r1[3]))
        terminations += int(np.sum(r1[2]))
    return ends, terminations


@pytest.mark.parametrize("x, y, same", [
    ([1.0, np.nan, np.inf], [1.0 + 0.5 * TOL, np.nan, np.inf], True),
    ([1.0], [1.0 + 2 * TOL], False),
    ([np.nan], [0.0], False),
    ([np.inf], [-np.inf], False),
    ([np.inf], [1e308], False),
    ([1.0, 1.0], [1.0], False),
])  # fmt: skip
def test_the_cheap_comparison_passes_and_fails_as_assert_allclose(x, y, same):
    try:
        np.testing.assert_allclose(x, y, atol=TOL, rtol=0)
    except AssertionError:
        assert not same
        with pytest.raises(AssertionError):
            _assert_close(x, y)
    else:
        assert same
        _assert_close(x, y)


@pytest.mark.parametrize("scenario", SUITE)
def test_batched_matches_sync_vector_env_on_every_scenario(scenario):
    """Observations, rewards, terminations, truncations and infos (values, masks, dtypes) agree
    step for step, through next-step autoresets, with terminations and truncations both exercised
    (a 0.1 s episode, a 0.5 deg tracking bound and random torques)."""
    v, s = _pair(scenario, 4, duration=0.1, max_tracking_error=np.radians(0.5))
    ends, terminations = _run(v, s, 120)
    assert ends > 8 and terminations > 0


# The other tasks (crobot_gym.tasks): a wall and an off-centre circle, where L(q1) varies and the
# plants of a family do not stack (each member integrates on its own).
TASK_SUITE = [f"{t}:{s}" for t in ("wall", "offset_circle") for s in ("paper", "hard", "radius_error", "disturbance", "test", "train")]


@pytest.mark.parametrize("scenario", TASK_SUITE)
def test_batched_matches_sync_vector_env_on_the_other_tasks(scenario):
    v, s = _pair(scenario, 4, duration=0.1, max_tracking_error=np.radians(0.5))
    ends, terminations = _run(v, s, 120)
    assert ends > 8 and terminations > 0


@pytest.mark.parametrize("env_id", ["ConstrainedArmWall-v1", "ConstrainedArmOffsetCircle-v1"])
def test_the_task_ids_make_their_task_in_both_envs(env_id):
    """gym.make and gym.make_vec of a task's id run that task (its surface), batched or not."""
    single = gym.make(env_id)
    batched = gym.make_vec(env_id, num_envs=2)
    sync = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync")
    surface = crobot_gym.tasks.get_task(single.unwrapped.task_name).surface
    assert single.unwrapped.plant.surface == surface and batched.plants[0].surface == surface
    o1, _ = batched.reset(seed=0)
    o2, _ = sync.reset(seed=0)
    o3, _ = single.reset(seed=0)
    np.testing.assert_allclose(o1, o2, atol=TOL, rtol=0)
    np.testing.assert_allclose(o1[0], o3, atol=TOL, rtol=0)
    a = np.array([[5.0, -3.0], [20.0, 10.0]])
    np.testing.assert_allclose(batched.step(a)[0], sync.step(a)[0], atol=TOL, rtol=0)


@pytest.mark.parametrize("scenario", ["paper", "hard", "test", "train_medium"])
def test_same_step_autoreset_matches_sync(scenario):
    """Same-step autoreset: final_obs, final_info and the reset observation as SyncVectorEnv gives them."""
    v, s = _pair(scenario, 3, mode="same_step", duration=0.05, max_tracking_error=np.radians(0.5))
    ends, _ = _run(v, s, 80)
    assert ends > 5


def test_family_arms_draw_their_own_members_and_fixed_members_equal_the_member_env():
    v = ConstrainedArmVectorEnv(12, scenario="test", duration=0.02)
    _, info = v.reset(seed=0)
    assert len(set(info["scenario"])) > 1  # each arm drew its member
    assert info["episode_seed"].dtype == np.int64 and len(set(info["episode_seed"])) == 12
    fixed = ConstrainedArmVectorEnv(2, scenario=["test_nominal", "test_hard"], arm_members=[1, 0], duration=0.02)
    obs, info = fixed.reset(seed=[5, 6])
    assert list(info["scenario"]) == ["test_hard", "test_nominal"]
    single = gym.make("ConstrainedArm-v1", scenario="test_hard", duration=0.02)
    o, _ = single.reset(seed=5)
    np.testing.assert_allclose(obs[0], o, atol=TOL, rtol=0)


def test_deterministic_reference_is_tabulated_once_random_ones_per_env():
    v = ConstrainedArmVectorEnv(16, duration=0.1)
    v.reset(seed=0)
    assert v._refs.shape[0] == 1  # the paper reference: one shared table
    v = ConstrainedArmVectorEnv(4, scenario="random_reference", duration=0.1)
    v.reset(seed=0)
    assert v._refs.shape[0] == 5 and not np.array_equal(v._refs[1], v._refs[2])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"backend": "mujoco"}, "analytic backend only"),
        ({"num_envs": 0}, "num_envs must be"),
        ({"num_envs": True}, "num_envs must be"),
        ({"render_mode": "rgb_array"}, "does not render"),
        ({"autoreset_mode": "never"}, "autoreset_mode"),
        ({"arm_members": [0, 5]}, "arm_members"),
    ],
)
def test_unsupported_configurations_say_what_to_do(kwargs, match):
    kwargs = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        ConstrainedArmVectorEnv(**kwargs)


def test_misuse_raises_as_sync_vector_env_does():
    v, s = _pair("paper", 3)
    for env in (v, s):
        with pytest.raises(ResetNeeded):
            env.step(np.zeros((3, 2)))
        with pytest.raises(ValueError, match="length must match num_envs=3"):
            env.reset(seed=[0, 1])
    v.reset(seed=0)
    for bad in (np.zeros((2, 2)), np.zeros(6), np.zeros((3, 2), dtype=complex), np.full((3, 2), "a")):
        with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
            v.step(bad)
    a = np.zeros((3, 2))
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"sub-envs \[1\]"):
        v.step(a)


def test_make_vec_imports_neither_torch_nor_sb3():
    code = ("import sys, gymnasium as gym, crobot_gym\nfor i in ('ConstrainedArm-v1', 'ConstrainedArm3Wall-v1'):\n"
            "    v = gym.make_vec(i, num_envs=4); v.reset(seed=0); v.step(v.action_space.sample())\n"
            "print(any(m in sys.modules for m in ('torch', 'stable_baselines3')))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_sb3_adapter_trains():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv

    from agents.vec_env import SB3VecEnv

    venv = SB3VecEnv(8, seed=0, duration=0.1)
    assert isinstance(venv, VecEnv)
    assert venv.get_attr("dt") == [0.002] * 8 and len(venv.env_method("close")) == 8
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


def test_a_family_mixing_seeded_and_unseeded_members_resets():
    v = ConstrainedArmVectorEnv(6, scenario=["paper", "test_easy"], duration=0.02)
    _, info = v.reset(seed=0)
    assert info["episode_seed"].dtype == object and set(info["scenario"]) == {"paper", "test_easy"}


class _Push(crobot_gym.perturbations.Perturbation):
    """A user's plant torque with no stacked form (Runtime.stacked is None): the batched env
    then runs the members' torques one by one."""

    kind = "push"

    def runtime(self, n, dt, duration, joints=2):
        class _Rt(crobot_gym.perturbations.Runtime):
            has_torque = True

            def torque(self, idx, t, q, qd):
                return -0.3 * qd[0] + 0.5 * np.sin(7.0 * t), 0.2 * np.cos(q[0])

        return _Rt(n, dt, duration, joints)


@pytest.mark.parametrize("with_user_torque", [False, True])
def test_stacked_plant_torques_match_the_members_with_orders_repeats_and_user_torques(with_user_torque):
    """A family whose members list the torque kinds in different orders, one kind twice, and
    (second case) a user's torque without a stacked form: the batched env's one-pass torques
    (perturbations.stacked_torque_fn) equal each member's own, against SyncVectorEnv."""
    from crobot_gym.perturbations import ImpulseDisturbance, JointFriction, NoiseDisturbance, StepDisturbance
    from crobot_gym.references import REFERENCES
    from crobot_gym.scenarios import Scenario, register_family, register_scenario

    extra = (_Push(),) if with_user_torque else ()
    members = {
        "mix_a": (JointFriction(0.3, 0.4), NoiseDisturbance((0.8, 0.2)), StepDisturbance((2.0, -1.0), 0.02), *extra),
        "mix_b": (StepDisturbance((1.0, 0.5), 0.004, 0.012), JointFriction(0.1, 0.2), JointFriction(0.2, 0.1),
                  ImpulseDisturbance((6.0, 1.0), 0.004, count=3)),
        "mix_c": (ImpulseDisturbance((4.0, 0.0), 0.004, times=(0.004, 0.006)), NoiseDisturbance((0.5, 0.5), 10.0)),
        "mix_d": (),
    }  # fmt: skip
    for name, perts in members.items():
        register_scenario(name, lambda name=name, perts=perts: Scenario(name=name, reference=REFERENCES["random"](),
                                                                        perturbations=perts, episode_seeds=(0, 1000)),
                          overwrite=True)  # fmt: skip
    register_family("mix", tuple(members), overwrite=True)
    # 0.04 s episodes: the steps and pulses act before the random torques end most of them
    v, s = _pair("mix", 8, duration=0.04, max_tracking_error=np.radians(1.0))
    ends, terminations = _run(v, s, 120)
    assert len(set(v.member)) > 2 and ends > 8 and terminations > 0


def test_each_stacked_torque_is_its_members_torque_bit_for_bit():
    """Each built-in kind's one-pass torque over a batch of arms from two members
    (``Runtime.stacked``, one array operation per term over every joint) against each member's
    own ``torque`` on its arms, bit for bit (int64 views), at 200 random times and states:
    friction, steps, noise, and pulses that overlap with opposite signs (the first one wins)."""
    from crobot_gym.perturbations import ImpulseDisturbance, JointFriction, NoiseDisturbance, StepDisturbance

    rng = np.random.default_rng(5)
    kinds = [(JointFriction((0.3, 0.1), (0.4, 0.7)), JointFriction(0.2, 0.05, smoothing=0.02)),
             (StepDisturbance((2.0, -1.0), 0.01, 0.03), StepDisturbance((0.5, 4.0), 0.02)),
             (NoiseDisturbance((0.8, 0.2)), NoiseDisturbance((0.5, 0.5), 10.0)),
             (ImpulseDisturbance((6.0, 1.0), 0.01, count=4), ImpulseDisturbance((3.0, 2.0), 0.02, times=(0.01, 0.015, 0.02)))]  # fmt: skip
    for pa, pb in kinds:
        ra, rb = pa.runtime(3, 0.002, 0.05), pb.runtime(2, 0.002, 0.05)
        for rt in (ra, rb):
            for i in range(rt.n):
                rt.reset(i, np.random.default_rng(int(rng.integers(1 << 30))))
        if isinstance(pa, ImpulseDisturbance):  # pulses that overlap with opposite signs
            ra.start[0], ra.sign[0] = (0.010, 0.015, 0.030, 0.040), (1.0, -1.0, -1.0, 1.0)
        pos_a, pos_b = np.array([0, 2, 4]), np.array([1, 3])  # the batch's arms: a, b, a, b, a
        fn = type(ra).stacked([(ra, pos_a, np.arange(3)), (rb, pos_b, np.arange(2))], 5)
        for _ in range(200):
            t = rng.uniform(0.0, 0.05, 5)
            q, qd = tuple(rng.normal(0, 1, (2, 5))), tuple(rng.normal(0, 3, (2, 5)))
            got = np.asarray(fn(t, q, qd), dtype=np.float64)
            for rt, pos in ((ra, pos_a), (rb, pos_b)):
                want = np.asarray(rt.torque(np.arange(len(pos)), t[pos], tuple(x[pos] for x in q), tuple(x[pos] for x in qd)),
                                  dtype=np.float64)  # fmt: skip
                assert np.array_equal(got[:, pos].view(np.int64), want.view(np.int64)), (type(rt).__name__, t[pos])


@pytest.mark.parametrize("env_id", ["ConstrainedArm-v1", "ConstrainedArmWall-v1"])
def test_a_familys_stacked_torques_are_each_members_own_sum_bit_for_bit(env_id):
    """The test family's plant torques in one pass (the batched env's ``_stacked_torques``) give
    each arm its member's own sum (``EpisodePerturbations.torque_fn``) bit for bit, at 3 000
    times (half inside test_hard's pulses) and random states: each arm's terms summed in its
    member's order (friction, then step, pulses, noise: test_easy lists the noise before the step
    is seen), a kind its member lacks adding an exact 0. A family stepped in one call then gives
    every arm the episode its member gives it alone (wall:test_hard's seed 3 moved by an ulp at a
    pulse, t = 3.156 s, while the kinds took the order they were first seen in)."""
    env = gym.make_vec(env_id, num_envs=8, scenario="test", arm_members=np.arange(8) % 4).unwrapped
    env.reset(seed=3)
    live = env._all_arms
    groups = list(env._groups(live))
    stacked = env._stacked_torques(live, groups)
    own = [(idx, env._perts[m].torque_fn(idx)) for m, idx in groups]
    hard = groups[3][1]
    pulses = next(r for r in env._perts[3].torques if type(r).__name__ == "_Impulse")
    rng = np.random.default_rng(8)
    starts = pulses.start[hard].ravel()
    times = np.concatenate([rng.uniform(0.0, 5.0, 1500), rng.choice(starts, 1500) + rng.uniform(0.0, pulses.p.width, 1500)])
    for t in times:
        at = np.full(8, t)
        q, qd = tuple(rng.normal(0.9, 0.3, (2, 8))), tuple(rng.normal(0, 2, (2, 8)))
        got = np.asarray(stacked(at, q, qd), dtype=np.float64)
        for idx, fn in own:
            if fn is None:  # a member without plant torques: its arms get exact zeros
                assert not got[:, idx].any()
                continue
            want = np.asarray(fn(at[idx], tuple(x[idx] for x in q), tuple(x[idx] for x in qd)), dtype=np.float64)
            assert np.array_equal(got[:, idx].view(np.int64), want.view(np.int64)), (t, idx)


def test_the_sum_of_torque_terms_is_the_row_by_row_sum_of_any_rows():
    """The plant torques' sum (``batching._summed``) over terms that give a (joints, n) array,
    rows of one shape, or (a user's runtime) a number beside arrays: each joint's row is the sum
    of the terms' rows in order, time-only ones first, bit for bit."""
    from crobot_gym.perturbations.batching import _summed

    rng = np.random.default_rng(3)
    rows = [rng.normal(size=(3, 4)) for _ in range(4)]
    terms = [lambda t, q, qd: rows[0], lambda t, q, qd: tuple(rows[1]),
             lambda t, q, qd: [rows[2][0], 0.25, rows[2][2]], lambda t, q, qd: (1.5, -2.0, 0.0)]  # fmt: skip
    got = _summed(terms[:2], terms[2:])(np.zeros(4), None, None)
    want = [0.0 + rows[0][j] + rows[1][j] + (0.25 if j == 1 else rows[2][j]) + (1.5, -2.0, 0.0)[j] for j in range(3)]
    assert np.array_equal(np.asarray(got).view(np.int64), np.array(want).view(np.int64))


class _NanPush(crobot_gym.perturbations.Perturbation):
    """A plant torque that turns NaN on joint 1 from t = 10 ms: the step that meets it is
    non-finite. A subclass sets another ``value`` and ``start``, or ``arm`` (one arm alone, on
    every joint)."""

    kind = "nan_push"
    value, start, arm = np.nan, 0.01, None

    def runtime(self, n, dt, duration, joints=2):
        value, start, arm = self.value, self.start, self.arm

        class _Rt(crobot_gym.perturbations.Runtime):
            has_torque = True

            def torque(self, idx, t, q, qd):
                if arm is None:
                    return (np.where(np.asarray(t) >= start, value, 0.0) + 0.0 * qd[0],) + tuple(0.0 * x for x in qd[1:])
                return tuple(np.where(np.asarray(idx) == arm, value, 0.0) + 0.0 * x for x in qd)

        return _Rt(n, dt, duration, joints)


def test_a_non_finite_step_rolls_back_to_the_last_finite_state_in_the_batched_env():
    """A family of a member whose plant torque turns NaN at 10 ms and one that stays finite: the
    batched env rolls back only the arms that met it (non_finite, the state before the step, a
    finite observation and reward) and steps the others on, as SyncVectorEnv of single envs does."""
    from crobot_gym.scenarios import Scenario, register_family, register_scenario

    register_scenario("nan_push", lambda: Scenario(name="nan_push", perturbations=(_NanPush(),)), overwrite=True)
    register_family("nan_or_not", ("nan_push", "paper"), overwrite=True)
    v, s = _pair("nan_or_not", 6, duration=0.03)
    ends, terminations = _run(v, s, 40, low=-5, high=5)
    assert terminations > 0 and len(set(v.member)) == 2
    v.reset(seed=3)
    for _ in range(5):
        obs0, *_ = v.step(np.zeros((6, 2)))
    q0, qd0, lam0 = v.q1.copy(), v.qd1.copy(), v.lam.copy()
    obs, reward, term, _, info = v.step(np.zeros((6, 2)))
    nan_arms = np.array([v.members[m].name == "nan_push" for m in v.member])
    assert nan_arms.any() and (~nan_arms).any()
    np.testing.assert_array_equal(term, nan_arms)
    assert all(info["termination"][nan_arms] == "non_finite")
    np.testing.assert_array_equal(v.q1[nan_arms], q0[nan_arms])
    np.testing.assert_array_equal(v.qd1[nan_arms], qd0[nan_arms])
    np.testing.assert_array_equal(v.lam[nan_arms], lam0[nan_arms])
    np.testing.assert_array_equal(obs[nan_arms, :5], obs0[nan_arms, :5])
    assert np.all(v.q1[~nan_arms] != q0[~nan_arms])
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))


@pytest.mark.parametrize("task", ["circle", "wall3"])
def test_a_state_past_max_state_is_rolled_back_as_diverged_by_every_env(task, monkeypatch):
    """A finite state past MAX_STATE counts as diverged, as inf and NaN do: the fuzz run's torque
    limit of 1.4e29 N m drove a state to 1e207, finite, and its force error squared to a -inf
    reward. No torque the env now admits gets there (the limit is at most 1e6 N m, and larger plant
    torques overflow to inf first), so the bound is lowered to 3 (rad, rad/s, N/m) here: strong
    torques pass it within a few steps. The single, the batched and the three-link env end that
    step as non_finite, back on the state before it (every value within the bound), and the
    batched env agrees with SyncVectorEnv step for step."""
    import crobot_gym.envs.task as task_module
    from crobot_gym.envs.planar_arm import PlanarArmVectorEnv

    monkeypatch.setattr(task_module, "MAX_STATE", 3.0)
    kw = dict(duration=0.2, max_joint_speed=1e3, max_tracking_error=3.0, charge_termination=False)
    if task == "circle":
        v, s = _pair("paper", 2, **kw)
        ends, terminations = _run(v, s, 60, low=100, high=150)
        assert terminations >= 2
    else:
        v = PlanarArmVectorEnv(2, task="wall3", **kw)
    v.reset(seed=0)
    for _ in range(100):
        before = np.column_stack([v.q1, v.qd1, v.lam])
        obs, reward, term, _, info = v.step(np.full((2, v.n_joints), 150.0))
        if term.any():
            break
    assert list(info["termination"][term]) == ["non_finite"] * int(term.sum())
    np.testing.assert_array_equal(np.column_stack([v.q1, v.qd1, v.lam])[term], before[term])
    assert np.all(np.abs(before[term]) <= 3.0) and np.all(np.isfinite(reward))


def test_a_start_out_of_reach_is_named_as_in_the_single_env():
    from crobot_gym.scenarios import Scenario

    for env in (ConstrainedArmVectorEnv(2, task="wall", scenario=Scenario("s", initial_q1=3.0)),
                gym.make("ConstrainedArmWall-v1", scenario=Scenario("s", initial_q1=3.0))):  # fmt: skip
        with pytest.raises(ValueError, match=r"^The initial angle q1 = 171.89 deg puts the end-effector out of reach of the "
                                             r"surface; start inside the reachable arc\.$"):  # fmt: skip
            env.reset(seed=0)
