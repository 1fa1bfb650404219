"""The newcomer's path: results folders, policy names, optional parts, help, progress, the spec."""

from __future__ import annotations

import json
import re
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
from crobot_gym.cli import build_parser, default_out, main


# --------------------------------------------------------------------------- results folders
def test_default_results_folders_never_collide(tmp_path):
    a = default_out("paper", root=tmp_path, now=0.0)
    a.mkdir(parents=True)
    b = default_out("paper", root=tmp_path, now=0.0)  # the same second: a suffix, not the same folder
    assert a != b and b.name == a.name + "-2" and a.parent == tmp_path
    assert default_out("../x", root=tmp_path).parent == tmp_path  # the scenario part is a safe file name


def test_default_run_writes_a_new_folder_and_a_used_out_needs_force(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["-c", "fixed_vsc", "--duration", "0.05", "--no-progress"]
    assert main([*args, "--no-figures"]) == 0 and main([*args, "--no-figures"]) == 0  # the folders' names
    folders = sorted(p.name for p in (tmp_path / "results").iterdir())
    assert len(folders) == 2 and all(re.fullmatch(r"paper-\d{8}-\d{6}(-\d+)?", f) for f in folders), folders

    out = tmp_path / "mine"
    assert main([*args, "--out", str(out)]) == 0
    first = json.loads((out / "metrics.json").read_text())
    capsys.readouterr()
    assert main([*args, "-c", "pd_gravity", "--out", str(out)]) == 2  # refused: the results stay
    assert "--force" in capsys.readouterr().err
    assert json.loads((out / "metrics.json").read_text()) == first
    assert main(["-c", "pd_gravity", "--duration", "0.05", "--no-progress", "--out", str(out), "--force"]) == 0
    assert {r["controller"] for r in json.loads((out / "metrics.json").read_text())} == {"pd_gravity"}
    figs = {p.name for p in out.glob("*.png")}
    assert "paper_fig8_adapted_parameters.png" not in figs  # the replaced run's figure is gone with it
    assert "paper_fig4_tracking_error.png" in figs


# --------------------------------------------------------------------------- optional parts
def test_a_policy_whose_requirements_are_missing_is_left_out_with_one_line(capsys):
    from crobot_gym.evaluation import default_policies, missing_requirements, register_policy
    from crobot_gym.evaluation.registry import _RUNTIME

    def needs_nothing_installed(context):
        """A plugin policy that needs a module that is not installed."""
        raise AssertionError("never built")

    needs_nothing_installed.requires = {"no_such_module_xyz": 'pip install "no-such-extra"'}
    register_policy("needs_missing", needs_nothing_installed, overwrite=True)
    try:
        assert missing_requirements(needs_nothing_installed) == {"no_such_module_xyz": 'pip install "no-such-extra"'}
        skipped: dict = {}
        assert "needs_missing" not in default_policies(skipped)
        assert "no_such_module_xyz" in skipped["needs_missing"] and "no-such-extra" in skipped["needs_missing"]
        assert main(["-c", "needs_missing", "--no-progress", "--no-figures"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "no_such_module_xyz" in err and 'pip install "no-such-extra"' in err
    finally:
        _RUNTIME.pop("needs_missing")


def test_without_safetensors_the_default_job_runs_the_baselines_and_says_so_in_one_line(monkeypatch, capsys, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "safetensors" else real(name, *a))
    assert main(["--duration", "0.05", "--no-progress", "--no-figures", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "residual_adaptive_vsc, residual_computed_torque, residual_regressor_adaptive_observer" in err[0]
    assert ".[policies]" in err[0], err
    names = {r["controller"] for r in json.loads((tmp_path / "metrics.json").read_text())}
    assert names == {"adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"}


def test_crobot_train_without_the_rl_extra_says_so_in_one_line(monkeypatch, capsys):
    import importlib.util

    from agents.train import main as train_main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "torch" else real(name, *a))
    assert train_main(["--timesteps", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '.[rl]' in err[0]


def test_shipped_policies_need_only_safetensors(monkeypatch):
    """They run on the core install plus safetensors (the policies extra), never torch or SB3."""
    from agents.policies import (
        residual_adaptive_vsc,
        residual_computed_torque,
        residual_regressor_adaptive_observer,
        residual_wall_adaptive_vsc,
    )

    for f in (residual_adaptive_vsc, residual_computed_torque, residual_regressor_adaptive_observer, residual_wall_adaptive_vsc):
        assert set(f.requires) == {"safetensors"} and 'pip install -e ".[policies]"' in f.requires["safetensors"]
    import subprocess

    code = ("import sys; from crobot_gym.evaluation import evaluate; "
            "evaluate(['residual_adaptive_vsc', 'residual_regressor_adaptive_observer'], ['paper'], [0], env_kwargs={'duration': 0.02}); "
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))")  # fmt: skip
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert res.stdout.strip() == "[]"


def test_reading_an_actor_without_safetensors_says_what_to_install(monkeypatch, tmp_path):
    from gymnasium.error import DependencyNotInstalled

    from agents.actor import MlpActor

    monkeypatch.setitem(sys.modules, "safetensors", None)  # import fails as if not installed
    with pytest.raises(DependencyNotInstalled, match=r"pip install -e \"\.\[policies\]\""):
        MlpActor.load(tmp_path / "actor.safetensors")


# --------------------------------------------------------------------------- help and --list
def test_eval_help_states_each_default_once_in_plain_text():
    text = build_parser().format_help()
    assert "(default: None)" not in text and "``" not in text
    from crobot_gym.cli import HelpFormatter

    for action in build_parser()._actions:
        assert action.help, action.dest
        assert HelpFormatter("crobot-eval")._get_help_string(action).count("default") <= 1, action.dest
    assert text.count("(default: 1)") == 2  # --seeds and --workers, once each
    assert "(default: 0)" in text  # --seed-start: a default of 0 is printed too


def test_train_help_is_plain_text_and_documents_every_option():
    from agents.train import build_parser as train_parser

    parser = train_parser()
    text = parser.format_help()
    assert "``" not in text and ":class:" not in text and ":mod:" not in text
    assert "1200000" in text and "1e6" not in text and "1000000" not in text  # the README's budget
    for action in parser._actions:
        assert action.help, f"--{action.dest} has no help"
    assert "--verbose {0,1,2}" in text


def test_list_describes_every_name_in_full_within_100_columns(capsys):
    """Every name with its whole description (never cut, no parenthesis dropped), wrapped under
    the description column; a name too long for its column has a line of its own."""
    from crobot_gym.cli import NAME_COLUMN
    from crobot_gym.episodes import get_scenario
    from crobot_gym.evaluation import BACKENDS, describe_policy, list_policies
    from crobot_gym.scenarios import list_families, list_scenarios
    from crobot_gym.tasks import get_task, list_tasks

    assert main(["--list"]) == 0
    out = capsys.readouterr().out
    assert max(len(ln) for ln in out.splitlines()) <= 100 and "..." not in out and "``" not in out
    entries, name = {}, None
    for ln in out.splitlines():
        if ln.startswith(" " * NAME_COLUMN) and name:
            entries[name] += " " + ln.strip()
        elif ln.startswith("  ") and not ln.startswith("   "):
            name, _, text = ln.strip().partition(" ")
            entries[name] = text.strip()
    entries = {k: v.strip() for k, v in entries.items()}
    for name in [*list_policies(), *list_scenarios(), *list_families(), *BACKENDS, *list_tasks()]:
        assert entries.get(name), f"{name} has no description"
    assert entries["residual_regressor_adaptive_observer"] == describe_policy("residual_regressor_adaptive_observer").replace("``", "")
    assert entries["residual_regressor_adaptive_observer"].endswith("deployment thresholds its residual.yml records.")
    t = get_task("offset_circle")
    assert entries["offset_circle"] == " ".join(f"{t.env_id}: {t.description}".replace("``", "").split())
    assert "(0.6, 0.3) m" in entries["offset_circle"]
    assert entries["hard"] == " ".join(get_scenario("hard").description.split())
    assert "engines" in out


def test_help_names_every_task_and_fits_100_columns(monkeypatch):
    from crobot_gym.tasks import list_tasks

    monkeypatch.setenv("COLUMNS", "100")
    text = build_parser().format_help()
    assert max(len(ln) for ln in text.splitlines()) <= 100
    flat = " ".join(text.split())
    assert all(name in flat for name in list_tasks()) and "wall3" in flat


# --------------------------------------------------------------------------- the spec and info
def test_the_env_alone_owns_the_horizon():
    """-v1 registers no max_episode_steps: no TimeLimit, the env truncates at the end of its reference."""
    from crobot_gym.envs.task import make_task

    for ident in crobot_gym.ENV_IDS:
        assert ident.endswith("-v1") and gym.spec(ident).max_episode_steps is None, ident
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning about a time limit, nor anything else
        env = gym.make("ConstrainedArm-v1", duration=5.02)
    assert "TimeLimit" not in str(env) and env.unwrapped.n_steps == 2510 == make_task(duration=5.02).n_steps
    from baselines import computed_torque

    ctrl = computed_torque(env.unwrapped.control_context)
    obs, _ = env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        obs, _, terminated, truncated, _ = env.step(ctrl(obs))
        steps += 1
        assert not terminated
    assert steps == 2510


def test_the_v0_ids_are_the_same_env_under_the_old_time_limit_and_warn():
    from crobot_gym.envs.legacy import legacy_id

    for ident in crobot_gym.ENV_IDS:
        old = legacy_id(ident)
        assert gym.spec(old).max_episode_steps == 2500, old
        with pytest.warns(UserWarning, match=f"{old} is deprecated: use {ident}"):
            env = gym.make(old)
        new = gym.make(ident)
        assert type(env.unwrapped) is type(new.unwrapped) and "TimeLimit" in str(env)
        a, b = env.reset(seed=3)[0], new.reset(seed=3)[0]
        u = np.full(env.action_space.shape, 5.0)
        for _ in range(3):
            np.testing.assert_array_equal(a, b)
            a, b = env.step(u)[0], new.step(u)[0]
    # a longer episode warns that the TimeLimit cuts it, as -v0 always did, and runs with its own
    with pytest.warns(UserWarning, match="2510 steps, more than the 2500 .* max_episode_steps=2510"):
        env = gym.make("ConstrainedArm-v0", duration=5.02, max_episode_steps=2510)
    assert env.spec.max_episode_steps == 2510
    with pytest.warns(UserWarning, match="ConstrainedArmWall-v0 is deprecated"):
        venv = gym.make_vec("ConstrainedArmWall-v0", num_envs=2)
    assert venv.max_episode_steps == 2500 and venv.task.members[0].name == "wall:paper"
    with pytest.warns(UserWarning, match="the arms are truncated there"):
        venv = gym.make_vec("ConstrainedArm-v0", num_envs=2, duration=5.02)
    assert venv.max_episode_steps == 2500 and venv.n_steps == 2510


def test_make_vec_truncates_at_a_callers_limit_as_sync_does():
    kw = {"duration": 0.05}  # 25 steps
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = gym.make_vec("ConstrainedArm-v1", num_envs=2, max_episode_steps=10, **kw)
        sync = gym.make_vec("ConstrainedArm-v1", num_envs=2, vectorization_mode="sync", max_episode_steps=10, **kw)
    for v in (vec, sync):
        v.reset(seed=0)
        truncs = [v.step(np.zeros((2, 2)))[3].copy() for _ in range(12)]
        assert [bool(t.all()) for t in truncs].index(True) == 9, type(v).__name__
    with pytest.raises(ValueError, match="max_episode_steps"):
        gym.make_vec("ConstrainedArm-v1", num_envs=2, max_episode_steps=2.5)


@pytest.mark.parametrize("kw", [{}, {"scenario": "hard"}, {"backend": "mujoco"}, {"backend": "mujoco", "surface_model": "contact"}])
def test_info_values_have_one_type_each(kw):
    if kw.get("backend") == "mujoco":
        pytest.importorskip("mujoco")
    env = gym.make("ConstrainedArm-v1", **kw)
    _, info0 = env.reset(seed=0)
    assert isinstance(info0["t"], float) and type(info0["t"]) is float
    for _ in range(3):
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert type(reward) is float
        for k, v in info.items():
            assert type(v) in (float, bool, str, type(None), np.ndarray), (k, type(v))
            if type(v) is np.ndarray:
                assert v.dtype == np.float64, k


# --------------------------------------------------------------------------- tables
def test_one_seed_prints_no_interval():
    from crobot_gym.evaluation import evaluate, leaderboard, summarize
    from crobot_gym.evaluation.tables import format_table

    rows = summarize(evaluate(["fixed_vsc", "pd_gravity"], ["paper"], [0], env_kwargs={"duration": 0.05}).records)
    board = leaderboard(rows)
    assert "±" not in board.split("## Mean rank")[0] and "no interval" in board
    assert "±" not in format_table(rows, ["cost"])
    rows2 = summarize(evaluate(["fixed_vsc"], ["test_easy"], [0, 1], env_kwargs={"duration": 0.05}).records)
    assert "±" in leaderboard(rows2)


# --------------------------------------------------------------------------- training feedback
def test_training_logs_plain_lines_off_a_terminal_and_counts_from_the_resumed_step(tmp_path, capsys):
    from test_agents import _small_cfg

    from agents.train import train

    cfg = _small_cfg(tmp_path, 128)
    train(cfg, progress=True, argv=[])
    err = capsys.readouterr().err
    assert "training from step 0 to 128" in err and re.search(r"step 128 / 128 \(100\.0%\)", err), err
    assert re.search(r"validation at 128 steps: cost [\d.]+ \(new best\), tracking", err), err
    assert "\r" not in err  # no bar redraws in a log file
    cfg["timesteps"] = 256
    train(cfg, resume=True, progress=True, argv=[])
    err = capsys.readouterr().err
    assert "training from step 128 to 256" in err and "step 256 / 256" in err, err


def test_the_progress_line_counts_to_what_was_asked_and_the_end_says_what_was_trained(tmp_path, capsys):
    """PPO ends on a whole rollout (2 envs x 64 steps): asked 200, it trains 256. The line stops
    at 200 / 200, the last line says 256 and why, and training_time.txt logs the 256."""
    from test_agents import _small_cfg

    from agents.train import train

    cfg = {**_small_cfg(tmp_path, 200), "eval_freq": 10_000}  # no validation before the end
    train(cfg, progress=True, argv=[])
    err = capsys.readouterr().err
    assert "step 200 / 200 (100.0%)" in err and "/ 200 (1" not in err.replace("(100.0%)", ""), err
    assert "trained 256 steps in" in err and "(56 past the 200 asked: PPO ends on a whole rollout of 128 steps)" in err, err
    run = tmp_path / "run"
    assert (run / "training_time.txt").read_text().startswith("256 steps in")
    # a run shorter than --eval-freq is validated once at its end: its best actor was validated
    rows = (run / "evaluations.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith("256,"), rows
    assert re.search(r"validation at 256 steps: cost [\d.]+ \(new best\)", err), err


def test_a_resumed_run_says_which_actor_crobot_eval_reads(tmp_path, capsys):
    from test_agents import _small_cfg

    from agents.policies import load_policy_factory
    from agents.train import train

    cfg = {**_small_cfg(tmp_path, 128), "eval_freq": 128}
    train(cfg, progress=False, argv=[])
    run = tmp_path / "run"
    csv = run / "evaluations.csv"  # make the first validation unbeatable: the best stays before the resume
    head, first = csv.read_text().splitlines()[:2]
    csv.write_text(f"{head}\n{first.split(',')[0]},0{first[first.index(',', first.index(',') + 1):]}\n")
    cfg["timesteps"] = 384
    train(cfg, resume=True, progress=False, argv=[])
    resumed = load_policy_factory(str(run))
    kind = resumed.provenance["kind"]
    rows = csv.read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["128", "256", "384"]  # eval_freq after the resume's start, and its end
    last = float(rows[-1].split(",")[1])
    # after a resume, --policy RUN reads the newest validated actor, and names the best beside it
    assert resumed.name == "run/final_actor@384" and resumed.provenance["file"].endswith("final_actor.safetensors")
    assert kind.endswith(f"the newest actor of a resumed run (validated at 384 steps, cost {last:.4g}; the best of 3 "
                         "validations, best_actor.safetensors, cost 0 at 128 steps)"), kind  # fmt: skip
    best = load_policy_factory(str(run / "best_actor.safetensors")).provenance["kind"]
    assert f"the best of 3 validations (cost 0 at 128 steps; the newest, final_actor.safetensors at 384 steps, cost {last:.4g})" in best, best
    fresh = tmp_path / "fresh"  # a run trained once: the best validated actor, as before
    train({**cfg, "out": str(fresh), "timesteps": 256}, progress=False, argv=[])
    assert load_policy_factory(str(fresh)).provenance["file"].endswith("best_actor.safetensors")
