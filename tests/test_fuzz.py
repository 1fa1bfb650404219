"""A fast subset of tests/fuzz.py's cases (the long run: python tests/fuzz.py --episodes 10000)."""

import pytest

pytest.importorskip("hypothesis")
import fuzz  # noqa: E402  (tests/ is on the path under pytest's rootdir conftest-less layout)


def test_fuzzed_env_yaml_and_cli_cases_give_clear_errors_or_finite_episodes():
    """Derandomized, so every run checks the same cases: with fresh random ones, the share of
    generated settings that build an env varies (9 to 33 episodes of 60 cases measured over 12
    runs) and a bound on the count failed one run in six."""
    before = fuzz.COUNTS["episodes"]
    for test in fuzz.make_tests(60, derandomize=True):
        test()
    assert fuzz.COUNTS["episodes"] - before > 10
    assert not fuzz.FAILURES, "\n".join(fuzz.FAILURES[:5])
