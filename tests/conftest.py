"""Test isolation: a test that registers a scenario, family or policy does not leave it for the
next (the registries are module globals; tests that depended on their order failed under
mutmut's order)."""

import pytest


@pytest.fixture(autouse=True)
def _restore_registries():
    from crobot_gym import scenarios
    from crobot_gym.evaluation import registry

    saved = dict(scenarios._REGISTRY), dict(scenarios._FAMILIES), dict(registry._RUNTIME)
    yield
    for live, old in zip((scenarios._REGISTRY, scenarios._FAMILIES, registry._RUNTIME), saved):
        live.clear()
        live.update(old)
