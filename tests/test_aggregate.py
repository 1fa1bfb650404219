"""The RL aggregates (crobot_gym.evaluation.aggregate) on data whose answer is known."""

import re

import numpy as np
import pytest

pytest.importorskip("rliable")

from crobot_gym.evaluation.aggregate import (  # noqa: E402
    estimates_table,
    improvement_table,
    interval_estimates,
    learning_band,
    performance_profiles,
    probability_of_improvement,
    score_matrices,
)


def _records(controller, scenario, seeds, costs):
    return [{"controller": controller, "scenario": scenario, "seed": s, "backend": "analytic", "cost": c}
            for s, c in zip(seeds, costs)]  # fmt: skip


def test_score_matrices_stack_seeds_and_episodes_per_task():
    recs = (_records("a/seed_0", "t1", [0, 1], [1, 2]) + _records("a/seed_1", "t1", [0, 1], [3, 4])
            + _records("a/seed_0", "t2", [0, 1], [5, 6]) + _records("a/seed_1", "t2", [0, 1], [7, 8]))  # fmt: skip
    mats = score_matrices(recs, {"a": ["a/seed_0", "a/seed_1"]})
    np.testing.assert_array_equal(mats["a"], [[1, 5], [2, 6], [3, 7], [4, 8]])
    with pytest.raises(ValueError, match="lacks records"):
        score_matrices(recs[:-1], {"a": ["a/seed_0", "a/seed_1"]})


def test_iqm_mean_and_intervals_against_direct_computation():
    from scipy.stats import trim_mean

    rng = np.random.default_rng(0)
    x = rng.lognormal(1.0, 1.0, (50, 4))
    est = interval_estimates({"x": x}, reps=200)["x"]
    assert est["iqm"][0] == pytest.approx(trim_mean(x.ravel(), 0.25))
    assert est["mean"][0] == pytest.approx(x.mean())
    for lo_hi in (est["iqm"], est["mean"]):
        assert lo_hi[1] < lo_hi[0] < lo_hi[2]
    assert est["iqm"][0] < est["mean"][0]  # the IQM is robust to the heavy right tail
    assert "IQM cost" in estimates_table({"x": est}) and "| x |" in estimates_table({"x": est})


def test_probability_of_improvement_is_about_costs():
    rng = np.random.default_rng(1)
    low, high = rng.normal(1.0, 0.1, (40, 3)), rng.normal(2.0, 0.1, (40, 3))
    probs = probability_of_improvement({"low": low, "high": high}, [("low", "high"), ("high", "low")], reps=100)
    assert probs[("low", "high")][0] == pytest.approx(1.0) and probs[("high", "low")][0] == pytest.approx(0.0)
    same = probability_of_improvement({"a": low, "b": low.copy()}, [("a", "b")], reps=100)[("a", "b")]
    assert same[0] == pytest.approx(0.5) and same[1] <= 0.5 <= same[2]
    assert "P(X costs less than Y)" in improvement_table(probs)


def test_probability_of_improvement_on_two_processes_gives_the_same_numbers():
    """Each pair has its own seeded generator: sharing the pairs out among processes changes no bit."""
    rng = np.random.default_rng(3)
    mats = {k: rng.normal(mu, 0.3, (10, 2)) for k, mu in (("a", 1.0), ("b", 1.1), ("c", 1.5))}
    pairs = [("a", "b"), ("b", "c"), ("a", "c"), ("c", "a")]
    one = probability_of_improvement(mats, pairs, reps=50)
    assert probability_of_improvement(mats, pairs, reps=50, workers=2) == one
    assert 0.0 < one[("a", "b")][0] < 1.0 and one[("c", "a")][0] < 0.5 < one[("a", "c")][0]


def test_performance_profile_is_the_fraction_below_each_tau():
    x = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [4.0, 40.0]])
    prof, ci = performance_profiles({"x": x}, np.array([0.5, 2.5, 25.0, 100.0]), reps=200)
    np.testing.assert_allclose(prof["x"], [0.0, 0.25, 0.75, 1.0])  # cost < tau: 0, 2, 6 and 8 of 8 runs
    assert ci["x"].shape == (2, 4)


def test_learning_band_contains_the_mean_and_narrows_with_agreeing_seeds():
    rng = np.random.default_rng(2)
    curves = [np.linspace(10, 1, 8) + rng.normal(0, s, 8) for s in (1, 1, 1, 1, 1)]
    mean, lo, hi = learning_band(curves, reps=500)
    assert np.all(lo <= mean) and np.all(mean <= hi)
    tight = learning_band([np.linspace(10, 1, 8)] * 3, reps=200)
    np.testing.assert_allclose(tight[1], tight[2])


@pytest.mark.slow
def test_the_study_script_writes_its_tables_and_figures(tmp_path):
    """benchmarks/rl_study.py end to end on a tiny study: two seeds of a residual PPO trained for a
    few steps, one baseline, two tasks, two episodes each."""
    import sys

    import yaml

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "benchmarks"))
    import rl_study
    from test_agents import _small_cfg

    from agents.train import train_seeds

    cfg = {**_small_cfg(tmp_path, 64), "out": str(tmp_path / "runs" / "residual_ppo_adaptive_vsc"), "eval_freq": 64}
    train_seeds(cfg, [0, 1], progress=False)
    study = {"seeds": "0-1", "episodes": 2, "tasks": ["test_nominal"], "runs": str(tmp_path / "runs"),
             "baselines": ["adaptive_vsc", "fixed_vsc"],
             "methods": {"residual_ppo_adaptive_vsc": "--algo ppo --base adaptive_vsc", "ppo": "--algo ppo --base none"}}  # fmt: skip
    conf = tmp_path / "study.yml"
    conf.write_text(yaml.safe_dump(study))
    assert rl_study.main(["--config", str(conf), "--out", str(tmp_path / "out"), "--reps", "200"]) == 0
    text = (tmp_path / "out" / "rl-study.md").read_text()
    assert "| residual_ppo_adaptive_vsc |" in text and "| fixed_vsc |" in text and "IQM cost" in text
    assert "residual_ppo_adaptive_vsc | adaptive_vsc |" in text  # P(improvement) against its base
    assert "Not trained yet: ppo" in text and "## Training wall time" in text and "| scripted |" in text
    figs = sorted(p.name for p in (tmp_path / "out" / "figures").glob("rl_*.png"))
    assert figs == ["rl_improvement.png", "rl_intervals.png", "rl_learning_curves.png", "rl_profiles.png"]
    assert "| method | seeds | transitions | median [s] | each seed [s] |" in text
    summary = text.split("## Summary\n\n")[1].split("\n\n")[0].splitlines()  # one row per trained method
    assert summary[0].startswith("| method | base | transitions | training [s] | test family IQM | paper IQM |")
    assert len(summary) == 3 and summary[2].startswith("| residual_ppo_adaptive_vsc | adaptive_vsc | 128 |")
    assert summary[2].endswith(" | - / - | 0 of 4 |")  # no test_medium nor test_hard in this tiny study; 2 seeds x 2 episodes
    page = (tmp_path / "out" / "rl-study.html").read_text()  # the same page, sortable, its figures linked beside it
    assert page.count("<table class=sortable>") == sum(1 for a, b in zip(text.splitlines(), text.splitlines()[1:])
                                                       if a.startswith("|") and b.startswith("|---"))  # fmt: skip
    assert sorted(re.findall(r"src='(figures/rl_\w+\.png)'", page)) == [f"figures/{f}" for f in figs]
    assert "http" not in page.replace("https://", "").split("<body>")[0]
    assert "<th data-type=number>IQM cost [95% CI]</th>" in page and "data-value='" in page
    # the page now exists: a run that lacks a method (ppo) may not replace it, unless forced
    assert rl_study.main(["--config", str(conf), "--out", str(tmp_path / "out"), "--reps", "200"]) == 2
    assert (tmp_path / "out" / "rl-study.md").read_text() == text
    assert rl_study.main(["--config", str(conf), "--out", str(tmp_path / "out"), "--reps", "200", "--force"]) == 0


def test_the_study_script_with_no_runs_writes_nothing(tmp_path, capsys):
    import sys

    import yaml

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "benchmarks"))
    import rl_study

    study = {"seeds": "0-1", "episodes": 2, "tasks": ["test_nominal"], "runs": str(tmp_path / "runs"),
             "baselines": ["adaptive_vsc"], "methods": {"ppo": "--algo ppo --base none"}}  # fmt: skip
    (tmp_path / "study.yml").write_text(yaml.safe_dump(study))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "rl-study.md").write_text("the published study\n")
    assert rl_study.main(["--config", str(tmp_path / "study.yml"), "--out", str(tmp_path / "out")]) == 2
    assert "no trained runs under" in capsys.readouterr().err
    assert (tmp_path / "out" / "rl-study.md").read_text() == "the published study\n"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["rl-study.md"]


def test_a_methods_intervals_do_not_depend_on_the_other_methods_listed():
    # Each method's bootstrap has its own seeded generator: adding a row to the study (a new
    # method) must not move the intervals already published for the others.
    rng = np.random.default_rng(1)
    x, y, z = (rng.lognormal(1.0, 1.0, (20, 4)) for _ in range(3))
    alone = interval_estimates({"x": x}, reps=300)["x"]
    assert interval_estimates({"z": z, "y": y, "x": x}, reps=300)["x"] == alone
    p_alone = probability_of_improvement({"x": x, "y": y}, [("x", "y")], reps=300)[("x", "y")]
    both = probability_of_improvement({"x": x, "y": y, "z": z}, [("z", "y"), ("x", "y")], reps=300)
    assert both[("x", "y")] == p_alone


def test_the_study_trains_each_missing_seed_once_in_its_own_process(tmp_path, monkeypatch):
    """``--train``: one crobot-train per (method, seed) whose run is not finished, ``workers`` at
    once, each logging beside its run; a failed run is named and the study exits non-zero."""
    import subprocess
    import sys
    import threading

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "benchmarks"))
    import rl_study

    runs = tmp_path / "runs"
    (runs / "a" / "seed_1").mkdir(parents=True)
    (runs / "a" / "seed_1" / "final_actor.safetensors").write_bytes(b"")  # finished: skipped
    calls, lock = [], threading.Lock()

    class Done:
        def __init__(self, rc):
            self.returncode = rc

    def fake_run(cmd, stdout, stderr):
        with lock:
            calls.append(cmd)
        stdout.write(f"trained {cmd}\n")
        return Done(1 if cmd[cmd.index("--seeds") + 1] == "2" and "b" in cmd[cmd.index("--out") + 1] else 0)

    monkeypatch.setattr(subprocess, "run", fake_run)
    cfg = {"seeds": "0-2", "runs": str(runs), "workers": 2, "methods": {"a": "--algo ppo", "b": "--algo sac --base none"}}
    with pytest.raises(SystemExit, match="1 of 5 runs failed"):
        rl_study.train_missing(cfg)
    done = sorted((c[c.index("--out") + 1].rsplit("/", 1)[-1], c[c.index("--seeds") + 1]) for c in calls)
    assert done == [("a", "0"), ("a", "2"), ("b", "0"), ("b", "1"), ("b", "2")]
    assert all(c[:3] == ["crobot-train", "--algo", c[2]] and "--trust-pickle" in c for c in calls)
    assert "trained" in (runs / "b" / "seed_0.log").read_text()
    with pytest.raises(SystemExit, match="workers must be at least 1"):
        rl_study.train_missing(cfg, workers=-1)
