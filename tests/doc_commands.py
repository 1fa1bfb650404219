"""Every shell command and Python block of the README and ``docs/``, extracted and run.

    python tests/doc_commands.py              # list every documented command with its class
    python tests/doc_commands.py --run slow   # run the slow ones (training, long evaluations)
    python tests/doc_commands.py --run slow --timesteps-cap 20000   # the same, training 20k steps a run
    python tests/doc_commands.py --run setup  # the README's install one-liners, in a fresh clone

``tests/test_docs.py`` runs the ``fast`` ones on every test run, so a documented line that stops
working fails the suite. There, a line that runs one of the project's programs or ``python`` with
plain arguments, and every Python block, runs in a process forked from a server that has loaded
the package (``tests/preload.py``: 85 s for the file against 131 s with a new process a command,
side by side on 2026-12-22); ``CROBOT_DOCS_SUBPROCESS=1`` runs each in a new process. Each command
is classified by the first rule of :data:`RULES` that matches it; a command no rule knows is
``fast``. Fast and slow commands of one page run in order in one scratch folder (so a page's
``results/test`` is there for the page's next command), which holds links to the repository's
``agents``, ``benchmarks`` and ``tests`` folders, the page's ``file=NAME`` blocks (```` ```yaml
file=my_scenario.yaml ````) as files, and nothing else.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import preload

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")))

#: ``(kind, pattern, why)``: the first pattern found in a command gives its kind.
#: ``setup``: installs (run in a fresh clone by ``--run setup``; CI runs the test one-liner);
#: ``install``: a step of an install named in prose (not run alone: it would install outside a venv);
#: ``never``: not runnable unattended (a server, a GUI); ``slow``: minutes (``--run slow``);
#: ``fast``: runs in the tests.
RULES: tuple[tuple[str, str, str], ...] = (
    ("never", r"crobot-train \.\.\.", "a template (the arguments are in benchmarks/rl_study.yml), not a command"),
    ("setup", r"^python3 -m venv", "installs: the README's one-liners, run in a fresh clone"),
    ("install", r"^pip install", "one step of an install (the README's one-liners install everything)"),
    ("never", r"^tensorboard ", "a server that runs until stopped"),
    ("never", r"^python -m pytest", "the test suite itself (CI runs it; this runs inside it)"),
    ("never", r"^mutmut ", "mutation testing: hours on two cores (docs/testing.md)"),
    ("never", r"tests/mutation_sample\.py (sample|score)", "needs mutmut's results (mutants/, not in the repository)"),
    ("never", r"tests/doc_commands\.py --run", "runs the documented commands themselves"),
    ("never", r"^python -m mujoco\.viewer", "an interactive viewer: needs a display"),
    ("slow", r"^crobot-train (?!--help)", "trains for minutes"),
    ("never", r"rl_zoo3\.train .*-optimize", "a hyperparameter search: hours of a core (a one-trial variant runs in test_agents)"),
    ("never", r"benchmarks/tune_offpolicy\.py", "the off-policy search (hours), its report (runs/, not in the repository) or a timing"),
    ("slow", r"^python -m rl_zoo3\.train", "trains the YAML's 1.2M steps (a fast variant runs in test_agents)"),
    ("slow", r"--policy runs/", "needs a policy trained by a slow command"),
    ("slow", r"benchmarks/learning_curves\.py", "needs the runs of the slow training commands"),
    ("slow", r"benchmarks/speed\.py", "about 7 minutes of timing"),
    ("never", r"benchmarks/rl_study\.py --train", "the study itself: hours of training (tests/test_aggregate.py runs a tiny one)"),
    ("never", r"benchmarks/rl_study\.py$", "evaluates the study's trained runs (runs/study, not in the repository) and rewrites docs/rl-study.md"),
    ("slow", r"benchmarks/adaptive_sensitivity\.py", "about 25 s of episodes"),
    ("slow", r"benchmarks/observer_thresholds\.py --policy", "a minute of train-family episodes"),
    ("never", r"benchmarks/observer_thresholds\.py", "needs the study's observer-gated runs (runs/study, not in the repository)"),
    ("never", r"benchmarks/tune_ppo_fast\.py", "the search itself, an hour of both cores (--report reads its study: runs/, not in the repository)"),
    ("never", r"benchmarks/ppo_recipes\.py --train", "trains 10 runs: half an hour of both cores"),
    ("never", r"benchmarks/ppo_recipes\.py", "needs the recipes' runs (runs/recipes, not in the repository)"),
    ("slow", r"benchmarks/three_link\.py", "10 s of three-link episodes (about as long with --margin, batched)"),
    ("slow", r"benchmarks/episode_picture\.py$", "redraws the README's figure in docs/figures (tests/test_docs.py draws it elsewhere)"),
    ("slow", r"benchmarks/report_picture\.py$", "redraws the results page's picture in docs/figures with Chromium (tests/test_report.py checks the page)"),
    ("slow", r"tests/fuzz\.py --episodes \d+", "minutes of fuzzing (37 for 10 000 episodes)"),
    ("slow", r"--engine serial", "one episode at a time: the slow engine, for comparison"),
    ("slow", r"--scenario test --seeds 10", "320 episodes and 24 figures: about 15 s"),
    ("slow", r"benchmarks/paired\.py results/", "needs the results of the evaluation before it on its page"),
    ("never", r"--ray auto", "needs a running Ray cluster to join"),
    ("slow", r"--ray ", "starts a Ray cluster"),
    ("slow", r"--scenario all", "the whole suite: 10-20 s"),
    ("slow", r"-t circle -t offset_circle -t wall", "1 200 episodes: about 45 s"),
    ("slow", r"-t wall3 ", "250 three-link episodes: about 50 s"),
    ("slow", r"-b mujoco", "MuJoCo episodes: about 15 s"),
)

#: A fast command that runs episodes (an evaluation through the CLI or ``evaluate``): seconds
#: each, so ``tests/test_docs.py`` marks it ``slow`` (run with ``--run-slow``, as CI does).
#: The same evaluations are pinned in-process by ``tests/test_published.py``. ``crobot-report``
#: reads the folders those evaluations wrote, so it runs with them (the quick suite failed on it).
EPISODES = re.compile(r"^crobot-eval (?!--list|--help)|\bevaluate\(|^crobot-report (?!--help)", re.M)


@dataclass(frozen=True)
class Command:
    page: str
    line: int
    kind: str  # "shell" or "python"
    text: str

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"

    @property
    def speed(self) -> str:
        if self.kind == "python":
            return "fast"
        for kind, pattern, _ in RULES:
            if re.search(pattern, self.text):
                return kind
        return "fast"

    @property
    def runs_episodes(self) -> bool:
        return bool(EPISODES.search(self.text))

    @property
    def why(self) -> str:
        for kind, pattern, why in RULES:
            if self.kind == "shell" and re.search(pattern, self.text):
                return why
        return ""


_FENCE = re.compile(r"^```(\w*)([^\n]*)\n(.*?)^```", re.S | re.M)
_INLINE = re.compile(r"(?<!`)`((?:crobot-eval|crobot-train|python3? |tensorboard |pip install)[^`]*)`")
_PROGRAMS = ("crobot-eval", "crobot-train", "python", "python3", "pip", "tensorboard")


def _is_fragment(cmd: str) -> bool:
    """A mention, not a command: a bare program name or flag (``crobot-eval --policy``), a
    placeholder (``RUN``, ``FOLDER``, ``<...>``) or a ``python -c`` without its code."""
    words = cmd.split()
    if len(words) < 2 or re.search(r"\b(RUN|FOLDER|PATH|NAME)\b|<[^>]+>", cmd):
        return True
    if words[-1].startswith("-") and len(words) == 2:
        return True
    return words[:2] == ["python", "-c"] and len(words) == 2


def _shell_lines(block: str) -> list[tuple[int, str]]:
    out, pending, start = [], "", 0
    for i, raw in enumerate(block.splitlines()):
        line = raw.rstrip()
        if not pending:
            start = i
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line = pending + line
        pending = ""
        if line.strip() and not line.lstrip().startswith("#"):
            out.append((start, line.strip()))
    return out


def extract(pages=PAGES) -> tuple[list[Command], dict[str, dict[str, str]]]:
    """Every command of the pages, in page order, and each page's ``file=NAME`` blocks."""
    commands: list[Command] = []
    files: dict[str, dict[str, str]] = {}
    for page in pages:
        text = (ROOT / page).read_text()
        fenced = []
        for m in _FENCE.finditer(text):
            lang, info, body = m.group(1), m.group(2), m.group(3)
            first = text.count("\n", 0, m.start()) + 2
            fenced.append((m.start(), m.end()))
            name = re.search(r"file=(\S+)", info)
            if name:
                files.setdefault(page, {})[name.group(1)] = body
            elif lang == "bash":
                commands += [Command(page, first + i, "shell", c) for i, c in _shell_lines(body)]
            elif lang == "python":
                commands.append(Command(page, first, "python", body))
        for m in _INLINE.finditer(text):
            if any(a <= m.start() < b for a, b in fenced):
                continue
            cmd = " ".join(m.group(1).split())
            if cmd.split()[0] in _PROGRAMS and not _is_fragment(cmd):
                commands.append(Command(page, text.count("\n", 0, m.start()) + 1, "shell", cmd))
    commands.sort(key=lambda c: (PAGES.index(c.page) if c.page in PAGES else len(PAGES), c.line))
    return commands, files


def _long_options() -> dict[str, str]:
    """``crobot-eval``'s short options and their long names (``-t`` -> ``--task``)."""
    from crobot_gym.cli import build_parser

    return {o: a.option_strings[0] for a in build_parser()._actions for o in a.option_strings[1:] if a.option_strings[0].startswith("--")}


def _key(c: Command) -> str:
    """What a command runs, for telling two spellings of one apart: its text without a trailing
    comment, and ``crobot-eval``'s short options as their long ones (``crobot-eval -t wall`` is
    ``crobot-eval --task wall``)."""
    if c.kind == "python":
        return c.text
    text = re.sub(r"\s+#.*$", "", c.text).strip()
    if text.startswith("crobot-eval ") and "|" not in text and ";" not in text and "&" not in text:
        longs = _long_options()
        text = " ".join(longs.get(w, w) for w in text.split())
    return text


def unique(commands: list[Command]) -> list[Command]:
    """The first of each command that several pages document (the same line runs once)."""
    seen: set[str] = set()
    out = []
    for c in commands:
        if _key(c) not in seen:
            seen.add(_key(c))
            out.append(c)
    return out


def scratch(page: str, files: dict[str, dict[str, str]], where: Path) -> Path:
    """A working folder for one page's commands."""
    where.mkdir(parents=True, exist_ok=True)
    for name in ("agents", "benchmarks", "tests"):
        if not (where / name).exists():
            (where / name).symlink_to(ROOT / name)
    for name, body in files.get(page, {}).items():
        (where / name).write_text(body)
    return where


def _environment() -> dict[str, str]:
    return {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
            "MPLBACKEND": "Agg", "CUDA_VISIBLE_DEVICES": ""}  # fmt: skip


def run(cmd: Command, cwd: Path, timeout: float = 600, *, preloaded: bool = False) -> subprocess.CompletedProcess:
    """Run one command in ``cwd`` with this interpreter's environment (its ``bin`` first on the
    path, so ``crobot-eval`` and ``python`` are this install's). A Python block runs as a file.

    ``preloaded``: a command that is one of this project's programs with plain arguments (no
    pipe, redirection, variable or glob; :func:`in_process_argv`), or a Python block, runs in a
    process forked from a server that has imported the package and loaded its kernels
    (:mod:`preload`), as a new process would run it; the others, and every command when
    ``CROBOT_DOCS_SUBPROCESS=1`` is set, in a new process as written."""
    if cmd.kind == "python":
        script = cwd / f"_block_{cmd.line}.py"
        script.write_text(cmd.text)
        argv = ["python", str(script)]
    else:
        argv = in_process_argv(cmd.text)
    if preloaded and argv is not None and os.environ.get("CROBOT_DOCS_SUBPROCESS") != "1":
        return preload.run(argv, cwd, _environment(), timeout)
    args = [sys.executable, *argv[1:]] if cmd.kind == "python" else ["bash", "-c", f"set -eo pipefail; {cmd.text}"]
    return subprocess.run(args, cwd=cwd, env=_environment(), capture_output=True, text=True, timeout=timeout)


#: What bash would do to a command line beyond splitting it into words: such a line runs in bash.
_SHELL = re.compile(r"[|;&<>$`*?~(){}\[\]!]")


def in_process_argv(text: str) -> list[str] | None:
    """``text``'s words if :func:`preload.run` runs them (one of :data:`preload.PROGRAMS`) and bash
    would pass them as they are (quotes and a trailing comment are fine), else ``None``."""
    import shlex

    try:
        words = shlex.split(text, comments=True)
    except ValueError:
        return None
    if not preload.runnable(words) or _SHELL.search(re.sub(r"\s+#.*$", "", text)):
        return None
    return words


def capped(c: Command, cap: int) -> Command:
    """``c`` with its training budget cut to ``cap`` steps (``2 cap`` for a resume)."""
    limit = 2 * cap if "--resume" in c.text else cap
    text = re.sub(r"--timesteps (\d+)", lambda m: f"--timesteps {min(int(m.group(1)), limit)}", c.text)
    text = re.sub(r"--eval-freq (\d+)", lambda m: f"--eval-freq {min(int(m.group(1)), cap // 4)}", text)  # curves need points
    if text.startswith("python -m rl_zoo3.train") and " -n " not in text:
        text += f" -n {limit}"
    return Command(c.page, c.line, c.kind, text)


def _run_setup(commands: list[Command]) -> int:
    """The install one-liners, each in a fresh clone of the repository's committed state."""
    failed = 0
    for c in commands:
        with tempfile.TemporaryDirectory() as d:
            subprocess.run(["git", "clone", "-q", str(ROOT), d], check=True)
            print(f"{c.id}: {c.text}", flush=True)
            res = subprocess.run(["bash", "-c", f"set -eo pipefail; {c.text}"], cwd=d, capture_output=True, text=True,
                                 env={k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"})  # fmt: skip
            print(f"  exit {res.returncode}\n" + res.stdout[-1500:] + res.stderr[-1500:], flush=True)
            failed += res.returncode != 0
    return failed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", choices=("fast", "slow", "setup"), help="run the commands of this class")
    p.add_argument("--page", action="append", help="only these pages (repeatable)")
    p.add_argument("--timesteps-cap", type=int, default=None,
                   help="train at most this many steps per training command (twice as many for --resume), "
                   "to check that the training lines run without their full budget")
    args = p.parse_args()
    commands, files = extract(tuple(args.page) if args.page else PAGES)
    commands = unique(commands)
    if not args.run:
        for c in commands:
            print(f"{c.speed:5s} {c.id:32s} {c.text.splitlines()[0][:90]}" + (f"   [{c.why}]" if c.why else ""))
        return 0
    chosen = [c for c in commands if c.speed == args.run]
    if args.run == "setup":
        return 1 if _run_setup(chosen) else 0
    failed = 0
    with tempfile.TemporaryDirectory() as d:
        for c in commands:  # every fast command of a page runs before its slow ones need their outputs
            if c.speed not in ("fast", args.run):
                continue
            cwd = scratch(c.page, files, Path(d) / Path(c.page).stem)
            if args.timesteps_cap and c.kind == "shell":
                c = capped(c, args.timesteps_cap)
            print(f"{c.speed} {c.id}: {c.text.splitlines()[0][:100]}", flush=True)
            res = run(c, cwd, timeout=3600)
            if res.returncode != 0:
                failed += 1
                print(f"  FAILED (exit {res.returncode}):\n{res.stderr[-2000:]}", flush=True)
    print(f"{failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
