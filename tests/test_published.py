"""The numbers the README publishes, pinned: the paper table, re-measured and compared with the
README's own cells, so the doc and this test cannot drift apart (change one, the other fails)."""

from pathlib import Path

import pytest

import crobot_gym  # noqa: F401
from crobot_gym.evaluation import evaluate

#: Records already evaluated in this file's run, by (controller, scenario, seeds): the published
#: tables share rows (residual-rl.md's test family is tasks.md's circle rows), and each is run once.
_EVALUATED: dict = {}


def _evaluated(names, scenarios, seeds) -> list:
    """``evaluate(names, scenarios, seeds, off_task=True).records``, each (controller, scenario)
    run once per test run of this file and reused (an episode is the same alone or beside
    others: the batched engine steps every arm on its own)."""
    from crobot_gym.episodes import expand_names

    flat, seeds = expand_names(list(scenarios)), tuple(seeds)
    wanted: dict = {}  # the scenarios not run yet -> the names not run on them, one evaluation each
    for n in names:
        if todo := tuple(sc for sc in flat if (n, sc, seeds) not in _EVALUATED):
            wanted.setdefault(todo, []).append(n)
    for todo, missing in wanted.items():
        for r in evaluate(missing, list(todo), seeds, off_task=True).records:
            _EVALUATED.setdefault((r["controller"], r["scenario"], seeds), []).append(r)
    return [r for sc in flat for n in names for r in _EVALUATED[(n, sc, seeds)]]

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("cost", "tracking_rms_deg", "force_rms", "force_max", "torque_rms", "chattering")


def _readme_paper_table() -> dict[str, list[str]]:
    text = (ROOT / "README.md").read_text()
    head = text.index("| controller | cost | tracking_rms_deg | force_rms [N/m]")
    rows = {}
    for line in text[head:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


def _half_unit(cell: str) -> float:
    """Half a unit of the last printed digit: what rounding to the printed cell allows."""
    mantissa, _, exp = cell.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (-decimals) * (10.0 ** int(exp) if exp else 1.0)


def test_reproducing_the_paper_shows_the_readme_table():
    """docs/reproducing-the-paper.md's measured table is the README's (pinned below), row for row."""
    header, rows = _table_after(ROOT / "docs" / "reproducing-the-paper.md", "## Measured table")
    assert header[:2] == ["controller", "cost"] and header[2:] == [
        "tracking_rms_deg", "force_rms [N/m]", "force_max [N/m]", "torque_rms [N m]", "chattering [N m/s]"]  # fmt: skip
    assert {r[0]: r[1:] for r in rows} == _readme_paper_table()


def test_readme_paper_table_reproduces():
    """Every controller's row of the README's paper table, to its printed digits (the paper
    scenario is deterministic; tolerance: half a unit of the last digit, plus 1e-9 relative for
    another machine's rounding). A broken law moves these by far more: halving the VSC robust
    term or doubling eta changes adaptive_vsc's tracking error by more than 1%."""
    table = _readme_paper_table()
    assert {"adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"} <= set(table)
    recs = {r["controller"]: r for r in evaluate(list(table), ["paper"], [0]).records}
    for name, cells in table.items():
        rec = recs[name]
        for col, cell in zip(COLUMNS, cells):
            value = float(cell)
            assert rec[col] == pytest.approx(value, abs=_half_unit(cell) * 1.0001, rel=1e-9), (name, col, rec[col], cell)


# --------------------------------------------------------------------------- tables of docs/
def _table_after(path: Path, marker: str) -> tuple[list[str], list[list[str]]]:
    """The Markdown table that follows ``marker`` in ``path``: its header and its rows' cells."""
    text = path.read_text()
    lines = text[text.index(marker):].splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return header, rows


def _mean_ci(cell: str) -> tuple[str, str | None]:
    """``"20.48 ± 3.615 (9/10 term.)"`` -> ``("20.48", "3.615")``."""
    cell = cell.split(" (")[0]
    mean, _, ci = cell.partition(" ± ")
    return mean.strip(), (ci.strip() or None)


def _close(value: float, cell: str) -> bool:
    return value == pytest.approx(float(cell), abs=_half_unit(cell) * 1.0001, rel=1e-9)


SHIPPED = ("residual_adaptive_vsc", "residual_computed_torque", "residual_regressor_adaptive_observer")
TASK_BASELINES = ["adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"]


@pytest.mark.slow
def test_residual_rl_test_family_tables_reproduce_every_column():
    """docs/residual-rl.md's test-family tables, every column (the baselines and the shipped
    policies; cost, tracking, force: mean and 95% CI over the 10 seeds of each member),
    re-measured in one evaluation of them all, as the page's command runs. Tolerance: half a unit
    of the printed digit, as for the paper table. A flipped residual sign or swapped sin/cos
    features moves the costs by orders of magnitude."""
    from crobot_gym.evaluation import summarize

    doc = ROOT / "docs" / "residual-rl.md"
    header, _ = _table_after(doc, MEAN_CI_MARKERS[0][0])
    names = header[1:]
    assert set(SHIPPED) <= set(names) and set(TASK_BASELINES) <= set(names)
    rows = {(r["scenario"], r["controller"]): r for r in summarize(_evaluated(names, ["test"], range(10)))}
    assert _check_mean_ci_tables(doc, rows, names) == 3 * 4 * len(names)


@pytest.mark.slow
def test_residual_rl_paired_table_reproduces(tmp_path, capsys):
    """docs/residual-rl.md's paired comparison is what its command (python benchmarks/paired.py
    results/test/metrics.json, on the page's evaluation) prints, line for line; the records are
    the evaluation of the test-family tables above (reused, not run again)."""
    import json
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import paired

    doc = ROOT / "docs" / "residual-rl.md"
    assert "python benchmarks/paired.py results/test/metrics.json" in doc.read_text()
    header, _ = _table_after(doc, MEAN_CI_MARKERS[0][0])
    (tmp_path / "metrics.json").write_text(json.dumps([r.to_dict() for r in _evaluated(header[1:], ["test"], range(10))]))
    paired.main(str(tmp_path / "metrics.json"))
    printed = capsys.readouterr().out.strip().splitlines()
    lines = doc.read_text().splitlines()
    start = lines.index(printed[0])
    assert lines[start:start + len(printed)] == printed


@pytest.mark.slow
@pytest.mark.parametrize("page, args", [
    ("residual-rl.md", ["--policy", "agents/shipped/residual_computed_torque"]),
    ("tasks.md", ["--policy", "agents/shipped/residual_wall_adaptive_vsc", "--family", "wall:train"]),
])  # fmt: skip
def test_observer_threshold_table_reproduces(capsys, page, args):
    """The threshold tables of docs/residual-rl.md (the shipped computed-torque residual) and
    docs/tasks.md (the wall's residual): the observer gate's grid on the train family, every
    number of every row as its command prints it."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import observer_thresholds

    doc = (ROOT / "docs" / page).read_text()
    assert "python benchmarks/observer_thresholds.py " + " ".join(args) in doc
    assert observer_thresholds.main(args) == 0
    def cells(line):  # a row's numbers: the page labels its rows in words of its own ("**1.5** (chosen)")
        return tuple(c.strip() for c in line.strip().strip("|").split("|")[1:])

    rows = [cells(ln) for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ") and " / " in ln and "gate x" not in ln]
    published = {cells(ln) for ln in doc.splitlines() if ln.strip().startswith("| ") and " / " in ln}
    assert len(rows) == 8 and all(r in published for r in rows), [r for r in rows if r not in published]


@pytest.mark.slow
def test_scenarios_leaderboard_reproduces_cell_for_cell():
    """docs/scenarios.md's leaderboard (crobot-eval --scenario all --seeds 5: every baseline and
    shipped policy of the circle over the 13 scenarios of the suite), every cell of its cost,
    tracking and force tables, and its mean-rank table, against one evaluation of the command."""
    from crobot_gym.evaluation import leaderboard, summarize

    doc = ROOT / "docs" / "scenarios.md"
    assert "crobot-eval --scenario all --seeds 5 --out results/suite" in doc.read_text()
    markers = (("### Episode cost (lower is better)", "cost"), ("### Tracking error RMS [deg]", "tracking_rms_deg"),
               ("### Force error RMS [N/m]", "force_rms"))  # fmt: skip
    header, table = _table_after(doc, markers[0][0])
    names = header[1:]
    rows = summarize(evaluate(names, ["all"], range(5)).records)
    by = {(r["scenario"], r["controller"]): r for r in rows}
    assert _check_mean_ci_tables(doc, by, names, markers) == 3 * len(table) * len(names) == 3 * 13 * 8
    _, ranks = _table_after(doc, "### Mean rank over the 13 scenarios")
    measured = leaderboard(rows)
    measured_ranks = measured[measured.index("## Mean rank over all scenarios"):].splitlines()[4:4 + len(ranks)]
    assert [[c.strip() for c in ln.strip("|").split("|")] for ln in measured_ranks] == ranks


MEAN_CI_MARKERS = (("### Episode cost", "cost"), ("### Tracking error RMS", "tracking_rms_deg"),
                   ("### Force error RMS", "force_rms"))  # fmt: skip


def _check_mean_ci_tables(doc: Path, rows: dict, names, markers=MEAN_CI_MARKERS) -> int:
    """Every ``mean ± CI`` cell of ``names`` in the doc's cost, tracking and force tables (the
    tables after ``markers``) that ``rows`` (summaries by scenario and controller) re-measured,
    compared to its printed digits; returns how many were checked."""
    checked = 0
    for marker, metric in markers:
        header, table = _table_after(doc, marker)
        for cells in table:
            for name in names:
                row = rows.get((cells[0], name))
                if row is None:
                    continue
                mean, ci = _mean_ci(cells[header.index(name)])
                assert _close(row[metric], mean), (marker, cells[0], name, row[metric], mean)
                assert ci is not None and _close(row[metric + "_ci95"], ci), (marker, cells[0], name, row[metric + "_ci95"], ci)
                checked += 1
    return checked


MUJOCO_COLUMNS = {"cost": "cost", "tracking_rms_deg": "tracking_rms_deg", "force_rms [N/m]": "force_rms",
                  "force_max [N/m]": "force_max", "torque_rms [N m]": "torque_rms", "chattering [N m/s]": "chattering"}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco", "mujoco_contact"])
def test_mujoco_three_backend_table_reproduces(backend):
    """docs/mujoco.md's paper scenario on the three backends: every MuJoCo row (bilateral and
    contact), re-measured, to the printed digits (half a unit; MuJoCo is deterministic for a given
    build, and a MuJoCo release that moves a printed digit must update the doc). The analytic rows
    are the paper table's, pinned above; the agreement of the backends is what this pins."""
    pytest.importorskip("mujoco")
    header, table = _table_after(ROOT / "docs" / "mujoco.md", "## Paper scenario on the three backends")
    rows = [dict(zip(header, cells)) for cells in table if cells[0] != "analytic"]
    names = list(dict.fromkeys(r["controller"] for r in rows))
    assert len(rows) == 2 * len(names) and len(names) == 8
    rows = [r for r in rows if r["backend"] == backend]
    recs = {(r["backend"], r["controller"]): r for r in evaluate(names, ["paper"], [0], backend=[backend]).records}
    for row in rows:
        rec = recs[(row["backend"], row["controller"])]
        for col, key in MUJOCO_COLUMNS.items():
            assert _close(rec[key], row[col]), (row["backend"], row["controller"], col, rec[key], row[col])


TASK_SCENARIOS = [f"{task}{sc}" for task in ("", "offset_circle:", "wall:")
                  for sc in ("paper", "test_nominal", "test_easy", "test_medium", "test_hard")]  # fmt: skip


def check_task_row(scenario: str) -> int:
    """docs/tasks.md's first tables (cost, tracking, force; mean and 95% CI over 10 seeds), every
    cell: 9 controllers and policies x the 15 rows of its documented command (crobot-eval -t
    circle -t offset_circle -t wall -s paper -s test --seeds 10 --off-task), re-measured to the
    printed digits, one scenario a test. The first test of a task evaluates its five rows at once
    and the others read theirs (:func:`_evaluated`): a scenario's episodes are the same alone or
    beside the others, and one batch of 450 arms costs half of five of 90 (27 s against 5 x 14 s
    alone, 2026-12-22)."""
    from crobot_gym.evaluation import summarize

    doc = ROOT / "docs" / "tasks.md"
    assert "crobot-eval -t circle -t offset_circle -t wall -s paper -s test --seeds 10 --no-figures" in doc.read_text()
    header, table = _table_after(doc, "### Episode cost")
    names = header[1:]
    assert len(names) == 9 and [c[0] for c in table] == TASK_SCENARIOS
    task = scenario.split(":")[0] if ":" in scenario else ""
    same_task = [s for s in TASK_SCENARIOS if (s.split(":")[0] if ":" in s else "") == task]
    records = [r for r in _evaluated(names, same_task, range(10)) if r["scenario"] == scenario]
    rows = {(r["scenario"], r["controller"]): r for r in summarize(records)}
    assert _check_mean_ci_tables(doc, rows, names) == 3 * len(names)
    for marker, _ in MEAN_CI_MARKERS:  # a cell is labelled (off task) exactly where the policy ran off its task
        _, table = _table_after(doc, marker)
        for cells in table:
            if cells[0] == scenario:
                labelled = [n for n, c in zip(header[1:], cells[1:]) if n in names and c.endswith("(off task)")]
                assert labelled == [n for n in names if rows[(scenario, n)]["off_task"]], (marker, labelled)
    return 3 * len(names)  # the cells checked: cost, tracking and force of every column


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [s for s in TASK_SCENARIOS if ":" not in s])
def test_task_family_tables_reproduce_on_the_circle(scenario):
    """docs/tasks.md's first tables, the circle's rows (the others: test_published_tasks.py)."""
    assert check_task_row(scenario) == 3 * 9


@pytest.mark.slow
def test_the_adaptive_sensitivity_table_reproduces(capsys):
    """docs/reproducing-the-paper.md's sensitivity table is what its command
    (python benchmarks/adaptive_sensitivity.py) prints, line for line: the adaptive law's
    tracking, force and final gains under each changed interpretation."""
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import adaptive_sensitivity

    doc = (ROOT / "docs" / "reproducing-the-paper.md").read_text()
    assert "python benchmarks/adaptive_sensitivity.py" in doc
    adaptive_sensitivity.main()
    printed = capsys.readouterr().out.strip().splitlines()
    start = doc.splitlines().index(printed[0])
    assert doc.splitlines()[start:start + len(printed)] == printed
