"""A fast subset of tests/fuzz.py's cases (the long run: python tests/fuzz.py --episodes 10000)."""

import pytest

pytest.importorskip("hypothesis")
import fuzz  # noqa: E402  (tests/ is on the path under pytest's rootdir conftest-less layout)


def test_fuzzed_env_yaml_and_cli_cases_give_clear_errors_or_finite_episodes():
    for test in fuzz.make_tests(60):
        test()
    assert fuzz.COUNTS["episodes"] > 10
    assert not fuzz.FAILURES, "\n".join(fuzz.FAILURES[:5])
