"""``crobot-eval``: score controllers and policies on scenarios and seeds, one path for all."""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

from gymnasium.error import DependencyNotInstalled

from crobot_gym.episodes import episode_name, expand_names, get_scenario
from crobot_gym.evaluation import (
    BACKENDS,
    ENGINES,
    MAX_SEEDS,
    EpisodeRecord,
    default_policies,
    describe_policy,
    evaluate,
    format_table,
    get_policy_factory,
    leaderboard,
    list_policies,
    load_policy_path,
    make_env,
    missing_requirements,
    off_task_message,
    off_task_pairs,
    summarize,
    unique_scenarios,
)  # fmt: skip
from crobot_gym.evaluation.jobs import BACKEND_DESCRIPTIONS
from crobot_gym.evaluation.registry import trained_words
from crobot_gym.metrics import METRICS
from crobot_gym.model import is_interrupt
from crobot_gym.model._jit import start as start_numba
from crobot_gym.scenarios import list_families, list_scenarios

#: The CLI table's columns: the few a reader needs first (the README's paper table has the same);
#: every metric, with its interval, is in leaderboard.md, and every episode in metrics.csv.
TABLE_METRICS = ["cost", "tracking_rms_deg", "force_rms", "force_max", "torque_rms", "chattering"]


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help in plain text, with an option's default printed once: appended only when the help
    does not already state it and there is a default to state."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default is None or action.default is False or action.default == argparse.SUPPRESS:
            return text
        return f"{text} (default: {action.default})"


def _task_names() -> list[str]:
    """Every task's name, the paper's circle labelled."""
    from crobot_gym.tasks import CIRCLE, get_task, list_tasks

    return [f"{n} (the paper's, {get_task(n).env_id})" if n == CIRCLE else n for n in list_tasks()]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crobot-eval",
        description="Run controllers x scenarios x seeds x backends on ConstrainedArm-v1, print a\n"
        "table of the metrics (mean ± 95% confidence interval over seeds) and write metrics.json,\n"
        "metrics.csv, leaderboard.md and figures. With no options: every baseline and shipped\n"
        "policy on the paper scenario, written to a new folder results/paper-<date>-<time>.",
        formatter_class=HelpFormatter,
        epilog="examples:\n"
        "  crobot-eval                                   every baseline and shipped policy, paper scenario\n"
        "  crobot-eval --list                            what can be evaluated, each with its description\n"
        "  crobot-eval -s test --seeds 10                the held-out test family, 10 seeds per member\n"
        "  crobot-eval -t wall -t offset_circle          every baseline on the other tasks' paper scenario\n"
        "  crobot-eval -c adaptive_vsc -b analytic -b mujoco   one controller on two backends\n"
        "  crobot-eval --policy runs/my_run -s test      a policy trained with crobot-train",
    )
    p.add_argument("--controller", "-c", action="append", metavar="NAME",
                   help="controller or policy to evaluate (repeatable); default: every registered "
                   "baseline and shipped policy. See --list.")
    p.add_argument("--policy", "-p", action="append", metavar="PATH",
                   help="a trained policy folder (made by crobot-train), actor .safetensors or model zip, evaluated exactly like a "
                   "controller (repeatable); shipped ones are also registered names for --controller")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow --policy to load an SB3 model zip: it holds Python pickles, which run code when "
                   "loaded, so only for files you made or trust (crobot-train's best_actor.safetensors, weights "
                   "only, needs no such flag)")
    p.add_argument("--scenario", "-s", action="append", metavar="NAME",
                   help="scenario, family (all, train, test) or YAML scenario file (repeatable); "
                   "default: paper. See --list.")
    p.add_argument("--task", "-t", action="append", metavar="NAME",
                   help="task (repeatable): the arm, surface and references the scenarios run on: "
                   f"{', '.join(_task_names())}; default: circle. --task wall -s test is the same as -s wall:test. "
                   "See --list.")
    p.add_argument("--off-task", action="store_true",
                   help="evaluate trained policies on tasks they were not trained for (refused without it: a "
                   "policy's residual.yml records its task); their rows are labelled (off task) in every table")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds per pair: seeds START..START+N-1")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (START)")
    p.add_argument("--backend", "-b", action="append", choices=list(BACKENDS),
                   help="simulation backend (repeatable, for a side-by-side table): analytic (exact "
                   "model), mujoco (MuJoCo, bilateral equality), mujoco_contact (MuJoCo, drum contact); "
                   "default: analytic")
    p.add_argument("--duration", type=float, default=None, help="override the episode length [s]")
    p.add_argument("--engine", choices=ENGINES, default="batched",
                   help="how episodes run: batched (every controller x scenario member x seed in one batched "
                   "env on the analytic backend, each controller on its own arms; MuJoCo one episode at a "
                   "time), serial (one episode at a time on the single env, in --workers processes), ray "
                   "(the batched jobs on a Ray cluster, see --ray)")
    p.add_argument("--workers", "-j", type=int, default=1, help="local processes to run jobs in")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run episodes on a Ray cluster at ADDRESS ('auto', 'ray://host:port', or "
                   "'local' to start one here with --workers CPUs); needs the ray extra")
    p.add_argument("--out", default=None,
                   help="output folder; default: a new results/<first scenario>-<date>-<time> folder, so no run "
                   "overwrites another. A folder that already holds results is refused unless --force is given")
    p.add_argument("--force", action="store_true", help="write into an --out folder that already holds results, replacing them")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--check", metavar="NAME",
                   help="check that a controller keeps the Policy protocol (builds, shapes, reset, batch path, speed) on the "
                   "first --scenario and --task, and exit: a registered name, FILE.py:NAME or MODULE:NAME "
                   "(docs/your-controller.md)")
    p.add_argument("--list", action="store_true",
                   help="list the controllers and policies, scenarios, families, tasks, backends and engines, each with its description, and exit")
    return p


SAFE_NAME_LENGTH = 80  #: longest file-name part made from a name (file names stop at 255 bytes)


def safe_name(name) -> str:
    """A file-name part from a scenario or controller name: no separators, no ``..``, nothing
    outside ``[A-Za-z0-9_.-]``, so a path built from it stays in its folder; a name longer than
    :data:`SAFE_NAME_LENGTH` is cut and ends with 8 hex digits of its hash, so that two long
    names stay two files."""
    text = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._") or "unnamed"
    if len(text) > SAFE_NAME_LENGTH:
        import hashlib

        text = f"{text[:SAFE_NAME_LENGTH - 9]}-{hashlib.sha256(str(name).encode()).hexdigest()[:8]}"
    return text


def _strict(value):
    """JSON's ``null`` for undefined (non-finite) numbers: ``metrics.json`` stays strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename, so
    an interrupted write never leaves a half-written file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; the results read like the other files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write(out: Path, records: list[EpisodeRecord]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: _strict(v) for k, v in r.items()} for r in records]
    _atomic_write(out / "metrics.json", json.dumps(clean, indent=1, allow_nan=False))
    if clean:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(clean[0]))
        w.writeheader()
        w.writerows(clean)
        _atomic_write(out / "metrics.csv", buf.getvalue())


RESULT_FILES = ("metrics.json", "metrics.csv", "leaderboard.md", "run.json", "trajectories.json", "report.html")


def default_out(scenario: str, root: str | Path = "results", now: float | None = None) -> Path:
    """A results folder that no earlier run uses: ``<root>/<scenario>-<YYYYmmdd-HHMMSS>``, with
    ``-2``, ``-3``... appended when that name is taken (two runs in the same second)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    base = Path(root) / f"{safe_name(scenario)}-{stamp}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def _check_out(out: Path, force: bool = False) -> str | None:
    """Why ``out`` cannot take the results, or None: checked before any episode runs."""
    used = [f for f in RESULT_FILES if (out / f).exists()]
    if used and not force:
        return (f"--out {out} already holds results ({', '.join(used)}); pass --force to replace them, "
                "or leave out --out for a new folder.")  # fmt: skip
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".crobot-eval-check"):
            pass
    except OSError as exc:
        return f"cannot write the results to --out {out} ({exc.strerror or exc}); choose a folder you can write to."
    return None


def _lock_out(out: Path):
    """Take ``out``'s lock (``.crobot-eval.lock``, held until this process ends), so that two
    runs never write into one folder; an open file, or why it cannot be had."""
    import fcntl

    try:
        out.mkdir(parents=True, exist_ok=True)
        f = open(out / ".crobot-eval.lock", "a+")  # noqa: SIM115 - held open for the run
    except OSError as exc:
        return f"cannot write the results to --out {out} ({exc.strerror or exc}); choose a folder you can write to."
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return f"another crobot-eval is writing to --out {out}; wait for it to end, or choose another --out."
    return f


LIST_WIDTH = 100  #: the width ``--list`` wraps to
NAME_COLUMN = 29  #: where descriptions start


def _entry(name: str, text: str, width: int = LIST_WIDTH) -> str:
    """``  name  description`` wrapped to ``width`` columns under the description column, in
    full (never cut); a name too long for its column gets a line of its own."""
    import textwrap

    text = " ".join(str(text).replace("``", "").split()) or "(no description)"
    indent = " " * NAME_COLUMN
    head = f"  {name}"
    if len(head) < NAME_COLUMN - 1:
        return textwrap.fill(text, width, initial_indent=head.ljust(NAME_COLUMN), subsequent_indent=indent)
    return head + "\n" + textwrap.fill(text, width, initial_indent=indent, subsequent_indent=indent)


def print_list(file=None) -> None:
    """``crobot-eval --list``: every name the options take, with one line on each."""
    file = file or sys.stdout
    print("controllers and policies (--controller NAME):", file=file)
    for name in list_policies():
        try:
            factory = get_policy_factory(name)
            line, missing = describe_policy(name), missing_requirements(factory)
        except Exception as exc:  # noqa: BLE001 - a plugin that does not load is listed, not fatal
            line, missing = f"does not load: {type(exc).__name__}: {exc}", {}
        if missing:
            line += f" [not installed: needs {', '.join(missing)}; {'; '.join(dict.fromkeys(missing.values()))}]"
        print(_entry(name, line), file=file)
    print("\nscenarios (--scenario NAME, or a YAML file; docs/scenarios.md):", file=file)
    for name in list_scenarios():
        print(_entry(name, get_scenario(name).description), file=file)
    print("\nfamilies (--scenario NAME runs every member):", file=file)
    for fam, members in list_families().items():
        print(_entry(fam, ", ".join(members)), file=file)
    from crobot_gym.tasks import get_task, list_tasks

    print("\ntasks (--task NAME, or a scenario name NAME:SCENARIO; docs/tasks.md):", file=file)
    for name in list_tasks():
        t = get_task(name)
        print(_entry(name, f"{t.env_id}: {t.description}"), file=file)
    print("\nbackends (--backend NAME):", file=file)
    for name in BACKENDS:
        print(_entry(name, BACKEND_DESCRIPTIONS.get(name, "")), file=file)
    print("\nengines (--engine NAME): " + ", ".join(ENGINES) + " (see --help)", file=file)


def provenance_line(name: str, factory) -> str:
    """Where a policy read from a file came from, in one line: ``NAME: KIND, FILE, STEPS steps,
    trained on WHAT`` (its factory's ``provenance``)."""
    p = factory.provenance
    steps = "" if p.get("steps") is None else f", {p['steps']} steps"
    return f"{name}: {p['kind']}, {p['file']}{steps}, trained on {p['trained_on']}"


def _check_builds(policies: dict, contexts: dict, skipped: set) -> None:
    """Build every policy once for each arm it will drive (``contexts``: scenario name to its
    control context; ``skipped``: the (policy, scenario) pairs that will not run), so that a
    policy that cannot drive a scenario's arm is refused before any episode, with the reason."""
    for name, factory in policies.items():
        shapes = set()
        for sc_name, ctx in contexts.items():
            shape = (ctx.nominal.n, ctx.nominal.m)
            if (name, sc_name) in skipped or shape in shapes:
                continue
            shapes.add(shape)
            try:
                factory(ctx)
            except Exception as exc:  # noqa: BLE001 - a policy's own code (a user's file) may raise anything
                what = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
                raise ValueError(f"{name} cannot run on {sc_name}: {what}") from None


def _check(args) -> int:
    """``--check NAME``: 0 when every check passes, 1 when one fails, 2 for a bad scenario."""
    from crobot_gym.evaluation.check import check_policy, format_checks

    try:
        scenarios = _resolve_scenarios((args.scenario or ["paper"])[:1], (args.task or ["circle"])[:1])
    except (ValueError, OSError) as exc:
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    sc = scenarios[0]
    results = check_policy(args.check, sc)
    print(format_checks(args.check, sc if isinstance(sc, str) else sc.name, results))
    return 0 if all(r.ok for r in results) and results[-1].name == "speed" else 1


@contextlib.contextmanager
def _signals_interrupt():
    """Ctrl-C and SIGTERM raise ``KeyboardInterrupt`` inside the block (:func:`_interrupt_once`).
    The handlers before it are put back when it ends, unless a signal came: then every later one
    stays ignored until the process ends, so that saving what was done is never cut short."""
    previous = {s: signal.signal(s, _interrupt_once) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        if all(signal.getsignal(s) is _interrupt_once for s in previous):
            for s, h in previous.items():
                signal.signal(s, h)


def _interrupt_once(signum, frame):
    """Ctrl-C or SIGTERM during a run: every later one is ignored (so that saving what finished
    is never itself interrupted), and the run stops with ``KeyboardInterrupt``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def _resolve_scenarios(values: list[str], tasks: list[str] | None = None) -> list:
    """Scenario names (families expanded) and scenarios loaded from files, on each task."""
    from crobot_gym.episodes import on_task
    from crobot_gym.scenario_io import load_scenario
    from crobot_gym.tasks import CIRCLE, get_task

    out: list = []
    for task in tasks or [CIRCLE]:
        get_task(task)
        for v in values:
            if v.endswith((".yaml", ".yml")) or os.sep in v:
                out.append(on_task(load_scenario(v), task))  # on the circle: the file's scenario as it is
            else:
                out += [n for n in expand_names([episode_name(task, v)]) if n not in out]
    return out


def main(argv: list[str] | None = None) -> int:
    """``crobot-eval``: the exit status (0 done, 1 a failed check, 2 refused, 130 interrupted)."""
    try:
        return _main(argv)
    except (KeyboardInterrupt, SystemError) as exc:  # before the run's own handler (imports, checks): nothing was written
        if not is_interrupt(exc):
            raise
        print("\ncrobot-eval: interrupted before any episode ran; nothing written", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        print_list()
        return 0
    if args.check:
        return _check(args)
    controllers = args.controller or ([] if args.policy else _default_rows(args.task))
    problem = _bad_numbers(args)
    if problem:
        print(f"crobot-eval: {problem}", file=sys.stderr)
        return 2
    env_kwargs = {} if args.duration is None else {"duration": args.duration}
    try:
        policies = _policies(controllers, args.policy or [], args.trust_pickle)
        scenarios, away = _prepare(args, policies, env_kwargs)
    except (ValueError, OSError, DependencyNotInstalled) as exc:
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    names = [s if isinstance(s, str) else s.name for s in scenarios]
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    backends = args.backend or ["analytic"]
    start_numba()  # its start-up before the run takes the signals (crobot_gym.model._jit.start)
    out = _out_dir(args, names)
    lock = _lock_out(out)
    problem = lock if isinstance(lock, str) else _check_out(out, args.force)
    if problem:
        print(f"crobot-eval: {problem}", file=sys.stderr)
        return 2
    if args.force:  # no figure or table of the replaced run stays beside the new ones
        for old in [*(out / f for f in RESULT_FILES), *out.glob("*_fig[0-9]_*.png"), out / "summary.png"]:
            old.unlink(missing_ok=True)
    if away and not args.off_task:  # the default rows: each trained policy on its own tasks only
        for name in dict.fromkeys(p for p, *_ in away):
            print(f"crobot-eval: {name} runs on its own task only (trained on {trained_words(policies[name])}); "
                  "--off-task runs it on the others too", file=sys.stderr)  # fmt: skip
    total = (len(policies) * len(scenarios) - (0 if args.off_task else len(away))) * args.seeds * len(backends)
    t0 = time.perf_counter()
    with _signals_interrupt():  # the run and the writing of its results: a signal in either saves the episodes
        result = _run(args, policies, scenarios, seeds, backends, env_kwargs, out, total)
        try:
            if isinstance(result, int):
                return result
            elapsed = time.perf_counter() - t0
            written = _write_results(args, argv, out, result, policies, names, seeds, backends)
        except (KeyboardInterrupt, SystemError) as exc:
            if not is_interrupt(exc):
                raise
            _write(out, result.records)  # again, whole: the signal may have cut it short (later ones are ignored)
            print(f"\ninterrupted while writing the results: all {len(result.records)} episodes saved to "
                  f"{out}/metrics.json (the leaderboard, page or figures may be missing; crobot-report {out} "
                  "writes the page from it)", file=sys.stderr)  # fmt: skip
            return 130
    files = [p.name for p in written]
    shown = files if len(files) <= 8 else [*files[:3], f"... {len(files) - 3} more"]
    print(f"\n{total} episodes in {elapsed:.1f} s; wrote to {out}/: " + ", ".join(shown))
    return 0


def _default_rows(tasks: list[str] | None) -> list[str]:
    """The rows run when none are named (:func:`default_policies`), saying once per reason which
    were left out ("the shipped policies need safetensors (...)")."""
    skipped: dict[str, str] = {}
    rows = default_policies(skipped, tasks)
    by_reason: dict[str, list[str]] = {}
    for name, why in skipped.items():
        by_reason.setdefault(why, []).append(name)
    for why, names_ in by_reason.items():
        print(f"crobot-eval: left out {', '.join(names_)} (each {why})", file=sys.stderr)
    return rows


def _bad_numbers(args) -> str | None:
    """What is wrong with ``--seeds``, ``--workers``, ``--seed-start`` or ``--duration``, if anything."""
    if args.seeds < 1 or args.workers < 1:
        return "--seeds and --workers must be at least 1"
    if args.seeds > MAX_SEEDS:
        return (f"--seeds {args.seeds} is more than one run takes ({MAX_SEEDS:.0e}: every episode's record is held in "
                "memory); split the seeds over runs with --seed-start")  # fmt: skip
    if args.seed_start < 0:
        return f"--seed-start must be >= 0 (seeds are non-negative integers), got {args.seed_start}"
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        return f"--duration must be a positive number of seconds, got {args.duration}"
    return None


def _policies(controllers: list[str], paths: list[str], trust_pickle: bool) -> dict:
    """The rows: named policies (each refused if a package it needs is missing), then those read
    from files (two files named alike get two rows, ``NAME`` and ``NAME#2``, never one)."""
    policies = {name: get_policy_factory(name) for name in controllers}
    for name, factory in policies.items():
        missing = missing_requirements(factory)
        if missing:
            raise DependencyNotInstalled(f"{name} needs {', '.join(missing)}, which is not installed: "
                                         + "; ".join(dict.fromkeys(missing.values())))  # fmt: skip
    for path in paths:
        name, factory = load_policy_path(path, trust_pickle=trust_pickle)
        base, k = name, 1
        while name in policies:
            k += 1
            name = f"{base}#{k}"
        policies[name] = factory
    return policies


def _prepare(args, policies: dict, env_kwargs: dict) -> tuple[list, list]:
    """``(scenarios, pairs off their task)``, with everything that can be refused before an episode
    runs refused here (``ValueError``): every scenario builds, every policy builds on each arm, a
    named policy off its task without ``--off-task``, an unreachable Ray address, a backend that
    cannot hold a scenario."""
    from crobot_gym.envs.task import make_task

    scenarios = unique_scenarios(_resolve_scenarios(args.scenario or ["paper"], args.task))
    contexts = {sc if isinstance(sc, str) else sc.name: make_task(sc, **env_kwargs).control_context for sc in scenarios}
    away = off_task_pairs(policies, scenarios)
    if away and bool(args.controller or args.policy) and not args.off_task:
        raise ValueError(off_task_message(away, policies))
    _check_builds(policies, contexts, set() if args.off_task else {(p, s) for p, s, *_ in away})
    if args.ray:
        from crobot_gym.evaluation.engines import check_ray_address

        check_ray_address(args.ray)
    for b in args.backend or []:
        if b != "analytic":
            for sc in scenarios:
                make_env(sc, b, **env_kwargs).close()
    return scenarios, away


def _out_dir(args, names: list[str]) -> Path:
    """``--out``, or ``results/<first scenario>-<time>`` (the task's prefix on a task other than the circle)."""
    if args.out:
        return Path(args.out)
    first = (args.scenario or ["paper"])[0]
    from_file = first.endswith((".yaml", ".yml")) or os.sep in first
    if args.task and args.task[0] != "circle" and not from_file:
        first = f"{args.task[0]}-{first}"
    return default_out(names[0] if from_file else first)


def _run(args, policies, scenarios, seeds, backends, env_kwargs, out: Path, total: int):
    """The evaluation with a progress bar: its result, or the exit status when it stopped (what
    finished is saved on Ctrl-C or SIGTERM, whatever number of signals follow; the caller's
    :func:`_signals_interrupt` makes them a ``KeyboardInterrupt``)."""
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)
    done: list[dict] = []

    def on_record(rec):
        done.append(rec)
        if bar is not None:
            bar.set_postfix_str(f"{rec['controller']}/{rec['scenario']}/{rec['backend']}/seed {rec['seed']}")
            bar.update(1)

    try:
        return evaluate(policies, scenarios, seeds, backend=backends, env_kwargs=env_kwargs,
                        keep_rollouts=False if args.no_figures else "first_seed", on_record=on_record,
                        engine=args.engine, workers=args.workers, ray_address=args.ray,
                        off_task=True if args.off_task else "skip")  # fmt: skip
    except (DependencyNotInstalled, ConnectionError) as exc:  # --ray without Ray or cluster, MuJoCo without mujoco
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    except (ValueError, MemoryError) as exc:  # found only while running (a reference that cannot be drawn)
        if bar is not None:
            bar.close()
        what = str(exc) or "out of memory: evaluate fewer seeds or scenarios at once"
        print(f"\ncrobot-eval: stopped after {len(done)} of {total} episodes, nothing written: {what}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemError) as exc:  # (numba's SystemError when the signal came during a kernel call)
        if not is_interrupt(exc):
            raise
        if bar is not None:
            bar.close()
        _write(out, done)  # the signals are ignored now (_interrupt_once): a late one cannot cut the save short
        print(f"\ninterrupted: {len(done)} of {total} episodes saved to {out}/metrics.json", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()


def _write_results(args, argv, out: Path, result, policies: dict, names: list[str], seeds, backends: list[str]) -> list[Path]:
    """Records, leaderboard, report and figures of a finished run, the table printed; the files written."""
    _write(out, result.records)
    controllers = list(policies)
    rows = summarize(result.records, [*METRICS, "compute_us_per_step"])
    sources = [provenance_line(name, policies[name]) for name in controllers if getattr(policies[name], "provenance", None)]
    (out / "leaderboard.md").write_text(leaderboard(rows) + f"\nMeasured with: crobot-eval {' '.join(argv if argv is not None else sys.argv[1:])}\n"
                                        + "".join(f"\n- {line}" for line in sources) + ("\n" if sources else ""))  # fmt: skip
    print(format_table(rows, TABLE_METRICS, backend=len(backends) > 1))
    for line in sources:
        print(f"policy {line}")
    if args.seeds > 1:
        print("(mean ± 95% confidence interval over seeds)")
    for row in rows:
        if row["off_task"]:
            print(f"note: {row['controller']} on {row['scenario']} ran off its task "
                  f"(trained on {trained_words(policies[row['controller']])})")
        if row["terminated"]:
            print(f"note: {row['controller']} on {row['scenario']} ({row['backend']}): "
                  f"{row['terminated']} of {row['n']} episodes terminated early")  # fmt: skip
    from crobot_gym.report import REPORT, load_run, provenance, render, trajectories

    prov = provenance(argv if argv is not None else sys.argv[1:], seeds, backends, args.engine, args.workers, policies)
    _atomic_write(out / "run.json", json.dumps(prov, indent=1))
    tracks = trajectories(result.rollouts)
    if tracks:
        _atomic_write(out / "trajectories.json", json.dumps(tracks, allow_nan=False))
    # the page of the folder as crobot-report reads it (its metrics.json, run.json and trajectories.json)
    _atomic_write(out / REPORT, render([load_run(out)], f"crobot-gym results: {out.name}"))
    written = [out / "metrics.json", out / "metrics.csv", out / "leaderboard.md", out / REPORT]
    if not args.no_figures:
        from crobot_gym.plotting import paper_figures, summary_figure

        for b in backends:
            for scenario in names:
                rollouts = {c: result.rollouts[(c, scenario, seeds[0], b)] for c in controllers
                            if (c, scenario, seeds[0], b) in result.rollouts}  # fmt: skip
                prefix = safe_name(scenario if b == "analytic" else f"{scenario}_{b}")
                unit = next((r["force_unit"] for r in rows if r["scenario"] == scenario and r.get("force_unit")), None)
                written += paper_figures(rollouts, out, scenario=scenario, seed=seeds[0], backend=b, prefix=prefix,
                                         force_unit=unit)  # fmt: skip
        if len(names) > 1 or len(backends) > 1:
            label = f"{', '.join(args.scenario or ['paper'])}, {', '.join(backends)} backend"
            written.append(summary_figure(rows, ["tracking_rms_deg", "force_rms", "cost"], out / "summary.png", title=label))
    print(f"every metric with its interval: {out}/leaderboard.md; every episode: {out}/metrics.csv")
    return written


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
