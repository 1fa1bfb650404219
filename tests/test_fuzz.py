"""A fast subset of tests/fuzz.py's cases (the long run: python tests/fuzz.py --episodes 10000)."""

import pytest

pytest.importorskip("hypothesis")
import fuzz  # noqa: E402  (tests/ is on the path under pytest's rootdir conftest-less layout)


def test_fuzzed_env_yaml_and_cli_cases_give_clear_errors_or_finite_episodes():
    """Derandomized, so every run checks the same cases: with fresh random ones, the share of
    generated settings that build an env varies (9 to 33 episodes of 60 cases measured over 12
    runs) and a bound on the count failed one run in six."""
    before = fuzz.COUNTS["episodes"]
    tests = fuzz.make_tests(60, derandomize=True)
    for name in ("env", "yaml", "yaml structure", "policy folder", "cli"):
        tests[name]()
    assert fuzz.COUNTS["episodes"] - before > 10
    assert {"env", "yaml", "yaml structure", "policy folder", "cli"} <= set(fuzz.BY_CATEGORY)
    assert not fuzz.FAILURES, "\n".join(fuzz.FAILURES[:5])


@pytest.mark.slow
def test_fuzzed_signals_and_concurrent_runs_end_cleanly():
    """Signals at fuzzed moments (any engine, one or more) and two runs into one folder: each case
    starts processes, so two of each here, more in the long run."""
    tests = fuzz.make_tests(60, derandomize=True, process_examples=2)
    tests["signals"]()
    tests["concurrent runs"]()
    assert fuzz.BY_CATEGORY["signals"] and fuzz.BY_CATEGORY["concurrent runs"]
    assert not fuzz.FAILURES, "\n".join(fuzz.FAILURES[:5])
