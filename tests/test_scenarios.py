"""The scenario suite: each perturbation does what it claims, families, YAML, parallel runs."""

import math

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import crobot_gym  # noqa: F401
from crobot_gym import perturbations as P
from crobot_gym.episodes import expand_names, get_scenario, on_task
from crobot_gym.evaluation import evaluate
from crobot_gym.model import ArmParams, Circle
from crobot_gym.scenario_io import ScenarioFileError, load_scenario, save_scenario, scenario_from_dict
from crobot_gym.scenarios import Scenario, list_families
from crobot_gym.suite import LEVELS, SINGLE_FACTOR, TEST_SEEDS, TRAIN_SEEDS

PAPER = ArmParams.paper()


def make(perts=(), **kw):
    sc = Scenario(name="t", perturbations=tuple(perts), **kw.pop("scenario_kw", {}))
    return gym.make("ConstrainedArm-v1", scenario=sc, **kw)


def run(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out, infos = [obs], []
    for a in actions:
        obs, *_, info = env.step(a)
        out.append(obs)
        infos.append(info)
    return np.array(out), infos


ACTIONS = [np.array([3.0 * math.sin(0.01 * k), 12.0]) for k in range(300)]


# ------------------------------------------------------- parametric: plant only
@pytest.mark.parametrize(
    "pert, expected",
    [
        (P.Payload(0.3), PAPER.replace(m2=0.8)),
        (P.MassMismatch(m1_scale=1.5, m2_scale=0.5), PAPER.replace(m1=0.75, m2=0.25)),
        (P.LengthMismatch(l1_scale=1.1), PAPER.replace(l1=1.1)),
        (P.RotorInertia((0.2, 0.1)), PAPER.replace(rotor_inertia=(0.2, 0.1))),
    ],
)
def test_parametric_perturbations_change_the_plant_not_the_nominal(pert, expected):
    env = make([pert]).unwrapped
    assert env.plant.params == expected
    assert env.control_context.nominal.params == PAPER
    assert env.plant.surface == Circle.paper()


def test_radius_error_changes_the_true_surface_only():
    env = make([P.RadiusError(0.02)]).unwrapped
    assert env.plant.surface.radius == pytest.approx(Circle.paper().radius + 0.02)
    assert env.control_context.nominal.surface == Circle.paper()
    _, infos = run(env, ACTIONS[:20])
    assert max(abs(i["constraint_residual"]) for i in infos) < 1e-12  # on the true circle


# ------------------------------------------------------------ sensors
def test_delay_shifts_the_sensor_signals_by_exactly_k_periods():
    k = 3
    ref, _ = run(make(), ACTIONS)
    late, _ = run(make([P.Delay(k)]), ACTIONS)
    assert np.array_equal(late[k:, :5], ref[:-k, :5])  # q, q', lambda: k periods late
    assert np.array_equal(late[:k + 1, :5], np.repeat(ref[:1, :5], k + 1, axis=0))
    assert np.array_equal(late[:, 5:], ref[:, 5:])  # references are not delayed


def test_force_sensor_bias_noise_and_lowpass():
    ref, _ = run(make(), ACTIONS)
    biased, infos = run(make([P.ForceSensor(noise_std=0.0, bias=0.7)]), ACTIONS)
    assert_allclose(biased[1:, 4], ref[1:, 4] + 0.7, atol=1e-12)
    assert np.array_equal(biased[:, :4], ref[:, :4])
    assert [i["lambda"] for i in infos] == list(ref[1:, 4])  # info keeps the true lambda
    noisy, _ = run(make([P.ForceSensor(noise_std=0.5)]), ACTIONS)
    assert np.std(noisy[1:, 4] - ref[1:, 4]) == pytest.approx(0.5, rel=0.15)
    tau, dt = 0.01, 0.002
    filt, _ = run(make([P.ForceSensor(noise_std=0.0, time_constant=tau)]), ACTIONS)
    a = 1 - math.exp(-dt / tau)
    y, expected = 0.0, []
    for lam in ref[1:, 4]:
        y += a * (lam - y)
        expected.append(y)
    assert_allclose(filt[1:, 4], expected, atol=1e-12)


def test_encoder_noise_touches_only_the_encoders():
    ref, _ = run(make(), ACTIONS)
    noisy, _ = run(make([P.EncoderNoise(angle_std=1e-3, velocity_std=1e-2)]), ACTIONS)
    assert np.std(noisy[:, 0] - ref[:, 0]) == pytest.approx(1e-3, rel=0.2)
    assert np.std(noisy[:, 2] - ref[:, 2]) == pytest.approx(1e-2, rel=0.2)
    assert np.array_equal(noisy[:, 4:], ref[:, 4:])


# ------------------------------------------------------------ actuators
def test_saturation_and_lag():
    _, infos = run(make([P.Saturation(5.0)]), ACTIONS[:10])
    assert all(np.abs(i["torque"]).max() <= 5.0 for i in infos)
    assert infos[0]["torque_command"][1] == 12.0
    tau, dt = 0.01, 0.002
    _, infos = run(make([P.ActuatorLag(tau)]), [np.array([0.0, 10.0])] * 20)
    a = 1 - math.exp(-dt / tau)
    assert_allclose([i["torque"][1] for i in infos], [10 * (1 - (1 - a) ** (k + 1)) for k in range(20)], atol=1e-12)


# ------------------------------------------------------- torques on the plant
NO_G = ArmParams.paper().replace(g=0.0)


def _free(perts, backend="analytic", n=500, qd0=1.0):
    kw = {"scenario_kw": {"plant": NO_G, "nominal": NO_G, "initial_qd1": qd0}}
    if backend != "analytic":
        kw["backend"] = "mujoco"
    obs, infos = run(make(perts, **kw), [np.zeros(2)] * n)
    return obs, infos


D11 = (0.5 + 0.5) * 1.0 + 0.5 * 0.64 + 2 * 0.5 * 0.8 * math.cos(math.radians(80))  # L^T D L on the circle


def test_viscous_friction_decays_the_speed_exponentially():
    b = 0.3
    obs, _ = _free([P.JointFriction(viscous=(b, 0.0), coulomb=0.0)])
    t = np.arange(len(obs)) * 0.002
    assert_allclose(obs[:, 2], np.exp(-b * t / D11), rtol=1e-7)


def test_coulomb_friction_decelerates_at_its_level():
    obs, _ = _free([P.JointFriction(viscous=0.0, coulomb=(0.5, 0.0))], n=200, qd0=2.0)
    t = np.arange(len(obs)) * 0.002
    assert_allclose(obs[:, 2], 2.0 - 0.5 / D11 * t, rtol=1e-6)  # tanh(qd/0.01) = 1 here


def test_step_disturbance_and_same_on_both_backends():
    pert = [P.StepDisturbance(torque=(2.0, 0.0), t_start=0.2)]
    obs, _ = _free(pert, qd0=0.0)
    t = np.arange(len(obs)) * 0.002
    assert_allclose(obs[:, 2], np.where(t > 0.2, 2.0 / D11 * (t - 0.2), 0.0), atol=1e-9)
    mj, _ = _free(pert, backend="mujoco", qd0=0.0)
    assert_allclose(mj[:, :4], obs[:, :4], atol=1e-5)
    fr = [P.JointFriction(viscous=0.3, coulomb=0.2)]
    assert_allclose(_free(fr, backend="mujoco")[0][:, :4], _free(fr)[0][:, :4], atol=1e-5)


def test_random_disturbances_follow_the_episode_seed():
    env = make([P.NoiseDisturbance(std=(1.0, 0.0), bandwidth=5.0), P.ImpulseDisturbance(count=2)], scenario_kw={"plant": NO_G, "nominal": NO_G})
    a, _ = run(env, [np.zeros(2)] * 300, seed=4)
    b, _ = run(env, [np.zeros(2)] * 300, seed=4)
    c, _ = run(env, [np.zeros(2)] * 300, seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    rt = P.NoiseDisturbance(std=(2.0, 0.0), bandwidth=5.0).runtime(1, 0.002, 200.0)
    rt.reset(0, np.random.default_rng(0))
    x = rt.torque(np.zeros(100_000, dtype=int), np.arange(100_000) * 0.002, (0, 0), (0, 0))[0]
    assert np.std(x) == pytest.approx(2.0, rel=0.1)
    lag = round(1 / (2 * math.pi * 5.0) / 0.002)  # one time constant: correlation exp(-1)
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1), abs=0.05)


def test_the_noise_filter_gives_scipys_lfilter_bits():
    """The noise's compiled first-order filter (``_first_order``) against the
    ``scipy.signal.lfilter`` call it replaced, bit for bit (int64 views: a one-ulp change of a
    sample fails), on 300 random sequences of 1 to 3 joints and the bandwidths of the suite."""
    from scipy.signal import lfilter

    from crobot_gym.perturbations.runtime import _first_order

    rng = np.random.default_rng(0)
    for trial in range(300):
        n, d = int(rng.integers(2, 3000)), int(rng.integers(1, 4))
        a = math.exp(-2 * math.pi * rng.uniform(0.5, 50.0) * 0.002) if trial % 2 else float(rng.uniform(0.0, 1.0))
        w = rng.standard_normal((n, d)) * math.sqrt(1 - a * a)
        x = np.empty((n, d))
        x[0] = rng.standard_normal(d)
        y = x.copy()
        y[1:] = lfilter([1.0], [1.0, -a], w[1:], axis=0, zi=(a * y[0])[None, :])[0]
        _first_order(x, a, w)
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), (trial, n, d, a)


@pytest.mark.parametrize("chunk", [1, 7, 256])
def test_a_normal_stream_draws_one_standard_normal_call_per_draw_whatever_its_chunk(chunk):
    """NormalStream draws each arm's generator in chunks; its values are those of one
    ``rng.standard_normal(d)`` call per draw (what its docstring and the sensors' bits rely on),
    for one arm and a batch's arms, across several refills."""
    from crobot_gym.perturbations.runtime import NormalStream

    stream = NormalStream(4, 3, chunk=chunk)
    for i in range(4):
        stream.reset(i, np.random.default_rng(i))
    want = [np.random.default_rng(i) for i in range(4)]
    for step in range(40):
        arms = np.array([0, 2, 3]) if step % 3 else np.arange(4)
        got = stream.draw(int(arms[0])) if step % 5 == 4 else stream.draw(arms)
        expected = want[arms[0]].standard_normal(3) if step % 5 == 4 else np.array([want[i].standard_normal(3) for i in arms])
        assert np.array_equal(got, expected), step


SENSOR_CHAINS = {
    "force, encoder, delay": [P.ForceSensor(noise_std=0.3, bias=0.5, time_constant=0.01), P.EncoderNoise(1e-3, 1e-2), P.Delay(3)],
    "delay, force without noise": [P.Delay(2), P.ForceSensor(noise_std=0.0, time_constant=0.004)],
    "two force sensors (one by one)": [P.ForceSensor(noise_std=0.3, bias=0.5, time_constant=0.01),
                                       P.ForceSensor(noise_std=0.0, time_constant=0.004), P.EncoderNoise(1e-3, 1e-2), P.Delay(3)],
}  # fmt: skip


@pytest.mark.parametrize("chain", list(SENSOR_CHAINS))
def test_the_batch_sensors_and_actuators_give_each_arms_one_arm_bits(chain):
    """A batch's sensors and actuators in their compiled loops (a member's sensors in one call
    where each is a built-in kind once, else one by one: the force sensor with and without noise,
    the encoders' noise with its draws in the same loop, the delay; the lag) against one runtime
    per arm called with the arm's index and row (the single env's NumPy arithmetic), bit for bit,
    over 600 steps (past two refills of the noise streams' 256-draw chunks), on the batch's arms
    and on a member's subset of them."""
    from crobot_gym.perturbations import EpisodePerturbations

    sensors = SENSOR_CHAINS[chain]
    actuators = [P.ActuatorLag(0.02), P.Saturation(5.0)]
    n, rng = 5, np.random.default_rng(3)
    batch = EpisodePerturbations(sensors + actuators, n)
    assert (batch._sense_plan is None) == ("one by one" in chain)
    ones = [EpisodePerturbations(sensors + actuators, 1) for _ in range(n)]
    for i in range(n):
        batch.reset(i, np.random.default_rng(10 + i))
        ones[i].reset(0, np.random.default_rng(10 + i))
    arms = np.arange(n)
    for k in range(600):
        idx = arms if k < 300 else np.array([1, 2, 4])  # every arm, then a member's arms
        m, u = rng.normal(0.0, 2.0, (len(idx), 5)), rng.normal(0.0, 8.0, (len(idx), 2))
        steps = np.full(len(idx), k, dtype=np.int64)
        got_m, got_u = batch.sense(idx, steps, m), batch.actuate(idx, steps, u)
        for r, i in enumerate(idx):
            want_m, want_u = ones[i].sense(0, k, m[r]), ones[i].actuate(0, k, u[r])
            assert np.array_equal(got_m[r].view(np.int64), np.asarray(want_m).view(np.int64)), (k, i)
            assert np.array_equal(got_u[r].view(np.int64), np.asarray(want_u).view(np.int64)), (k, i)


def test_contact_properties_reach_mujoco_only():
    pert = P.ContactProperties(stiffness=1234.0, damping=5.0, friction=0.3)
    env = make([pert], backend="mujoco", surface_model="contact").unwrapped
    assert 'solref="-1234 -5"' in env.backend.xml and 'friction="0.3 0 0"' in env.backend.xml
    assert make([pert]).unwrapped.plant.params == PAPER


# ------------------------------------------------------------ scenarios & families
def test_suite_names_and_reproducibility():
    assert set(LEVELS) == {"nominal", "easy", "medium", "hard"}
    assert set(SINGLE_FACTOR) == {"payload", "friction", "disturbance", "sensor_noise", "delay", "saturation", "radius_error", "soft_contact"}
    assert expand_names(["all"])[0] == "paper" and len(expand_names(["all"])) == 13
    for name in ("hard", "test_medium"):
        env = gym.make("ConstrainedArm-v1", scenario=name)
        a, _ = run(env, ACTIONS[:100], seed=2)
        b, _ = run(env, ACTIONS[:100], seed=2)
        assert np.array_equal(a, b)


def test_train_and_test_families_do_not_overlap():
    fam = list_families()
    assert set(fam["train"]).isdisjoint(fam["test"])
    assert TRAIN_SEEDS[1] <= TEST_SEEDS[0]
    for name in fam["train"]:
        assert get_scenario(name).episode_seeds == TRAIN_SEEDS
    for name in fam["test"]:
        assert get_scenario(name).episode_seeds == TEST_SEEDS
    env = gym.make("ConstrainedArm-v1", scenario="train")
    seen = set()
    env.reset(seed=0)
    for _ in range(40):  # as SB3 resets: without a seed after the first
        _, info = env.reset()
        assert TRAIN_SEEDS[0] <= info["episode_seed"] < TRAIN_SEEDS[1]
        seen.add(info["scenario"])
    assert seen == set(fam["train"])
    test_env = gym.make("ConstrainedArm-v1", scenario="test_nominal")
    train_env = gym.make("ConstrainedArm-v1", scenario="train_nominal")
    for seed in range(5):
        o1, i1 = test_env.reset(seed=seed)
        o2, i2 = train_env.reset(seed=seed)
        assert i1["episode_seed"] == TEST_SEEDS[0] + seed and i2["episode_seed"] == seed
        assert not np.array_equal(o1, o2)
    # Any seed works (what rl-zoo3 and make_vec_env pass): a large one is hashed into the range,
    # so the families stay disjoint, and the same seed gives the same episode.
    for big in (TEST_SEEDS[1], 2694063769, 2**63):
        _, info = test_env.reset(seed=big)
        assert TEST_SEEDS[0] <= info["episode_seed"] < TEST_SEEDS[1]
        assert test_env.reset(seed=big)[1]["episode_seed"] == info["episode_seed"]


def test_family_members_must_share_what_controllers_are_told():
    from crobot_gym.scenarios import register_family, register_scenario

    register_scenario("odd_nominal", lambda: Scenario(name="odd_nominal", nominal=PAPER.replace(m2=2.0)), overwrite=True)
    register_family("odd_family", ("paper", "odd_nominal"), overwrite=True)
    with pytest.raises(ValueError, match="must share nominal"):
        gym.make("ConstrainedArm-v1", scenario="odd_family")


# ------------------------------------------------------------ YAML
@pytest.mark.parametrize("name", ["paper", "hard", "disturbance", "test_easy"])
def test_yaml_round_trip(tmp_path, name):
    """A scenario on the paper's circle is saved as the plain scenario (it leaves the arm, the
    surface and the reference to its task), which reads back equal and goes on the circle as
    before; on the wall it is the scenario's wall spec."""
    sc = get_scenario(name)
    back = load_scenario(save_scenario(sc, tmp_path / f"{name}.yaml"))
    assert back == sc.variation and back.own_parts() == [] and get_scenario(back) == sc
    assert on_task(back, "wall") == get_scenario(f"wall:{name}")


def test_yaml_round_trip_of_a_scenario_on_another_task_keeps_its_parts(tmp_path):
    sc = get_scenario("wall:test_hard")
    back = load_scenario(save_scenario(sc, tmp_path / "wall.yaml"))
    assert back.own_parts() == ["plant", "nominal", "surface", "reference"] and back.name == "wall:test_hard"
    on = get_scenario(back)
    assert on.task is None and (on.plant, on.surface, on.reference, on.perturbations) == (sc.plant, sc.surface, sc.reference, sc.perturbations)


@pytest.mark.parametrize(
    "text, match",
    [
        ("name: x\nperturbations:\n  - {type: payload, mas: 1}\n", r"perturbations\[0\] \(payload\): unknown field\(s\) 'mas'"),
        ("name: x\nperturbations:\n  - {type: nope}\n", r"perturbations\[0\]: unknown type 'nope'; known types: payload"),
        ("name: x\nplant: {m1: -1}\n", r"plant: ArmParams.m1 must be a positive"),
        ("name: x\nreference: nope\n", r"reference: unknown name 'nope'"),
        ("name: x\ncolour: red\n", r"unknown key\(s\) 'colour'"),
        ("plant: {}\n", r"missing key 'name'"),
        ("name: [unclosed\n", r"not valid YAML"),
        ("name: x\nduration: -1\n", r"duration must be a positive"),
        ("name: x\nreference: {trajectory: {type: paper, omega: -1}}\n", r"reference.trajectory \(paper\): PaperTrajectory.omega must be > 0"),
    ],
)
def test_bad_scenario_files_say_what_and_where(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioFileError, match=match) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_yaml_scenario_in_the_cli(tmp_path, capsys):
    from crobot_gym.cli import main

    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nduration: 0.1\nperturbations:\n  - {type: payload, mass: 0.2}\n")
    assert scenario_from_dict({"name": "mine", "duration": 0.1}).duration == 0.1
    assert main(["-c", "fixed_vsc", "-s", str(path), "--no-progress", "--no-figures", "--out", str(tmp_path / "o")]) == 0
    assert "| mine | fixed_vsc |" in capsys.readouterr().out
    assert main(["-s", str(tmp_path / "missing.yaml"), "--no-progress"]) == 2


# ------------------------------------------------------------ parallel evaluation
def _strip(records):
    return [{k: v for k, v in r.items() if k != "compute_us_per_step"} for r in records]  # wall time differs


def _assert_same_records(a, b, tol=1e-9):
    """Same keys, labels and terminations; metrics equal to ``tol`` (another process may pick
    another BLAS kernel for the controllers' small matrix products: last-bit differences)."""
    a, b = _strip(a), _strip(b)
    assert len(a) == len(b)
    for r, s in zip(a, b):
        assert r.keys() == s.keys()
        for k, v in r.items():
            if isinstance(v, float):
                assert v == pytest.approx(s[k], rel=tol, abs=tol), k
            else:
                assert v == s[k], k


def test_parallel_and_serial_give_identical_records():
    kw = dict(scenarios=["hard", "test_easy"], seeds=[0, 1], env_kwargs={"duration": 0.3})
    serial = evaluate(["fixed_vsc", "computed_torque"], **kw)
    parallel = evaluate(["fixed_vsc", "computed_torque"], workers=2, **kw)
    _assert_same_records(parallel.records, serial.records)


def test_env_cache_tells_scenario_objects_apart():
    """The per-process env cache is keyed by value: different scenarios never share an env."""
    a = Scenario(name="light", plant=PAPER, duration=0.1)
    b = Scenario(name="heavy", plant=PAPER.replace(m2=1.5), duration=0.1)
    recs = []
    for sc in (a, b, a):
        recs += evaluate(["fixed_vsc"], [sc], [0]).records
    assert recs[0]["cost"] == recs[2]["cost"] != recs[1]["cost"]


@pytest.mark.slow
def test_ray_evaluation_matches_serial():
    pytest.importorskip("ray")
    kw = dict(scenarios=["medium"], seeds=[0, 1], env_kwargs={"duration": 0.2})
    serial = evaluate(["fixed_vsc"], **kw)
    on_ray = evaluate(["fixed_vsc"], ray_address="local", workers=2, **kw)  # starts and stops a local Ray
    _assert_same_records(on_ray.records, serial.records)


@pytest.mark.parametrize("engine", ["serial", "batched"])
def test_a_re_registered_scenario_runs_its_new_plant(engine):
    """Jobs resolve scenario names where they run: no env cached under a stale name."""
    from crobot_gym.scenarios import register_scenario

    register_scenario("tmp_heavy", lambda: Scenario(name="tmp_heavy", plant=PAPER, duration=0.2), overwrite=True)
    light = evaluate(["fixed_vsc"], ["tmp_heavy"], [0], engine=engine).records[0]["cost"]
    register_scenario("tmp_heavy", lambda: Scenario(name="tmp_heavy", plant=PAPER.replace(m2=2.0), duration=0.2), overwrite=True)
    heavy = evaluate(["fixed_vsc"], ["tmp_heavy"], [0], engine=engine).records[0]["cost"]
    assert light != heavy
