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
    res = run(cmd, workdirs[cmd.page], timeout=120, preloaded=True)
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


def test_a_preloaded_command_runs_as_in_a_new_process(tmp_path):
    """tests/preload.py's children run a documented command as a new process would: the same
    output and exit code (0, 2 with the CLI's message for a bad argument, 1 with the traceback of
    an exception), the command's folder, its environment, and ``sys.argv`` and ``sys.path`` as
    the interpreter sets them; and they start with the package and its kernels loaded."""
    import json
    import subprocess

    import preload
    from doc_commands import _environment

    env = {**_environment(), "CROBOT_PRELOAD_PROBE": "1"}
    for argv in (["crobot-eval", "--list"], ["crobot-eval", "--seeds", "x"], ["crobot-report", "nothing"]):
        forked = preload.run(argv, tmp_path, env, timeout=60)
        new = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
        assert (forked.returncode, forked.stdout, forked.stderr) == (new.returncode, new.stdout, new.stderr), argv
    assert forked.returncode == 2 and "no metrics.json" in forked.stderr
    code = ("import json, os, sys; print(json.dumps([os.getcwd(), sys.argv, sys.path, sorted(os.listdir()),"
            " os.environ.get('CROBOT_PRELOAD_PROBE'), '__mp_main__' in sys.modules, 'pytest' in sys.modules]))")
    (tmp_path / "probe.py").write_text(code)
    for argv in (["python", "probe.py", "a b"], ["python", "-c", code, "a b"]):
        forked = preload.run(argv, tmp_path, env, timeout=60)
        new = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
        assert forked.returncode == new.returncode == 0, forked.stderr
        seen = json.loads(new.stdout)
        assert seen[:2] == [str(tmp_path), ["probe.py", "a b"] if argv[1] == "probe.py" else ["-c", "a b"]]
        assert json.loads(forked.stdout) == seen and seen[3:] == [["probe.py"], "1", False, False]
    boom = preload.run(["python", "-c", "raise RuntimeError('boom')"], tmp_path, env, timeout=60)
    assert boom.returncode == 1 and "RuntimeError: boom" in boom.stderr
    if not preload.AVAILABLE:  # no forkserver here: every command ran in a new process
        return
    # and the server has loaded the package and its kernels (a preload it cannot import is left out without a word)
    probe = "from crobot_gym.perturbations import compiled; print(bool(compiled._torque_period_kernel.signatures))"
    assert preload.run(["python", "-c", probe], tmp_path, env, timeout=60).stdout.split() == ["True"]


def test_only_plain_program_lines_run_preloaded():
    """A line with a pipe, a redirection, a variable, a glob or a program that is not the
    project's runs in bash as written."""
    from doc_commands import in_process_argv

    assert in_process_argv("crobot-eval -t wall  # a comment") == ["crobot-eval", "-t", "wall"]
    assert in_process_argv("python -c 'import crobot_gym'") == ["python", "-c", "import crobot_gym"]
    for line in ("crobot-eval --list | head", "python -m x > out", "crobot-eval --out $HOME", "python benchmarks/*.py",
                 "ls results", "python -u x.py", "crobot-eval -c a; crobot-eval -c b", "python", "crobot-eval 'open"):
        assert in_process_argv(line) is None, line
