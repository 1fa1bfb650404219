"""Issue 26's second round of bad input, each refused with one line and exit 2 before any
episode (the CLI) or a ValueError naming the field (the env and the files)."""

import math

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
    ({"scenario": []}, "scenario is an empty list"),
    ({"scenario": {"name": "x"}}, "scenario must be a name, a Scenario or a list of them, got a dict"),
    ({"params": {"l1": 1e300}}, "ArmParams.l1 must be a positive finite number of at most 1e+06, got 1e+300"),
    ({"params": {"m1": True}}, "ArmParams.m1 must be a positive finite number of at most 1e+06, got True"),
    ({"reward_weights": {"tracking": True}}, "RewardWeights.tracking must be a finite number >= 0, got True"),
    ({"charge_termination": "no"}, "charge_termination must be True or False, got 'no'"),
    ({"reference": 5}, "reference must be a reference spec"),
]  # fmt: skip


@pytest.mark.parametrize("kwargs, message", ENV_KEYWORDS)
def test_a_bad_env_keyword_is_a_value_error_naming_it(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
        gym.make("ConstrainedArm-v0", **kwargs)


def test_numpy_scalars_are_numbers_and_bools_are_not():
    env = gym.make("ConstrainedArm-v0", params={"m1": np.float32(0.5)}, reward_weights={"tracking": np.float64(0.5)},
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
    deep.write_text("ConstrainedArm-v0:\n  n_envs: " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ValueError, match="hyperparameter file is nested too deep"):
        load_hyperparams(deep)
    big = tmp_path / "big.yml"
    big.write_text("a: " + "x" * (YAML_MAX_BYTES + 1))
    with pytest.raises(ValueError, match=f"at most {YAML_MAX_BYTES} are read"):
        read_yaml(big, "residual.yml")
