"""Fuzzing the env, its parameters and actions, scenario files and crobot-eval's arguments with
Hypothesis: every case must end in a clear ``ValueError`` (a message saying what is wrong) or in
an episode whose outputs are finite, never in another exception.

    python tests/fuzz.py --episodes 10000       # the long run; prints the counts, exits 1 on a failure

``tests/test_fuzz.py`` runs a fast subset of the same cases in the test suite.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import sys
import tempfile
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
FAILURES: list[str] = []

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
        "torque_limit": _mostly(st.floats(1e-3, 1e30), _positive),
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
    FAILURES.append(f"{kind} {case!r}: {type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")


def run_env_case(kwargs: dict, actions: list, seed: int) -> None:
    """Build the env, reset, step the actions: a ValueError with a message, or finite outputs."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            env = ConstrainedArmEnv(**kwargs)
        except ValueError as exc:
            COUNTS["clear_errors"] += 1
            assert str(exc)
            return
        except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
            _record_failure("env", kwargs, exc)
            return
        COUNTS["episodes"] += 1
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
    from crobot_gym.scenario_io import ScenarioFileError, load_scenario, save_scenario
    from crobot_gym.scenarios import Scenario

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "sc.yaml"
        save_scenario(Scenario(name="fuzz", duration=0.02), path)
        data = yaml.safe_load(path.read_text())
        data.update(changes)
        path.write_text(yaml.safe_dump(data))
        try:
            sc = load_scenario(path)
            run_env_case({"scenario": sc}, [[0.0, 0.0]] * 3, 0)
        except (ScenarioFileError, ValueError) as exc:
            COUNTS["clear_errors"] += 1
            assert str(exc)
        except Exception as exc:  # noqa: BLE001
            _record_failure("yaml", changes, exc)


def run_cli_case(args: list[str]) -> None:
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
            _record_failure("cli", args, exc)
            return
        if code not in (0, 2):
            _record_failure("cli", args, RuntimeError(f"exit status {code}"))
        elif code == 2:
            COUNTS["clear_errors"] += 1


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
    ),
    max_size=4,
).map(lambda pairs: [x for p in pairs for x in p] + (["--duration", "0.02"] if not any(p[0] == "--duration" for p in pairs) else []))


def make_tests(max_examples: int, derandomize: bool = False):
    """The three fuzz tests, with ``max_examples`` cases each (env cases count as episodes).
    ``derandomize``: the same cases every run (the test suite's subset), else new ones each run."""
    common = settings(max_examples=max_examples, deadline=None, suppress_health_check=list(HealthCheck), database=None,
                      derandomize=derandomize)

    @common
    @given(_env_kwargs, st.lists(_action, min_size=1, max_size=6), st.integers(0, 2**31))
    def fuzz_env(kwargs, actions, seed):
        run_env_case(kwargs, actions, seed)

    @common
    @given(_yaml_changes)
    def fuzz_yaml(changes):
        run_yaml_case(changes)

    @settings(max_examples=max(1, max_examples // 20), deadline=None, suppress_health_check=list(HealthCheck), database=None,
              derandomize=derandomize)
    @given(_cli_args)
    def fuzz_cli(args):
        run_cli_case(args)

    return fuzz_env, fuzz_yaml, fuzz_cli


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=10_000, help="fuzzed episodes to run at least (scenario files: a tenth as many cases, CLI: a fiftieth)")
    args = p.parse_args()
    fuzz_env, fuzz_yaml, fuzz_cli = make_tests(max(1, args.episodes // 10))
    while COUNTS["episodes"] < args.episodes:  # env cases, until enough of them ran an episode
        fuzz_env()
    fuzz_yaml()
    make_tests(max(1, args.episodes // 50))[2]()
    print(f"env cases that ran an episode: {COUNTS['episodes']}; clear errors (ValueError, exit 2): {COUNTS['clear_errors']}")
    print(f"raw exceptions: {COUNTS['raw_exceptions']}, non-finite outputs: {COUNTS['non_finite_outputs']}")
    for f in FAILURES[:10]:
        print(f)
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
