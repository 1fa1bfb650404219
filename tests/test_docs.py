"""Every fast command and Python block of the README and docs/ runs as written (see
``tests/doc_commands.py``; the slow ones run with ``python tests/doc_commands.py --run slow``).
The fast ones that run episodes are marked ``slow`` for pytest: they run with ``--run-slow``."""

from __future__ import annotations

import re

import pytest
from doc_commands import RULES, extract, run, scratch, unique

COMMANDS, FILES = extract()
FAST = [c for c in unique(COMMANDS) if c.speed == "fast"]
PARAMS = [pytest.param(c, id=c.id, marks=[pytest.mark.slow] if c.runs_episodes else []) for c in FAST]


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    return {}


@pytest.mark.parametrize("cmd", PARAMS)
def test_documented_command_runs(cmd, workdirs, tmp_path_factory):
    if cmd.page not in workdirs:  # one scratch folder per page: its commands run in page order
        workdirs[cmd.page] = scratch(cmd.page, FILES, tmp_path_factory.mktemp(re.sub(r"\W", "_", cmd.page)))
    if "mujoco" in cmd.text:
        pytest.importorskip("mujoco")
    res = run(cmd, workdirs[cmd.page], timeout=120)
    assert res.returncode == 0, f"{cmd.id} failed:\n{cmd.text}\n--- stderr ---\n{res.stderr[-3000:]}"


def test_the_extraction_finds_what_the_pages_document():
    ids = {c.id.split(":")[0] for c in COMMANDS}
    assert {"README.md", "docs/residual-rl.md", "docs/scenarios.md", "docs/mujoco.md"} <= ids
    texts = [c.text for c in COMMANDS]
    assert any(t.startswith("crobot-eval --list") for t in texts) and any(c.kind == "python" for c in COMMANDS)
    assert "my_scenario.yaml" in FILES["docs/scenarios.md"]
    assert len(FAST) >= 10
    for kind, pattern, _ in RULES:  # no rule left behind by an edit of the docs
        assert any(re.search(pattern, t) for t in texts), f"rule {pattern!r} ({kind}) matches no documented command"


def test_the_readme_picture_is_drawn_by_its_command(tmp_path):
    """benchmarks/episode_picture.py, the README's figure, into a scratch file (the documented
    command writes docs/figures/episode.png; doc_commands.py --run slow runs it there)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import episode_picture

    assert episode_picture.main(["--out", str(tmp_path / "episode.png")]) == 0
    assert (tmp_path / "episode.png").stat().st_size > 20_000


def test_the_readme_quotes_the_study_summary_as_written():
    """The README's RL-study table is the summary benchmarks/rl_study.py wrote into
    docs/rl-study.md, row for row (a regenerated study that is not copied over fails here)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    study = (root / "docs" / "rl-study.md").read_text()
    assert "## Summary\n\n" in study, "docs/rl-study.md has no summary: regenerate it with python benchmarks/rl_study.py"
    table = study.split("## Summary\n\n")[1].split("\n\n")[0]
    assert table.count("\n") >= 10 and table in (root / "README.md").read_text()
