"""Test isolation: a test that registers a scenario, family or policy does not leave it for the
next (the registries are module globals; tests that depended on their order failed under
mutmut's order). The slow checks: marked ``slow``, skipped unless ``--run-slow`` (CI passes it;
docs/testing.md)."""

import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="also run the tests marked slow (CI does)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow (CI does)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(autouse=True)
def _restore_registries():
    from crobot_gym import scenarios
    from crobot_gym.evaluation import registry

    saved = dict(scenarios._REGISTRY), dict(scenarios._FAMILIES), dict(registry._RUNTIME)
    yield
    for live, old in zip((scenarios._REGISTRY, scenarios._FAMILIES, registry._RUNTIME), saved):
        live.clear()
        live.update(old)
