"""A trained policy is held to the task it was trained on: refused elsewhere unless asked for,
and then labelled in every table (issue 23, item 3)."""

import json

import pytest
import yaml

from crobot_gym.episodes import task_of
from crobot_gym.evaluation import evaluate, get_policy_factory, leaderboard, summarize
from crobot_gym.evaluation.tables import OFF_TASK, format_table, pivot_table
from crobot_gym.scenario_io import training_task

SHIPPED = {"residual_adaptive_vsc": "circle", "residual_computed_torque": "circle",
           "residual_regressor_adaptive_observer": "circle", "residual_wall_adaptive_vsc": "wall"}  # fmt: skip


def test_the_task_of_a_scenario_and_of_a_training_scenario():
    from crobot_gym.episodes import get_scenario

    assert task_of("test_hard") == "circle" and task_of("wall:test_hard") == "wall" and task_of("wall3:paper") == "wall3"
    assert task_of(get_scenario("offset_circle:paper")) == "offset_circle"
    from crobot_gym.model.surfaces import Circle

    assert task_of(get_scenario("paper").replace(name="mine", surface=Circle(radius=1.5))) is None
    assert training_task("train") == ("circle", "train") and training_task("wall:train") == ("wall", "train")
    assert training_task("test_medium") == ("circle", "test_medium")


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policies_record_their_task_and_family(name):
    from agents.policies import SHIPPED_DIR

    cfg = yaml.safe_load((SHIPPED_DIR / name / "residual.yml").read_text())
    assert cfg["task"] == SHIPPED[name] and cfg["family"] == "train"
    factory = get_policy_factory(name)
    assert factory.tasks == (SHIPPED[name],) and factory.trained_on == f"the {SHIPPED[name]} task's train family"


def test_off_task_is_refused_with_one_line_naming_the_task():
    with pytest.raises(ValueError) as err:
        evaluate(["residual_regressor_adaptive_observer", "computed_torque"], ["wall:paper", "paper"], [0],
                 env_kwargs={"duration": 0.02})  # fmt: skip
    assert str(err.value) == (
        "residual_regressor_adaptive_observer was trained on the circle task's train family, and wall:paper is on "
        "the wall task; pass off_task=True to evaluate it there anyway (its rows are then labelled off task).")


def test_off_task_when_asked_is_marked_in_records_and_every_table():
    recs = evaluate(["residual_wall_adaptive_vsc", "adaptive_vsc"], ["wall:paper", "paper"], [0, 1],
                    env_kwargs={"duration": 0.02}, off_task=True).records  # fmt: skip
    marked = {(r["controller"], r["scenario"]) for r in recs if r["off_task"]}
    assert marked == {("residual_wall_adaptive_vsc", "paper")} and len(recs) == 8
    rows = summarize(recs)
    away = [r for r in rows if r["off_task"]]
    assert [(r["controller"], r["scenario"]) for r in away] == [("residual_wall_adaptive_vsc", "paper")]
    table = format_table(rows, ["cost"]).splitlines()
    assert sum(OFF_TASK in line for line in table) == 1
    assert [line for line in table if OFF_TASK in line][0].startswith(f"| paper | analytic | residual_wall_adaptive_vsc {OFF_TASK} |")
    pivot = pivot_table(rows, "cost").splitlines()
    paper = next(line for line in pivot if line.startswith("| paper |"))
    assert paper.count(OFF_TASK) == 1 and next(line for line in pivot if line.startswith("| wall:paper |")).count(OFF_TASK) == 0
    board = leaderboard(rows)
    assert f"{OFF_TASK}: a trained policy run on a task it was not trained for" in board
    assert f"| residual_wall_adaptive_vsc {OFF_TASK} | 2 (deterministic) |" in board  # paper: both seeds alike
    assert OFF_TASK not in leaderboard(summarize([r for r in recs if not r["off_task"]]))


def test_crobot_eval_refuses_off_task_before_running_and_labels_with_the_flag(tmp_path, capsys):
    from crobot_gym.cli import main

    args = ["-c", "residual_regressor_adaptive_observer", "-t", "wall", "--duration", "0.02", "--no-figures", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["crobot-eval: residual_regressor_adaptive_observer was trained on the circle task's train family, "
                   "and wall:paper is on the wall task; pass --off-task to evaluate it there anyway (its rows are then "
                   "labelled off task)."]  # fmt: skip
    assert not (tmp_path / "a" / "metrics.json").exists()
    assert main([*args, "--out", str(tmp_path / "b"), "--off-task"]) == 0
    out = capsys.readouterr().out
    assert f"residual_regressor_adaptive_observer {OFF_TASK}" in out
    assert "note: residual_regressor_adaptive_observer on wall:paper ran off its task (trained on the circle task's train family)" in out
    recs = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert [r["off_task"] for r in recs] == [True]
    assert OFF_TASK in (tmp_path / "b" / "leaderboard.md").read_text()


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_no_shipped_policy_costs_more_than_its_base_where_its_model_is_right(name):
    """Each shipped policy on its own task's paper scenario and nominal test member (1 s, 2 seeds):
    never above its base's cost; the gated ones are their base there exactly (the observer gate
    stays shut where the nominal model predicts the plant). docs/residual-rl.md has the whole
    test family, with paired intervals."""
    from agents.policies import SHIPPED_DIR

    cfg = yaml.safe_load((SHIPPED_DIR / name / "residual.yml").read_text())
    prefix = "" if cfg["task"] == "circle" else f"{cfg['task']}:"
    recs = evaluate([name, cfg["base"]], [f"{prefix}paper", f"{prefix}test_nominal"], [0, 1], env_kwargs={"duration": 1.0}).records
    cost = {(r["controller"], r["scenario"], r["seed"]): r["cost"] for r in recs}
    for (c, sc, seed), value in cost.items():
        if c == name:
            base = cost[(cfg["base"], sc, seed)]
            assert value == base if cfg.get("gate") else value < base, (sc, seed, value, base)


@pytest.mark.parametrize("engine", ["batched", "serial"])
def test_skip_leaves_the_off_task_pairs_out_on_every_engine(engine):
    recs = evaluate(["residual_wall_adaptive_vsc", "adaptive_vsc"], ["wall:paper", "paper"], [0], engine=engine,
                    env_kwargs={"duration": 0.02}, off_task="skip").records  # fmt: skip
    assert [(r["controller"], r["scenario"]) for r in recs] == [
        ("residual_wall_adaptive_vsc", "wall:paper"), ("adaptive_vsc", "wall:paper"), ("adaptive_vsc", "paper")]
    assert not any(r["off_task"] for r in recs)
    with pytest.raises(ValueError, match="off_task must be False, True or 'skip', got 'yes'"):
        evaluate(["adaptive_vsc"], ["paper"], [0], off_task="yes")


def test_the_default_rows_of_several_tasks_run_each_policy_on_its_own_task(tmp_path, capsys):
    from crobot_gym.cli import main

    out = tmp_path / "r"
    assert main(["-t", "circle", "-t", "wall", "--duration", "0.02", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert ("crobot-eval: residual_wall_adaptive_vsc runs on its own task only (trained on the wall task's train family); "
            "--off-task runs it on the others too") in err  # fmt: skip
    recs = json.loads((out / "metrics.json").read_text())
    pairs = {(r["controller"], r["scenario"]) for r in recs}
    assert ("residual_wall_adaptive_vsc", "wall:paper") in pairs and ("residual_wall_adaptive_vsc", "paper") not in pairs
    assert ("residual_adaptive_vsc", "paper") in pairs and ("residual_adaptive_vsc", "wall:paper") not in pairs
    assert len(recs) == 5 * 2 + 3 + 1 and not any(r["off_task"] for r in recs)
