"""The task family (crobot_gym.tasks): names, ids, the scenario suite on every task, files, CLI."""

import math

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym
from crobot_gym.episodes import expand_names, get_scenario, on_task
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Circle, Ellipse, Wall
from crobot_gym.references import REFERENCES, reference_table
from crobot_gym.scenarios import Scenario
from crobot_gym.tasks import ArmTask, get_task, list_tasks


def test_every_task_has_an_id_a_docstring_and_the_paper_task_is_unchanged():
    assert list_tasks()[0] == "circle"
    ids = {get_task(t).env_id for t in list_tasks()}
    assert ids == set(crobot_gym.ENV_IDS)
    for env_id in ids:
        env = gym.make(env_id)
        doc = type(env.unwrapped).__doc__
        assert env_id in doc or env_id == "ConstrainedArm-v1"
        assert "## Version History" in doc
    # the paper's id makes exactly the paper scenario, as before the task family
    assert gym.make("ConstrainedArm-v1").unwrapped.scenario == get_scenario("paper")
    assert get_scenario("circle:paper") == get_scenario("paper")


def test_names_on_a_task_expand_and_resolve():
    assert expand_names(["wall:test"]) == ["wall:test_nominal", "wall:test_easy", "wall:test_medium", "wall:test_hard"]
    hard = get_scenario("wall:test_hard")
    assert hard.surface == Wall.table(1.2)
    assert hard.true_surface() == Wall.table(1.2).moved(0.005)  # the hard level's RadiusError moves the table
    assert hard.perturbations == get_scenario("test_hard").perturbations
    assert hard.episode_seeds == get_scenario("test_hard").episode_seeds
    with pytest.raises(ValueError, match="Unknown task 'moon'.*circle, offset_circle, wall"):
        get_scenario("moon:paper")
    with pytest.raises(ValueError, match="Unknown scenario"):
        get_scenario("wall:nope")


def test_the_task_keyword_equals_the_prefixed_name():
    a = gym.make("ConstrainedArm-v1", scenario="paper", task="wall")
    b = gym.make("ConstrainedArm-v1", scenario="wall:paper")
    c = gym.make("ConstrainedArmWall-v1")
    oa, ob, oc = a.reset(seed=1)[0], b.reset(seed=1)[0], c.reset(seed=1)[0]
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(oa, oc)
    for _ in range(20):
        u = np.array([3.0, -4.0])
        np.testing.assert_array_equal(a.step(u)[0], c.step(u)[0])


def test_what_cannot_be_put_on_a_task_is_refused_clearly():
    own_ref = Scenario(name="slow", reference=REFERENCES["random_slow"]())
    with pytest.raises(ValueError, match="reference of its own"):
        on_task(own_ref, "wall")
    with pytest.raises(ValueError, match="on the 'wall' task already"):
        gym.make("ConstrainedArmOffsetCircle-v1", scenario="wall:paper")
    with pytest.raises(ValueError, match="on the 'wall' task already"):
        on_task("wall:paper", "wall3")
    # on its own task again, a scenario is what it was: putting it there is idempotent
    assert on_task("wall:paper", "wall") == get_scenario("wall:paper") == on_task(on_task("paper", "circle"), "wall")
    with pytest.raises(ValueError, match="surface of its own"):
        on_task(Scenario(name="s", surface=Circle(1.2)), "wall")
    with pytest.raises(ValueError, match="without ':'"):
        ArmTask("a:b", "X-v0", Wall.table())
    with pytest.raises(ValueError, match="No configuration"):
        ArmTask("far", "X-v0", Wall((0.0, -1.0), -5.0))  # a table 5 m down is out of reach


@pytest.mark.parametrize("task", ["wall", "offset_circle"])
def test_the_task_references_stay_in_reach_and_away_from_the_singular_ends(task):
    """Every reference of the task (the fixed one and 50 seeded random ones) keeps q1d at least
    20 deg inside the reachable arc, where J2 = 0."""
    t = get_task(task)
    lo, hi = t.surface.reachable_range(t.plant)
    margin = math.radians(20.0)
    grid = np.arange(0, 5.0 + 1e-9, 0.01)
    refs = [t.reference.sample(None, 5.0)] + [t.random_reference.sample(np.random.default_rng(s), 5.0) for s in range(50)]
    for ref in refs:
        q1d = reference_table(ref, grid)[:, 0]
        if hi - lo < 2 * math.pi - 0.01:  # a full circle has no ends
            assert q1d.min() > lo + margin and q1d.max() < hi - margin
        assert np.all(np.isfinite(t.surface.sigma(t.plant, q1d)))


@pytest.mark.parametrize("scenario", ["wall:paper", "offset_circle:paper"])
def test_every_baseline_runs_the_paper_scenario_of_each_task(scenario):
    """No baseline terminates on the tasks' paper scenarios; computed torque with the exact model
    tracks to 0.03 deg and the force to 0.01 (the model is exact, the sensor sampled)."""
    from crobot_gym.evaluation import evaluate

    recs = evaluate(["adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"], [scenario], [0]).records
    assert not any(r["terminated"] for r in recs)
    ct = next(r for r in recs if r["controller"] == "computed_torque")
    assert ct["tracking_rms_deg"] < 0.03 and ct["force_rms"] < 0.01
    assert all(r["constraint_residual_max"] < 1e-10 for r in recs)


@pytest.mark.parametrize("surface", [Wall((0.3, -1.0), -1.1, elbow=-1), Ellipse((1.5, 1.1), (0.2, 0.1), 0.4), Circle(0.9, (0.6, 0.3))])
def test_scenario_files_hold_every_surface(tmp_path, surface):
    from crobot_gym.scenario_io import load_scenario, save_scenario

    sc = Scenario(name="s", surface=surface, initial_q1=float(np.mean(surface.reachable_range(crobot_gym.ArmParams()))))
    path = tmp_path / "s.yaml"
    save_scenario(sc, path)
    if not isinstance(surface, Circle):
        assert "kind:" in path.read_text()
    assert load_scenario(path) == sc


def test_a_surface_of_an_unknown_kind_in_a_file_is_named(tmp_path):
    from crobot_gym.scenario_io import ScenarioFileError, load_scenario

    path = tmp_path / "s.yaml"
    path.write_text("name: s\nsurface: {kind: sphere, radius: 1}\n")
    with pytest.raises(ScenarioFileError, match="unknown kind 'sphere'; known kinds: circle, wall, ellipse"):
        load_scenario(path)
    with pytest.raises(ValueError, match="unknown kind 'sphere'"):
        gym.make("ConstrainedArm-v1", surface={"kind": "sphere"})
    env = gym.make("ConstrainedArmWall-v1", surface={"kind": "wall", "offset": -1.25})  # a mapping, as from a file
    assert env.unwrapped.plant.surface == Wall((0.0, -1.0), -1.25)


@pytest.mark.slow
def test_crobot_eval_runs_the_tasks(tmp_path, capsys):
    from crobot_gym.cli import main

    out = tmp_path / "r"
    assert main(["-t", "wall", "-t", "offset_circle", "-c", "computed_torque", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    import json

    recs = json.loads((out / "metrics.json").read_text())
    assert [r["scenario"] for r in recs] == ["wall:paper", "offset_circle:paper"]
    assert main(["-t", "moon", "--no-progress", "--out", str(tmp_path / "x")]) == 2
    assert "Unknown task 'moon'" in capsys.readouterr().err
    main(["--list"])
    listed = capsys.readouterr().out
    assert "ConstrainedArmWall-v1" in listed and "tasks (--task NAME" in listed


def test_default_rows_of_a_task_are_the_baselines_and_the_policies_made_for_it():
    from crobot_gym.evaluation import default_policies

    circle, wall = default_policies(), default_policies(tasks=["wall"])
    baselines = ["adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"]
    assert circle == baselines + ["residual_adaptive_vsc", "residual_computed_torque", "residual_regressor_adaptive_observer"]
    assert wall == baselines + ["residual_wall_adaptive_vsc"]
    assert default_policies(tasks=["offset_circle"]) == baselines
    assert default_policies(tasks=["circle", "wall"]) == circle + ["residual_wall_adaptive_vsc"]


def test_a_scenario_leaves_the_arm_surface_and_reference_to_its_task():
    """The suite's scenarios have no part of their own: put on a task, the task's parts are
    filled in, and the scenario records the task and what it was."""
    from crobot_gym.scenarios import TASK_RANDOM, list_scenarios, registered

    for name in list_scenarios():
        assert registered(name).own_parts() == [], name
    assert registered("test_hard").reference == TASK_RANDOM and registered("hard").reference is None
    wall = get_task("wall")
    sc = get_scenario("wall:test_hard")
    assert (sc.task, sc.plant, sc.nominal, sc.surface, sc.reference) == ("wall", wall.plant, wall.plant, wall.surface, wall.random_reference)
    assert sc.variation == registered("test_hard") and get_scenario("wall:hard").reference == wall.reference
    circle = get_scenario("test_hard")
    assert circle.task == "circle" and circle.surface == Circle.paper() and circle.plant == circle.nominal == ArmParams.paper()
    # a change of timing keeps it on its task (and goes with it to another); a part of its own takes it off
    short = circle.replace(duration=1.0)
    assert short.task == "circle" and on_task(short, "wall").duration == 1.0 and on_task(short, "wall").task == "wall"
    heavy = circle.replace(plant=ArmParams(m2=2.0))
    assert heavy.task is None and get_scenario(heavy) == heavy and get_scenario(heavy).task is None
    with pytest.raises(ValueError, match="has an arm of its own"):
        on_task(heavy, "wall")


def test_a_scenario_with_a_part_of_its_own_runs_on_the_circle_only():
    from crobot_gym.episodes import task_of

    own = Scenario(name="heavy", plant=ArmParams(m2=0.8))
    on = get_scenario(own)
    assert on.task is None and task_of(own) is None and on.plant == ArmParams(m2=0.8)
    assert on.surface == Circle.paper() and on.nominal == ArmParams.paper()  # the circle's other parts
    assert task_of(Scenario(name="plain")) == "circle"
    with pytest.raises(ValueError, match="is not on a task yet, so it has no plant"):
        Scenario(name="plain").true_plant()
    assert get_scenario(Scenario(name="plain")).true_plant() == ArmParams.paper()
