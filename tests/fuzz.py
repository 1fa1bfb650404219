"""Fuzzing with Hypothesis, in seven categories: the env (its parameters and actions), scenario
files (fields, then YAML structure: nesting, aliases, sizes), policy folders (residual.yml fields
and actor files), crobot-eval's argument combinations, signals during a run, and two runs into
one folder. Every case must end in a clear ``ValueError`` or exit 2 (a message saying what is
wrong), an episode whose outputs are finite, or for signals exit 130 with what finished saved;
never a traceback, a hang or mixed results.

    python tests/fuzz.py --episodes 10000       # the long run; prints the counts, exits 1 on a failure

``tests/test_fuzz.py`` runs a fast subset of the same cases in the test suite.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crobot_gym  # noqa: F401
from crobot_gym.envs.constrained_arm import ConstrainedArmEnv
from crobot_gym.scenarios import list_scenarios

#: Outcome counts of the cases run in this process.
COUNTS = {"episodes": 0, "clear_errors": 0, "raw_exceptions": 0, "non_finite_outputs": 0}
#: The same per category: ``{category: {outcome: count}}`` (what ``main`` prints).
BY_CATEGORY: dict[str, dict[str, int]] = {}
FAILURES: list[str] = []
ROOT = Path(__file__).resolve().parents[1]


def _count(category: str, outcome: str) -> None:
    BY_CATEGORY.setdefault(category, {}).setdefault(outcome, 0)
    BY_CATEGORY[category][outcome] += 1

_wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.integers(-10, 10),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
)
_positive = st.one_of(st.floats(1e-3, 1e3), st.sampled_from([1e-12, 1e12, 1e30, 0.0, -1.0, math.nan, math.inf]))
_params = st.one_of(
    st.none(),
    st.builds(lambda l1, l2, m1, m2, g: dict(l1=l1, l2=l2, m1=m1, m2=m2, g=g), _positive, _positive, _positive, _positive,
              st.one_of(st.floats(0, 100), st.sampled_from([1e30, -9.8, math.nan]))),  # fmt: skip
    _wild,
)
def _mostly(valid, wild=_wild):
    """Valid values three times in four, so most cases run an episode."""
    return st.one_of(valid, valid, valid, wild)


_env_kwargs = st.fixed_dictionaries(
    {},
    optional={
        "scenario": _mostly(st.sampled_from(list_scenarios() + ["train", "test", "all"])),
        "params": _mostly(st.builds(lambda m2, g: dict(m2=m2, g=g), st.floats(0.01, 50), st.floats(0, 1e30)), _params),
        "nominal_params": _mostly(st.none(), _params),
        "duration": _mostly(st.floats(0.004, 0.1)),
        "control_period": _mostly(st.floats(5e-4, 0.004), st.one_of(st.sampled_from([np.float32(0.002), True]), _wild)),
        "torque_limit": _mostly(st.floats(1e-3, 1e6), _positive),  # past 1e6 N m: refused
        "n_substeps": _mostly(st.integers(1, 4)),
        "max_tracking_error": _mostly(st.floats(1e-4, 10.0), _positive),
        "max_joint_speed": _mostly(st.floats(1e-2, 1e3), _positive),
        "reward_weights": _mostly(st.builds(lambda a, b: dict(tracking=a, force=b), st.floats(0, 1e6), st.floats(0, 1e6))),
    },
)
_action = st.one_of(
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),
    st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e30, -1e30])), min_size=2, max_size=2),
    st.lists(st.floats(-10, 10), min_size=0, max_size=4),
    st.just([[1.0, 2.0]]),
    st.just("ab"),
)


def _record_failure(kind: str, case, exc: BaseException) -> None:
    COUNTS["raw_exceptions"] += 1
    _count(kind, "failure")
    FAILURES.append(f"{kind} {case!r}: {type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")


def run_env_case(kwargs: dict, actions: list, seed: int) -> None:
    """Build the env, reset, step the actions: a ValueError with a message, or finite outputs."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            env = ConstrainedArmEnv(**kwargs)
        except ValueError as exc:
            COUNTS["clear_errors"] += 1
            _count("env", "clear error")
            assert str(exc)
            return
        except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
            _record_failure("env", kwargs, exc)
            return
        COUNTS["episodes"] += 1
        _count("env", "episode")
        try:
            obs, _ = env.reset(seed=seed)
            outputs = [obs]
            for a in actions:
                try:
                    obs, reward, terminated, truncated, info = env.step(np.asarray(a) if not isinstance(a, str) else a)
                except ValueError:
                    COUNTS["clear_errors"] += 1
                    continue
                outputs += [obs, np.array([reward])]
                if terminated or truncated:
                    break
            if not all(np.all(np.isfinite(o)) for o in outputs):
                COUNTS["non_finite_outputs"] += 1
                FAILURES.append(f"non-finite output: {kwargs!r} {actions!r}")
        except Exception as exc:  # noqa: BLE001
            _record_failure("episode", (kwargs, actions), exc)


def run_yaml_case(changes: dict) -> None:
    """A valid scenario file with some fields replaced: loads, or a ValueError naming the file."""
    from crobot_gym.scenario_io import save_scenario
    from crobot_gym.scenarios import Scenario

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "sc.yaml"
        save_scenario(Scenario(name="fuzz", duration=0.02), path)
        data = yaml.safe_load(path.read_text())
        data.update(changes)
        path.write_text(yaml.safe_dump(data))
        _load_and_run(path, "yaml", changes)


def _load_and_run(path: Path, category: str, case) -> None:
    from crobot_gym.scenario_io import ScenarioFileError, load_scenario

    try:
        sc = load_scenario(path)
    except (ScenarioFileError, ValueError) as exc:
        if not str(exc) or len(str(exc)) > 2000:  # a message must say what is wrong, not repeat the bad value
            _record_failure(category, case, RuntimeError(f"a message of {len(str(exc))} characters: {str(exc)[:200]}"))
            return
        COUNTS["clear_errors"] += 1
        _count(category, "clear error")
        return
    except Exception as exc:  # noqa: BLE001
        _record_failure(category, case, exc)
        return
    _count(category, "loaded")
    run_env_case({"scenario": sc}, [[0.0, 0.0]] * 3, 0)


def _yaml_text(tree) -> str:
    """A YAML document from a generated tree: ``("alias", k, node)`` repeats ``node`` k times by
    one anchor (an alias chain), everything else is written plainly."""
    anchors = []

    def emit(x, indent=""):
        if isinstance(x, tuple) and x and x[0] == "alias":
            name = f"a{len(anchors)}"
            anchors.append(name)
            first = emit(x[2])
            return f"[&{name} {first}" + f", *{name}" * (x[1] - 1) + "]"
        if isinstance(x, list):
            return "[" + ", ".join(emit(v) for v in x) + "]"
        if isinstance(x, dict):
            return "{" + ", ".join(f"{json.dumps(str(k))}: {emit(v)}" for k, v in x.items()) + "}"
        return json.dumps(x) if not isinstance(x, float) or math.isfinite(x) else ".nan"

    return emit(tree)


def run_yaml_structure_case(field: str, tree, depth: int, size: int) -> None:
    """A scenario file whose ``field`` holds a generated YAML structure (nesting ``depth`` deep,
    alias chains, ``size`` list items): a clear error naming the file or a loaded scenario, never a
    RecursionError, a huge message or a traceback."""
    text = _yaml_text(tree)
    text = "[" * depth + text + "]" * depth
    if size:
        text = "[" + ", ".join(["0"] * size) + f", {text}]"
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "sc.yaml"
        path.write_text(f"name: fuzz\nduration: 0.02\n{field}: {text}\n")
        _load_and_run(path, "yaml structure", (field, depth, size, text[:80]))


def run_policy_case(changes: dict, actor_bytes: str) -> None:
    """A copy of a shipped policy folder with residual.yml fields replaced and its actor file
    kept, truncated, emptied or replaced: crobot-eval scores it (exit 0) or refuses it (exit 2)."""
    with tempfile.TemporaryDirectory() as d:
        pol = Path(d) / "pol"
        shutil.copytree(ROOT / "agents" / "shipped" / "residual_adaptive_vsc", pol)
        data = yaml.safe_load((pol / "residual.yml").read_text())
        data.update(changes)
        (pol / "residual.yml").write_text(yaml.safe_dump(data))
        actor = pol / "actor.safetensors"
        raw = actor.read_bytes()
        actor.write_bytes({"keep": raw, "truncated": raw[: len(raw) // 2], "empty": b"", "text": b"not weights"}[actor_bytes])
        run_cli_case(["--policy", str(pol), "--duration", "0.02"], category="policy folder")


def run_cli_case(args: list[str], category: str = "cli") -> None:
    """crobot-eval with fuzzed arguments: exit 0 or 2 (with a message), never a traceback."""
    from crobot_gym.cli import main

    with tempfile.TemporaryDirectory() as d, warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.redirect_stdout(io.StringIO()):  # fmt: skip
        warnings.simplefilter("ignore")
        try:
            code = main([*args, "--no-progress", "--no-figures", "--out", d])
        except SystemExit as exc:  # argparse's own usage errors exit 2
            code = exc.code
        except Exception as exc:  # noqa: BLE001
            _record_failure(category, args, exc)
            return
        if code not in (0, 2):
            _record_failure(category, args, RuntimeError(f"exit status {code}"))
        elif code == 2:
            COUNTS["clear_errors"] += 1
            _count(category, "exit 2")
        else:
            _count(category, "exit 0")


def _eval_process(args: list[str], out: Path) -> subprocess.Popen:
    """``crobot-eval`` (the console script users run) in a session of its own."""
    cmd = [str(Path(sys.executable).with_name("crobot-eval")), *args, "--no-progress", "--no-figures", "--out", str(out)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _finish(proc: subprocess.Popen, timeout: float = 60.0):
    """``(exit status, stderr)``, or None after killing a process that did not end (a hang)."""
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return None
    return proc.returncode, err


def run_signal_case(engine: list[str], sig: str, delays: list[float]) -> None:
    """Signals (Ctrl-C to the process group, or SIGTERM to crobot-eval) ``delays`` seconds apart,
    counted from when crobot-eval runs (its --out appears; a signal while Python is still importing
    is Python's own KeyboardInterrupt): exit 130 with a strict metrics.json of what finished (or
    0 if the run ended first), in seconds, with no traceback."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        proc = _eval_process(["-s", "test", "--seeds", "3", "-c", "fixed_vsc", "-c", "pd_gravity", *engine], out)
        deadline = time.time() + 60
        while time.time() < deadline and not out.exists() and proc.poll() is None:
            time.sleep(0.05)
        for delay in delays:
            time.sleep(delay)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT) if sig == "SIGINT" else proc.send_signal(signal.SIGTERM)
        done = _finish(proc, timeout=30)
        case = (engine, sig, delays)
        if done is None:
            _record_failure("signals", case, RuntimeError("no exit within 30 s of the signals"))
            return
        code, err = done
        if "Traceback" in err or code not in (0, 130):
            _record_failure("signals", case, RuntimeError(f"exit {code}: {err.strip()[-300:]}"))
            return
        if (out / "metrics.json").exists():
            json.loads((out / "metrics.json").read_text(), parse_constant=lambda c: 1 / 0)
        elif code == 130 and "before any episode ran" not in err:
            _record_failure("signals", case, RuntimeError("interrupted without metrics.json"))
            return
        _count("signals", f"exit {code}")


def run_concurrent_case(stagger: float) -> None:
    """Two crobot-eval runs into one --out, ``stagger`` seconds apart: one writes every file,
    the other is refused (exit 2), never both; the folder's records and leaderboard agree."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        args = ["-s", "test", "--seeds", "2", "-c", "fixed_vsc"]
        first = _eval_process([*args, "--seed-start", "0"], out)
        time.sleep(stagger)
        second = _eval_process([*args, "--seed-start", "5"], out)
        results = [_finish(first), _finish(second)]
        if None in results or any("Traceback" in err for _, err in results):
            _record_failure("concurrent runs", stagger, RuntimeError(f"hang or traceback: {results}"))
            return
        codes = sorted(c for c, _ in results)
        records = json.loads((out / "metrics.json").read_text())
        seeds = {r["seed"] for r in records}
        board = (out / "leaderboard.md").read_text()
        start = "--seed-start 0" if seeds == {0, 1} else "--seed-start 5"
        if codes != [0, 2] or seeds not in ({0, 1}, {5, 6}) or start not in board:
            _record_failure("concurrent runs", stagger, RuntimeError(f"exits {codes}, seeds {seeds}, mixed files?"))
            return
        _count("concurrent runs", "one ran, one refused")


_yaml_changes = st.dictionaries(
    st.sampled_from(["name", "initial_q1", "initial_qd1", "duration", "control_period", "torque_limit", "surface",
                     "plant", "perturbations", "reference", "episode_seeds", "description", "unknown_key"]),  # fmt: skip
    st.one_of(_wild, st.dictionaries(st.sampled_from(["radius", "l1", "m1", "type", "mass"]), _wild, max_size=2),
              st.lists(st.dictionaries(st.sampled_from(["type", "mass", "std"]), _wild, max_size=2), max_size=2)),  # fmt: skip
    max_size=3,
)
_cli_args = st.lists(
    st.one_of(
        st.tuples(st.just("--duration"), st.sampled_from(["0", "-1", "nan", "inf", "abc", "0.02", "1e-9", "1e30"])),
        st.tuples(st.just("--seed-start"), st.sampled_from(["-5", "0", "3", "x", "1e3"])),
        st.tuples(st.just("--seeds"), st.sampled_from(["0", "1", "-2", "y"])),
        st.tuples(st.just("-c"), st.sampled_from(["fixed_vsc", "nope", ""])),
        st.tuples(st.just("--scenario"), st.sampled_from(["paper", "nope", "missing.yaml", "../x.yml"])),
        st.tuples(st.just("--engine"), st.sampled_from(["serial", "batched", "warp"])),
        st.tuples(st.just("--backend"), st.sampled_from(["analytic", "mujoco", "mujoco_contact", "bullet"])),
        st.tuples(st.just("--task"), st.sampled_from(["circle", "wall", "wall3", "offset", "moon"])),
        st.tuples(st.just("--workers"), st.sampled_from(["0", "1", "2", "-1", "many"])),
        st.tuples(st.just("--seeds"), st.sampled_from(["2000000000", "1000001"])),
        st.tuples(st.just("--ray"), st.sampled_from(["nosuchhost.invalid:1", "host:x", "ray://"])),
        st.tuples(st.just("-c"), st.sampled_from(["residual_adaptive_vsc", "residual_wall_adaptive_vsc", "x.py:Nope", "os:path"])),
        st.tuples(st.just("--policy"), st.sampled_from(["agents/shipped/residual_adaptive_vsc", "/nonexistent", "README.md"])),
        st.tuples(st.just("--off-task"),),
        st.tuples(st.just("--scenario"), st.sampled_from(["test", "wall:paper", "wall3:test_hard", "train:nope"])),
    ),
    max_size=4,
).map(lambda pairs: [x for p in pairs for x in p] + (["--duration", "0.02"] if not any(p[0] == "--duration" for p in pairs) else []))


_leaf = st.one_of(st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4), st.booleans(), st.none())
_tree = st.recursive(
    _leaf,
    lambda kids: st.one_of(st.lists(kids, max_size=3), st.dictionaries(st.text(max_size=4), kids, max_size=3),
                           st.tuples(st.just("alias"), st.integers(2, 12), kids)),  # fmt: skip
    max_leaves=20,
)
_structure = st.tuples(
    st.sampled_from(["reference", "perturbations", "plant", "surface", "name", "episode_seeds"]),
    _tree,
    st.one_of(st.just(0), st.just(0), st.sampled_from([49, 60, 3000])),  # nesting around it
    st.one_of(st.just(0), st.just(0), st.sampled_from([10, 200_000])),  # list items beside it
)
_policy_changes = st.dictionaries(
    st.sampled_from(["base", "scale", "feature_scales", "filter_time", "gate", "task", "family", "algo", "actor"]),
    st.one_of(_wild, st.sampled_from(["nope", "adaptive_vsc", "wall", "observer", [1, 2], {"kind": "x"}, -1, 1e308])),
    max_size=2,
)
_signal_cases = st.tuples(
    st.sampled_from([[], ["--engine", "serial"], ["--engine", "serial", "--workers", "2"], ["--workers", "2"]]),
    st.sampled_from(["SIGINT", "SIGTERM"]),
    st.lists(st.sampled_from([0.01, 0.1, 0.3, 1.0, 2.5]), min_size=1, max_size=4),
)


def make_tests(max_examples: int, derandomize: bool = False, process_examples: int | None = None,
               few_examples: int | None = None):
    """The fuzz tests: env, scenario-file fields, YAML structure (``max_examples`` cases each; env
    cases count as episodes), policy folders and CLI arguments (``few_examples``, default a
    twentieth), signals and concurrent runs (``process_examples``, default a hundredth: each
    starts processes).
    ``derandomize``: the same cases every run (the test suite's subset), else new ones each run."""
    common = settings(max_examples=max_examples, deadline=None, suppress_health_check=list(HealthCheck), database=None,
                      derandomize=derandomize)
    few = settings(max_examples=few_examples or max(1, max_examples // 20), deadline=None, suppress_health_check=list(HealthCheck),
                   database=None, derandomize=derandomize)  # fmt: skip
    procs = settings(max_examples=process_examples or max(1, max_examples // 100), deadline=None,
                     suppress_health_check=list(HealthCheck), database=None, derandomize=derandomize)  # fmt: skip

    @common
    @given(_env_kwargs, st.lists(_action, min_size=1, max_size=6), st.integers(0, 2**31))
    def fuzz_env(kwargs, actions, seed):
        run_env_case(kwargs, actions, seed)

    @common
    @given(_yaml_changes)
    def fuzz_yaml(changes):
        run_yaml_case(changes)

    @common
    @given(_structure)
    def fuzz_yaml_structure(case):
        run_yaml_structure_case(*case)

    @few
    @given(_policy_changes, st.sampled_from(["keep", "keep", "truncated", "empty", "text"]))
    def fuzz_policy(changes, actor_bytes):
        run_policy_case(changes, actor_bytes)

    @few
    @given(_cli_args)
    def fuzz_cli(args):
        run_cli_case(args)

    @procs
    @given(_signal_cases)
    def fuzz_signals(case):
        run_signal_case(*case)

    @procs
    @given(st.sampled_from([0.0, 0.2, 1.0]))
    def fuzz_concurrent(stagger):
        run_concurrent_case(stagger)

    return {"env": fuzz_env, "yaml": fuzz_yaml, "yaml structure": fuzz_yaml_structure, "policy folder": fuzz_policy,
            "cli": fuzz_cli, "signals": fuzz_signals, "concurrent runs": fuzz_concurrent}  # fmt: skip


def report() -> str:
    """The cases run in this process, per category and outcome, as a Markdown table."""
    lines = ["| category | cases | outcomes |", "|---|---|---|"]
    for cat, outcomes in BY_CATEGORY.items():
        lines.append(f"| {cat} | {sum(outcomes.values())} | " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) + " |")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=10_000,
                   help="fuzzed episodes to run at least (scenario files and YAML structures: a tenth as many cases, "
                   "policy folders and CLI arguments: a fiftieth, signals and concurrent runs: a thousandth)")
    args = p.parse_args()
    tests = make_tests(max(1, args.episodes // 10))
    while COUNTS["episodes"] < args.episodes:  # env cases, until enough of them ran an episode
        tests["env"]()
    tests["yaml"]()
    tests["yaml structure"]()
    fewer = make_tests(1, few_examples=max(1, args.episodes // 50), process_examples=max(1, args.episodes // 1000))
    for name in ("policy folder", "cli", "signals", "concurrent runs"):
        fewer[name]()
    print(f"env cases that ran an episode: {COUNTS['episodes']}; clear errors (ValueError, exit 2): {COUNTS['clear_errors']}")
    print(f"raw exceptions: {COUNTS['raw_exceptions']}, non-finite outputs: {COUNTS['non_finite_outputs']}")
    print(report())
    for f in FAILURES[:10]:
        print(f)
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
