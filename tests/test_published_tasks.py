"""docs/tasks.md's published tables, every cell, against their documented commands: the task
family's (three tasks x the paper scenario and the test family x 9 controllers and policies) and
the three-link arm's. Apart from tests/test_published.py, whose helpers they use, so that the two
files' evaluations run on two pytest-xdist workers."""

import pytest
from test_published import ROOT, TASK_BASELINES, TASK_SCENARIOS, _check_mean_ci_tables, _evaluated, _table_after, check_task_row

import crobot_gym  # noqa: F401


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [s for s in TASK_SCENARIOS if ":" in s])
def test_task_family_tables_reproduce_off_the_circle(scenario):
    """docs/tasks.md's first tables, the offset circle's and the wall's rows (the circle's are in
    test_published.py, where they share the residual-rl.md tables' evaluation)."""
    assert check_task_row(scenario) == 3 * 9


THREE_LINK_SCENARIOS = ["wall3:paper", "wall3:test_nominal", "wall3:test_easy", "wall3:test_medium", "wall3:test_hard"]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", THREE_LINK_SCENARIOS)
def test_three_link_task_tables_reproduce_cell_for_cell(scenario):
    """docs/tasks.md's three-link tables, every cell (cost, tracking, force; 5 baselines x the paper
    scenario and the 4 test members; mean and 95% CI over 10 seeds), against the evaluation of
    its documented command (crobot-eval -t wall3 -s paper -s test --seeds 10), a scenario a test,
    the first evaluating the five rows at once as the command does (a scenario's episodes are the
    same alone or beside the others: the batched engine runs every arm on its own; the 15 cells of
    2026-12-15 that had moved were stale, not order-dependent). To the printed digits, as every
    published table; the unstable episodes (costs of 1e4 to 2e5) are deterministic too (the same
    on either engine), so they are pinned as well. A broken per-joint perturbation, reference or
    model term of the n-joint env moves these."""
    from crobot_gym.episodes import expand_names
    from crobot_gym.evaluation import summarize

    doc = ROOT / "docs" / "tasks.md"
    assert "crobot-eval -t wall3 -s paper -s test --seeds 10 --no-figures" in doc.read_text()
    markers = (("#### Three links: episode cost", "cost"), ("#### Three links: tracking error RMS", "tracking_rms_deg"),
               ("#### Three links: force error RMS", "force_rms"))  # fmt: skip
    header, _ = _table_after(doc, markers[0][0])
    assert sorted(header[1:]) == sorted(TASK_BASELINES)
    assert expand_names(["wall3:paper", "wall3:test"]) == THREE_LINK_SCENARIOS  # the command's five rows
    records = [r for r in _evaluated(TASK_BASELINES, THREE_LINK_SCENARIOS, range(10)) if r["scenario"] == scenario]
    rows = {(r["scenario"], r["controller"]): r for r in summarize(records)}
    assert _check_mean_ci_tables(doc, rows, TASK_BASELINES, markers) == 3 * len(TASK_BASELINES)  # 5 x 15 = 75 cells


@pytest.mark.slow
@pytest.mark.parametrize("args", [[], ["--margin"]])
def test_the_three_link_benchmark_tables_reproduce(capsys, monkeypatch, args):
    """docs/tasks.md's two tables of benchmarks/three_link.py (every baseline on the three-link
    paper scenario for 2 s; test_medium's force loop with one perturbation removed at a time),
    every row as the command prints it."""
    import sys

    sys.path.insert(0, str(ROOT))
    from benchmarks import three_link

    doc = (ROOT / "docs" / "tasks.md").read_text()
    assert "python benchmarks/three_link.py" + "".join(" " + a for a in args) in doc
    monkeypatch.setattr(sys, "argv", ["three_link.py", *args])
    three_link.main()
    rows = [ln.strip() for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ") and "---" not in ln]
    published = {ln.strip() for ln in doc.splitlines() if ln.strip().startswith("| ")}
    assert len(rows) == (6 if not args else 11) and [r for r in rows if r not in published] == []
