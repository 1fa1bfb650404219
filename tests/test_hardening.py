"""Issue 26's second round of bad input, each refused with one line and exit 2 before any
episode (the CLI) or a ValueError naming the field (the env and the files)."""

import math
import re

import gymnasium as gym
import numpy as np
import pytest
import yaml

import crobot_gym  # noqa: F401
from crobot_gym.cli import main as eval_main

SCENARIO_FILES = [
    ("reference: {force: {type: sine, frequency: x}}", r"SineForce\.frequency must be a finite number, got 'x'"),
    ("reference: {trajectory: {type: paper, start: 5.6e16}}", r"PaperTrajectory\.start must be a finite number, got '5\.6e16' \(YAML reads"),
    ("reference: {force: {type: random, value_range: [0, .inf]}}", r"RandomForce\.value_range must be a pair of finite numbers"),
    ("reference: {force: {type: constant, value: .nan}}", r"ConstantForce\.value must be a finite number, got nan"),
    ("reference: {force: {type: steps, times: [1, x], values: [1, 2]}}", r"StepForce\.times must be a list of finite numbers"),
    ("reference: {trajectory: {type: random, q1_range: [0, 1], min_move: 0.9}}", r"min_move must be >= 0 and less than half of q1_range's width"),
    ("reference: {trajectory: {type: random, hold_range: [1, 0]}}", r"hold_range must be \(low, high\) with 0 <= low <= high"),
    ("nominal_surface: {kind: [a]}", r"unknown kind \"\['a'\]\"; known kinds: circle, wall, ellipse"),
    ("perturbations: [{type: [a]}]", r"perturbations\[0\]: unknown type \"\['a'\]\""),
]  # fmt: skip


@pytest.mark.parametrize("body, message", SCENARIO_FILES)
def test_a_bad_scenario_file_is_refused_before_any_episode(tmp_path, capsys, body, message):
    import re

    path = tmp_path / "bad.yaml"
    path.write_text(f"name: bad\n{body}\n")
    out = tmp_path / "out"
    assert eval_main(["-c", "fixed_vsc", "-s", str(path), "--duration", "0.1", "--no-progress", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not (out / "metrics.json").exists()


ENV_KEYWORDS = [
    ({"max_tracking_error": "a"}, "max_tracking_error must be a positive finite number, got 'a'"),
    ({"max_tracking_error": None}, "max_tracking_error must be a positive finite number, got None"),
    ({"max_joint_speed": 1j}, "max_joint_speed must be a positive finite number, got 1j"),
    # the termination charge squared it into an OverflowError
    ({"max_tracking_error": 1e300}, "max_tracking_error must be at most 1e+06 rad (a bound that never fires"),
    ({"scenario": []}, "scenario is an empty list"),
    ({"scenario": {"name": "x"}}, "scenario must be a name, a Scenario or a list of them, got a dict"),
    ({"params": {"l1": 1e300}}, "ArmParams.l1 must be a positive finite number of at most 1e+06, got 1e+300"),
    ({"params": {"m1": True}}, "ArmParams.m1 must be a positive finite number of at most 1e+06, got True"),
    ({"reward_weights": {"tracking": True}}, "RewardWeights.tracking must be a number in [0, 1e+06], got True"),
    ({"reward_weights": {"force": 1e300}}, "RewardWeights.force must be a number in [0, 1e+06], got 1e+300"),
    # the fuzz run's -inf rewards: torques past float range once squared
    ({"torque_limit": 3e38}, "Scenario.torque_limit must be at most 1e+06 N m (the paper's is 150), got 3e+38"),
    ({"charge_termination": "no"}, "charge_termination must be True or False, got 'no'"),
    ({"reference": 5}, "reference must be a reference spec"),
]  # fmt: skip


@pytest.mark.parametrize("kwargs, message", ENV_KEYWORDS)
def test_a_bad_env_keyword_is_a_value_error_naming_it(kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        gym.make("ConstrainedArm-v1", **kwargs)


def test_numpy_scalars_are_numbers_and_bools_are_not():
    env = gym.make("ConstrainedArm-v1", params={"m1": np.float32(0.5)}, reward_weights={"tracking": np.float64(0.5)},
                   max_joint_speed=np.int64(40)).unwrapped  # fmt: skip
    assert env.task.max_joint_speed == 40.0 and math.isclose(env.task.plants[0].params.m1, 0.5)


def test_a_random_trajectory_that_cannot_draw_a_waypoint_says_so_instead_of_looping():
    from crobot_gym.references import MAX_DRAWS, RandomTrajectory

    spec = RandomTrajectory(q1_range=(0.0, 1.0), min_move=0.4999)  # allowed, but a waypoint at 0.5 has almost no next one

    class Stuck:  # a generator that always draws the middle of the range
        def uniform(self, lo, hi):
            return 0.5 * (lo + hi)

    with pytest.raises(ValueError, match=f"no waypoint 0.4999 rad from 0.5 in {MAX_DRAWS} draws"):
        spec.sample(Stuck(), 5.0)


@pytest.mark.parametrize("field, value, message", [
    ("base", "nope", "Unknown controller/policy 'nope'"),
    ("scale", "abc", "residual scale must be a number or two numbers in"),
    ("scale", [1, 2, 3], "residual scale must be a number or two numbers in"),
    ("feature_scales", "abc", "feature_scales must be a mapping of angle_error"),
    ("feature_scales", {"x": 1}, "feature_scales: unknown key.s. x"),
    ("filter_time", -1, "filter_time must be >= 0"),
    ("gate", {"kind": "moon"}, "gate kind must be one of error, observer"),
])  # fmt: skip
def test_a_bad_residual_yml_is_refused_before_any_episode(tmp_path, capsys, field, value, message):
    import re
    import shutil

    from agents.policies import SHIPPED_DIR

    pol = tmp_path / "pol"
    shutil.copytree(SHIPPED_DIR / "residual_adaptive_vsc", pol)
    cfg = yaml.safe_load((pol / "residual.yml").read_text())
    cfg[field] = value
    (pol / "residual.yml").write_text(yaml.safe_dump(cfg))
    assert eval_main(["--policy", str(pol), "--duration", "0.1", "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "cannot run on paper" in err and "Traceback" not in err, err


def test_an_actor_of_the_wrong_size_is_refused(tmp_path, capsys):
    import shutil

    from agents.actor import MlpActor
    from agents.policies import SHIPPED_DIR

    pol = tmp_path / "pol"
    shutil.copytree(SHIPPED_DIR / "residual_adaptive_vsc", pol)
    rng = np.random.default_rng(0)
    MlpActor([rng.normal(size=(8, 13)), rng.normal(size=(1, 8))], [np.zeros(8), np.zeros(1)]).save(pol / "actor.safetensors")
    assert eval_main(["--policy", str(pol), "--duration", "0.1", "--no-progress", "--out", str(tmp_path / "o")]) == 2
    assert "maps 13 inputs to 1 outputs; residual RL's are 13 features to 2 torques" in capsys.readouterr().err


def test_a_residual_on_the_three_link_arm_is_refused_with_the_reason(tmp_path, capsys):
    code = eval_main(["-c", "residual_adaptive_vsc", "-t", "wall3", "--off-task", "--no-progress", "--out", str(tmp_path / "o")])
    assert code == 2 and "cannot run on wall3:paper: Residual RL runs on the two-link tasks" in capsys.readouterr().err


def test_results_files_are_written_with_the_umask_like_the_others(tmp_path):
    import os
    import stat

    out = tmp_path / "o"
    old = os.umask(0o022)
    try:
        assert eval_main(["-c", "fixed_vsc", "--duration", "0.1", "--no-progress", "--out", str(out)]) == 0
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert modes["metrics.json"] == modes["metrics.csv"] == modes["leaderboard.md"] == 0o644, modes


def _alias_bomb(levels=6):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, levels)]
    return "\n".join(lines)


@pytest.mark.parametrize("body, message", [
    ("duration: " + "[" * 5000 + "]" * 5000, "nested too deep to read"),
    ("duration: " + "[" * 60 + "]" * 60, "nested more than 50 levels deep"),
    (_alias_bomb() + "\nreference: {force: {type: constant, value: *a5}}", "expands to more than 100000 values"),
])  # fmt: skip
def test_yaml_is_read_within_bounds_and_says_which_bound(tmp_path, capsys, body, message):
    path = tmp_path / "big.yaml"
    path.write_text(f"name: big\n{body}\n")
    assert eval_main(["-c", "fixed_vsc", "-s", str(path), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err) < 400 and "Traceback" not in err, err[:400]


def test_hyperparameter_and_policy_files_are_read_within_the_same_bounds(tmp_path):
    from agents.train import load_hyperparams
    from crobot_gym.scenario_io import YAML_MAX_BYTES, read_yaml

    deep = tmp_path / "deep.yml"
    deep.write_text("ConstrainedArm-v1:\n  n_envs: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ValueError, match="hyperparameter file is nested too deep"):
        load_hyperparams(deep)
    big = tmp_path / "big.yml"
    big.write_text("a: " + "x" * (YAML_MAX_BYTES + 1))
    with pytest.raises(ValueError, match=f"at most {YAML_MAX_BYTES} are read"):
        read_yaml(big, "residual.yml")


# ---------------------------------------------------------------- found only once a run starts
def _refused(capsys, argv, message, out=None) -> str:
    """``crobot-eval argv`` exits 2 with one line matching ``message`` and writes no results;
    returns that line."""
    import re

    assert eval_main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    if out is not None:
        assert not (out / "metrics.json").exists()
    return err.strip()


def test_a_backend_that_cannot_hold_a_scenario_is_refused_before_the_run(tmp_path, capsys):
    pytest.importorskip("mujoco")
    out = tmp_path / "o"
    line = _refused(capsys, ["-c", "fixed_vsc", "--backend", "mujoco", "-t", "wall3", "--out", str(out)],
                    "more than two links runs on the analytic backend only", out)  # fmt: skip
    assert line.startswith("crobot-eval: ") and not list(out.glob("*.png"))  # refused before any episode or figure


def test_too_many_seeds_are_refused_before_anything_is_built(tmp_path, capsys):
    from crobot_gym.evaluation import MAX_SEEDS, evaluate

    out = tmp_path / "o"
    _refused(capsys, ["-c", "fixed_vsc", "--seeds", "2000000000", "--out", str(out)], r"--seeds 2000000000 is more than", out)
    with pytest.raises(ValueError, match="seeds asked"):
        evaluate(["fixed_vsc"], ["paper"], range(MAX_SEEDS + 1))


def test_a_training_sweep_of_too_many_seeds_is_refused_without_building_it():
    from agents.train import MAX_TRAINING_SEEDS, parse_seeds

    assert parse_seeds(f"0-{MAX_TRAINING_SEEDS - 1}")[-1] == MAX_TRAINING_SEEDS - 1
    with pytest.raises(ValueError, match="asks for more than 10000 runs"):
        parse_seeds("0-2000000000")
    with pytest.raises(ValueError, match="asks for more than"):
        parse_seeds(f"0-{MAX_TRAINING_SEEDS - 1},{MAX_TRAINING_SEEDS}")


def test_a_large_batched_job_is_cut_into_parts_with_the_same_records(monkeypatch):
    """More arms than MAX_BATCH_ARMS run as several batched rollouts (13 600 random-reference arms
    needed 1 GiB of tables in one): records equal the one-rollout run to rounding."""
    import crobot_gym.evaluation as ev

    whole = ev.evaluate(["fixed_vsc", "pd_gravity"], ["random_reference", "nominal"], range(3), env_kwargs={"duration": 0.2}).records
    seen = []
    monkeypatch.setattr(ev, "MAX_BATCH_ARMS", 2)
    parts = ev.evaluate(["fixed_vsc", "pd_gravity"], ["random_reference", "nominal"], range(3), env_kwargs={"duration": 0.2},
                        on_record=seen.append).records  # fmt: skip
    assert [(r["controller"], r["scenario"], r["seed"]) for r in parts] == [(r["controller"], r["scenario"], r["seed"]) for r in whole]
    for a, b in zip(whole, parts):
        assert a["cost"] == pytest.approx(b["cost"], rel=1e-9)
    assert len(seen) == 12
    jobs = ev._chunks(tuple(range(5)), ("a", "b"), list(range(7)), "analytic", (), (False,) * 7)
    assert all(len(j.policies) * len(j.scenarios) * len(j.seeds) <= 2 for j in jobs)
    assert sorted((p, s, d) for j in jobs for p in j.policies for s in j.scenarios for d in j.seeds) == sorted(
        (p, s, d) for p in range(5) for s in "ab" for d in range(7))


def test_unbatched_backends_save_each_episode_as_it_ends():
    """MuJoCo episodes on the default engine are jobs of one episode each (they formed one job
    that reported nothing for minutes, so an interrupt saved none)."""
    pytest.importorskip("mujoco")
    import crobot_gym.evaluation as ev

    seen = []
    ev.evaluate(["fixed_vsc"], ["paper"], range(2), backend="mujoco", env_kwargs={"duration": 0.02}, on_record=lambda r: seen.append(len(seen)))
    assert seen == [0, 1]


def test_two_scenarios_of_one_name_are_refused(tmp_path, capsys):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("name: same\nduration: 0.1\n")
    b.write_text("name: same\nduration: 0.2\n")
    _refused(capsys, ["-c", "fixed_vsc", "-s", str(a), "-s", str(b), "--out", str(tmp_path / "o")], "two different scenarios are named 'same'")
    paper = tmp_path / "paper.yaml"
    paper.write_text("name: paper\nduration: 0.1\n")
    _refused(capsys, ["-c", "fixed_vsc", "-s", "paper", "-s", str(paper), "--out", str(tmp_path / "p")], "named 'paper'")
    from crobot_gym.evaluation import unique_scenarios

    assert unique_scenarios(["paper", "paper", "test"]) == ["paper", "test_nominal", "test_easy", "test_medium", "test_hard"]


def test_names_that_matplotlib_would_parse_or_that_are_too_long_still_make_figures(tmp_path):
    from crobot_gym.cli import SAFE_NAME_LENGTH, safe_name

    odd, long = tmp_path / "odd.yaml", tmp_path / "long.yaml"
    odd.write_text("name: a$\\frac{x$b\nduration: 0.1\n")
    long.write_text(f"name: {'b' * 250}\nduration: 0.1\n")
    for path in (odd, long):
        out = tmp_path / path.stem
        assert eval_main(["-c", "fixed_vsc", "-s", str(path), "--no-progress", "--out", str(out)]) == 0
        assert len(list(out.glob("*_fig[0-9]_*.png"))) == 6
    assert len(safe_name("b" * 250)) == SAFE_NAME_LENGTH and safe_name("b" * 250) != safe_name("b" * 249 + "c")


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path, capsys):
    from crobot_gym.cli import _lock_out

    out = tmp_path / "o"
    held = _lock_out(out)
    assert not isinstance(held, str)
    try:
        _refused(capsys, ["-c", "fixed_vsc", "--duration", "0.1", "--out", str(out)], "another crobot-eval is writing to --out", out)
    finally:
        held.close()
    assert eval_main(["-c", "fixed_vsc", "--duration", "0.1", "--no-progress", "--out", str(out)]) == 0


def test_an_address_without_a_ray_cluster_is_refused_in_seconds(tmp_path, capsys):
    from crobot_gym.evaluation.engines import check_ray_address

    _refused(capsys, ["-c", "fixed_vsc", "--ray", "nosuchhost.invalid:1234", "--out", str(tmp_path / "o")], "no Ray cluster answers at")
    for bad in ("nohost", "host:x", "ray://:1", "host:99999"):
        with pytest.raises(ValueError, match="--ray takes"):
            check_ray_address(bad)
    check_ray_address("local")


RUN_CONFIGS = [
    ("[]", "a run configuration is a mapping"),
    ("", "a run configuration is a mapping"),
    (":: bad: [", "not valid YAML"),
    ("algo: ppo", "seed is missing"),
]


@pytest.mark.parametrize("body, message", RUN_CONFIGS)
def test_resume_refuses_a_bad_config_yml_with_one_line(tmp_path, body, message):
    from agents.train import _resolve, build_parser

    (tmp_path / "config.yml").write_text(body + "\n")
    with pytest.raises(ValueError, match=message):
        _resolve(build_parser().parse_args(["--resume", str(tmp_path), "--trust-pickle"]))


def test_resume_checks_every_key_of_config_yml(tmp_path):
    from agents.train import _RUN_KINDS, read_run_config

    good = {"algo": "ppo", "seed": 0, "timesteps": 1000, "n_envs": 2, "policy": "MlpPolicy", "env_kwargs": {}, "wrapper": {},
            "normalize": False, "algo_kwargs": {}, "eval_freq": 500, "checkpoint_freq": 1000}  # fmt: skip
    assert set(good) == set(_RUN_KINDS)
    (tmp_path / "config.yml").write_text(yaml.safe_dump(good))
    assert read_run_config(tmp_path) == good
    for key, bad in [("timesteps", "abc"), ("timesteps", 0), ("n_envs", 1.5), ("env_kwargs", [1, 2]), ("algo", "dqn"), ("seed", True)]:
        (tmp_path / "config.yml").write_text(yaml.safe_dump({**good, key: bad}))
        with pytest.raises(ValueError, match=f"{key} must be"):
            read_run_config(tmp_path)


def test_a_hyperparameter_file_of_the_wrong_kinds_is_refused(tmp_path):
    from agents.train import load_hyperparams

    for body, message in [("env_kwargs: [1, 2]", "env_kwargs must be a mapping of env keywords, got \\[1, 2\\]"),
                          ("n_timesteps: -5", "n_timesteps must be a positive number"),
                          ("normalize: maybe", "normalize must be true, false or a mapping"),
                          ("policy_kwargs: 3", "policy_kwargs must be a mapping")]:  # fmt: skip
        (tmp_path / "hp.yml").write_text(f"ConstrainedArm-v1:\n  {body}\n")
        with pytest.raises(ValueError, match=message):
            load_hyperparams(tmp_path / "hp.yml")


def test_a_zoo_config_is_read_within_the_yaml_bounds(tmp_path):
    from agents.sb3_models import read_zoo_yaml

    (tmp_path / "config.yml").write_text("a: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ValueError, match="nested too deep"):
        read_zoo_yaml(tmp_path / "config.yml")
    (tmp_path / "config.yml").write_text(_alias_bomb())
    with pytest.raises(ValueError, match="expands to more than"):
        read_zoo_yaml(tmp_path / "config.yml")


def test_a_yaml_file_of_too_many_plain_values_is_refused_before_pyyaml_builds_them(tmp_path, monkeypatch):
    """200 000 list items under the size bound: refused on the parser's count of its nodes, with
    the message of the bound, without PyYAML building the data; one value under the bound loads."""
    import yaml

    from crobot_gym.scenario_io import YAML_MAX_VALUES, read_yaml

    path = tmp_path / "sc.yaml"
    path.write_text("episode_seeds: [" + ", ".join(["0"] * 200_000) + "]\n")

    def no_build(*args, **kwargs):
        raise AssertionError("yaml.load ran on a file the count refuses")

    with monkeypatch.context() as m:
        m.setattr(yaml, "load", no_build)
        with pytest.raises(ValueError, match=f"expands to more than {YAML_MAX_VALUES} values"):
            read_yaml(path, "scenario file")
    # The count is of nodes (the mapping, its key, the list, its items), as the bound is after loading.
    path.write_text("episode_seeds: [" + ", ".join(["0"] * (YAML_MAX_VALUES - 3)) + "]\n")
    assert len(read_yaml(path)["episode_seeds"]) == YAML_MAX_VALUES - 3
    path.write_text("episode_seeds: [" + ", ".join(["0"] * (YAML_MAX_VALUES - 2)) + "]\n")
    with pytest.raises(ValueError, match="expands to more than"):
        read_yaml(path)


def test_references_are_bounded_so_that_rewards_stay_finite():
    from crobot_gym.references import ArrayReference, ConstantForce, PaperTrajectory, UserReference

    with pytest.raises(ValueError, match=r"ConstantForce\.value must be at most 1e\+06 in magnitude, got 1e\+308"):
        ConstantForce(1e308)
    with pytest.raises(ValueError, match="PaperTrajectory.start must be at most"):
        PaperTrajectory(start=5.6e16)
    t = np.array([0.0, 1.0])
    with pytest.raises(ValueError, match="lambda_d holds values of magnitude over"):
        ArrayReference(t, t, t, t, np.array([10.0, 1e308]))
    with pytest.raises(ValueError, match="of magnitude at most"):
        UserReference(lambda s: (0.0, 0.0, 0.0, 1e308))(0.0)


def test_mujoco_settings_are_checked_field_by_field():
    from crobot_gym.envs.mujoco_backend import MujocoParams

    for kw, message in [({"friction": float("nan")}, "friction must be a finite number >= 0, got nan"),
                        ({"timestep": True}, "timestep must be a finite number > 0, got True"),
                        ({"equality_solref": (0.001,)}, "equality_solref must be 2 numbers"),
                        ({"contact_solimp": (0.9, 1.5, 0.001)}, r"contact_solimp\[1\] must be a finite number > 0 and <= 1"),
                        ({"contact_damping": -1.0}, "contact_damping must be a finite number >= 0")]:  # fmt: skip
        with pytest.raises(ValueError, match=message):
            MujocoParams(**kw)
    pytest.importorskip("mujoco")
    for mp, message in [({"timestep": "x"}, "MujocoParams.timestep must be a finite number > 0, got 'x'"),
                        ({"nope": 1}, "mujoco_params: .*unexpected keyword argument 'nope'"),
                        (5, "mujoco_params must be a MujocoParams \\(or a mapping of its fields\\), got int 5"),
                        ({"timestep": 1e-9}, "is 2000000 MuJoCo time steps of 1e-09 s; at most 1000")]:  # fmt: skip
        with pytest.raises(ValueError, match=message):
            gym.make("ConstrainedArm-v1", backend="mujoco", mujoco_params=mp)
    gym.make("ConstrainedArm-v1", backend="mujoco", mujoco_params={"friction": 0.1}).reset(seed=0)  # a mapping of fields


def test_a_mujoco_blow_up_ends_as_a_simulator_warning_not_a_tracking_error():
    """mjWARN_BADQACC resets MuJoCo's state; a tracking error the reset shows in the same step is
    its effect, so the warning names the termination (it said tracking_error)."""
    pytest.importorskip("mujoco")
    env = gym.make("ConstrainedArm-v1", backend="mujoco", max_tracking_error=1e-12)  # any error ends the episode
    env.reset(seed=0)
    backend = env.unwrapped.backend
    step = backend.step

    def warned(*args, **kwargs):
        out = step(*args, **kwargs)
        backend.warning = "mjWARN_BADQACC"
        return out

    backend.step = warned
    *_, terminated, _, info = env.step(np.ones(2, dtype=np.float32))
    assert terminated and info["termination"] == "simulator_warning" and info["simulator_warning"] == "mjWARN_BADQACC"
    backend.step = step
    env.reset(seed=0)
    *_, terminated, _, info = env.step(np.ones(2, dtype=np.float32))
    assert terminated and info["termination"] == "tracking_error"


def test_batched_and_single_envs_refuse_the_same_seeds_and_actions():
    from crobot_gym.envs import make_vector_env

    single, three, venv = gym.make("ConstrainedArm-v1"), gym.make("ConstrainedArm3Wall-v1"), make_vector_env(2)
    for reset in (single.reset, three.reset, venv.reset):
        for bad in (True, 1.5, -1, "0"):
            with pytest.raises(ValueError, match="seed must be None or a non-negative integer"):
                reset(seed=bad)
    with pytest.raises(ValueError, match="seed must be None"):
        venv.reset(seed=[True, 1])
    venv.reset(seed=np.int64(3))
    single.reset(seed=np.int64(3))
    masked = np.ma.masked_array(np.zeros((2, 2)), mask=[[True, False], [False, False]])
    with pytest.raises(ValueError, match="not a masked array"):
        venv.step(masked)
    with pytest.raises(ValueError, match="not a masked array"):
        single.step(masked[0])


@pytest.mark.parametrize("exc, message", [(ValueError("RandomTrajectory found no waypoint"), "found no waypoint"),
                                          (MemoryError(), "out of memory")])  # fmt: skip
def test_an_error_found_while_running_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch, exc, message):
    import crobot_gym.cli as cli

    def failing(*args, on_record, **kwargs):
        on_record({"controller": "fixed_vsc", "scenario": "paper", "backend": "analytic", "seed": 0})
        raise exc

    monkeypatch.setattr(cli, "evaluate", failing)
    out = tmp_path / "o"
    assert cli.main(["-c", "fixed_vsc", "--seeds", "2", "--no-progress", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "stopped after 1 of 2 episodes, nothing written: " in err and message in err and "Traceback" not in err
    assert not (out / "metrics.json").exists()


def test_a_reference_that_starts_beyond_two_turns_is_refused_on_every_backend():
    """The start-angle guard held for Scenario.initial_q1 only; a reference's own start (here 1000
    rad) went through, on every env."""
    from crobot_gym.envs import make_vector_env
    from crobot_gym.references import ConstantForce, JointReference, PaperTrajectory, Reference, WaypointTrajectory

    makers = [lambda ref: gym.make("ConstrainedArm-v1", reference=ref), lambda ref: make_vector_env(2, reference=ref)]
    try:
        import mujoco  # noqa: F401

        makers.append(lambda ref: gym.make("ConstrainedArm-v1", reference=ref, backend="mujoco"))
    except ImportError:
        pass
    for ref in (Reference(PaperTrajectory(start=1000.0), ConstantForce()),
                Reference(WaypointTrajectory(times=(0.0, 1.0), positions=(-500.0, 1.0)), ConstantForce())):  # fmt: skip
        for make in makers:
            with pytest.raises(ValueError, match=r"beyond two turns \(\+-12.5664 rad\)"):
                make(ref).reset(seed=0)
    three = JointReference((WaypointTrajectory(times=(0.0, 1.0), positions=(20.0, 1.0)), PaperTrajectory()), ConstantForce())
    with pytest.raises(ValueError, match=r"The initial angles q1 = \[1145.92, -90.0\] deg is beyond two turns"):
        gym.make("ConstrainedArm3Wall-v1", reference=three).reset(seed=0)


def test_single_and_batched_agree_near_the_rim_of_the_workspace():
    """On a circle of radius 0.2001 m (the rim is l1 - l2 = 0.2 m, where J2 vanishes) the model is
    ill-conditioned; the single and the batched env still agree over a whole episode (measured:
    1e-13 in the reward, 2e-11 in the observation; asserted with a margin for other machines' BLAS)."""
    from crobot_gym.envs import make_vector_env
    from crobot_gym.model.surfaces import Circle

    surf = Circle(radius=0.2001)
    single, batched = gym.make("ConstrainedArm-v1", surface=surf), make_vector_env(1, surface=surf)
    o1, _ = single.reset(seed=0)
    o2, _ = batched.reset(seed=0)
    a = np.array([1.0, -2.0], dtype=np.float32)
    for _ in range(2500):
        o1, r1, t1, tr1, _ = single.step(a)
        o2, r2, *_ = batched.step(a[None])
        assert r2[0] == pytest.approx(r1, rel=1e-9, abs=1e-12) and np.allclose(o2[0], o1, rtol=0, atol=1e-8)
        if t1 or tr1:
            break
    assert t1  # the episode ran into its tracking limit: the rim was really stressed


def test_records_carry_their_force_unit_so_a_wall_from_a_file_says_newtons():
    """tables.force_units looked scenarios up by name and fell back to N/m: a wall loaded from a
    file (not registered under its name) was labelled N/m. Records (EpisodeRecord) now carry the unit."""
    import dataclasses

    from crobot_gym.episodes import get_scenario
    from crobot_gym.evaluation import evaluate, leaderboard, summarize

    wall = dataclasses.replace(get_scenario("wall:paper"), name="my_wall", duration=0.1)
    recs = evaluate(["fixed_vsc"], [wall, "paper"], [0]).records
    assert [(r["scenario"], r["force_unit"]) for r in recs] == [("my_wall", "N"), ("paper", "N/m")]
    assert "## Force error RMS [N; N/m]" in leaderboard(summarize(recs))
    assert "## Force error RMS [N]" in leaderboard(summarize(recs[:1]))


def test_records_are_typed_and_read_back_from_their_file_unchanged():
    """An EpisodeRecord: attributes, a read-only mapping in file order, the JSON round trip (an
    undefined metric as null), and a clear error for a file line that is no record."""
    import json
    import math

    from crobot_gym.evaluation import EpisodeRecord, evaluate, summarize
    from crobot_gym.evaluation.records import UNKNOWN_UNIT
    from crobot_gym.evaluation.tables import force_units
    from crobot_gym.metrics import METRICS

    (rec,) = evaluate(["fixed_vsc"], ["wall:paper"], [0], env_kwargs={"duration": 0.2}).records
    assert isinstance(rec, EpisodeRecord) and rec.force_unit == rec["force_unit"] == "N" and rec.steps == 100
    assert rec.cost == rec["cost"] == rec.metrics["cost"] and not hasattr(rec, "no_such_metric")
    assert list(rec) == ["controller", "scenario", "seed", "backend", *METRICS, "compute_us_per_step", "steps",
                         "terminated", "termination", "force_unit", "off_task"]  # fmt: skip
    with pytest.raises(TypeError):
        rec["cost"] = 0.0  # read-only
    line = json.loads(json.dumps(rec.to_dict()))
    assert EpisodeRecord.from_dict(line) == rec == line
    line["force_max"] = None  # what metrics.json holds for an undefined metric
    assert math.isnan(EpisodeRecord.from_dict(line)["force_max"])
    with pytest.raises(ValueError, match="record 3 is not an episode record: it has no seed, cost"):
        EpisodeRecord.from_dict({"controller": "a", "scenario": "paper", "backend": "analytic"}, "record 3")
    # a file from before force_unit: its registered scenario's unit, or one that says it is not known
    old = {k: v for k, v in rec.items() if k != "force_unit"}
    assert EpisodeRecord.from_dict(old).force_unit == "N"
    assert EpisodeRecord.from_dict({**old, "scenario": "my_wall"}).force_unit == UNKNOWN_UNIT
    with pytest.raises(ValueError, match="force_unit must be a non-empty string"):
        EpisodeRecord("a", "paper", 0, "analytic", {"cost": 1.0}, "")
    with pytest.raises(ValueError, match="named like the record's fields: \\['seed'\\]"):
        EpisodeRecord("a", "paper", 0, "analytic", {"seed": 1.0}, "N")
    # the tables read the unit from the rows, and refuse a row without one
    assert force_units(summarize([rec])) == "N"
    with pytest.raises(ValueError, match="has no force_unit"):
        force_units([{"controller": "a", "scenario": "my_wall"}])


def test_a_pool_from_a_piped_script_is_refused_not_respawned_for_ever(monkeypatch):
    """``python - < script`` with workers > 1: every spawned worker would fail to read '<stdin>'
    and the pool would start another without end; it is refused before any process starts."""
    import sys
    import types

    from crobot_gym.evaluation import evaluate

    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace(__file__="<stdin>"))
    with pytest.raises(ValueError, match="'<stdin>', which is not a file they can read"):
        evaluate(["fixed_vsc"], ["paper"], range(2), workers=2, env_kwargs={"duration": 0.1})


def test_the_confidence_interval_is_scipy_stats_t_and_a_summary_loads_neither_stats_nor_signal():
    """summarize's 95% half-width takes its quantile from ``scipy.special.stdtrit``: the same bits
    as ``scipy.stats.t.ppf`` (compared exactly for 2 to 80 seeds at three levels). Neither a summary
    nor a noise's reset imports ``scipy.stats`` or ``scipy.signal`` (about 1 s of each small
    ``crobot-eval`` run between them), checked in a fresh process."""
    import subprocess
    import sys

    from scipy.stats import t

    from crobot_gym.evaluation.statistics import confidence_halfwidth

    rng = np.random.default_rng(0)
    for n in range(2, 81):
        x = rng.lognormal(1.0, 1.0, n)
        for level in (0.9, 0.95, 0.99):
            assert confidence_halfwidth(x, level) == float(t.ppf(0.5 + level / 2, n - 1) * np.std(x, ddof=1) / np.sqrt(n))
    code = ("import sys, numpy as np\n"
            "from crobot_gym.evaluation import summarize\n"
            "from crobot_gym.perturbations import NoiseDisturbance\n"
            "rows = summarize([{'scenario': 's', 'controller': 'c', 'backend': 'analytic', 'terminated': False, 'cost': c}\n"
            "                  for c in (1.0, 2.0, 4.0)], ['cost'])\n"
            "NoiseDisturbance((1.0, 0.5)).runtime(2, 0.002, 1.0).reset(1, np.random.default_rng(0))\n"
            "print(rows[0]['cost_ci95'] > 0, sorted(m for m in ('scipy.stats', 'scipy.signal') if m in sys.modules))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "[]"], out.stdout
