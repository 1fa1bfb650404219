"""Test isolation: a test that registers a scenario, family or policy does not leave it for the
next (the registries are module globals; tests that depended on their order failed under
mutmut's order). The slow checks: marked ``slow``, skipped unless ``--run-slow`` (CI passes it;
docs/testing.md). Bytecode caches written where the shell says not to (:func:`write_bytecode_caches`)."""

import os
import sys


def write_bytecode_caches(environ=os.environ) -> None:
    """Write Python's bytecode caches (the git-ignored ``__pycache__`` folders, pytest's rewritten
    test modules among them) even where the shell sets ``PYTHONDONTWRITEBYTECODE``, as this
    machine's does: otherwise the two workers and the processes the tests start compile again,
    every run, each module that has no up-to-date cache (every one edited since, and on a clean
    clone all of them). Collecting the suite in one process, every cache removed first, took
    6.2-7.0 s run after run without this and 4.3-5.2 s from the second run with it, alternated
    (docs/testing.md, 2026-12-25, the twenty-third session). Run as this file is imported, before
    the package is, and the workers and the tests' processes inherit the environment."""
    if environ.pop("PYTHONDONTWRITEBYTECODE", None) is not None:
        sys.dont_write_bytecode = False


write_bytecode_caches()

import crobot_gym._blas  # noqa: F401  (first: the published tables' BLAS kernels, set before NumPy loads; crobot_gym/_blas.py)
import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="also run the tests marked slow (CI does)")


def pytest_configure(config):
    """Before the workers start, compile the model's kernels into numba's disk cache once, so that
    the two workers and every subprocess a test starts load them (a few ms each) instead of each
    compiling them on a clean clone (about 20 s of CPU each; crobot_gym/model/_jit.py)."""
    if not hasattr(config, "workerinput"):
        warm_the_kernel_cache()
        keep_the_collection_order(config)


def keep_the_collection_order(config):
    """Turn off pytest-xdist's ``--loadscope-reorder`` (its default since 3.6: the files in the
    order of their number of tests), which undid :data:`LONGEST_FIRST`: on 1227c5b's tree
    test_published_tasks.py, the longest file, started at 81 s of 203, and one worker ended 16.8 s
    before the other (``-p benchmarks.worker_timeline``, docs/testing.md)."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def warm_the_kernel_cache():
    from crobot_gym import perturbations
    from crobot_gym.model import compile_kernels

    compile_kernels()
    perturbations.compile_kernels()  # the plant torques' (crobot_gym/perturbations/compiled.py), the noise's filter


#: The files that take longest, run first: with ``-n 2 --dist loadfile`` a file goes whole to one
#: worker in collection order, so a long file collected last leaves the other worker idle while
#: it runs. Within a file the order stays as written (test_docs.py's pages need it). By their
#: times in a whole-suite run (``--junitxml``, 2026-12-25): test_docs.py 64 s down to test_jit.py 8.
LONGEST_FIRST = ("test_docs.py", "test_agents.py", "test_published.py", "test_published_tasks.py", "test_cli_files.py",
                 "test_mujoco.py", "test_batched.py", "test_report.py", "test_fuzz.py", "test_scenarios.py",
                 "test_vector.py", "test_hardening.py", "test_aggregate.py", "test_recipes.py", "test_jit.py")  # fmt: skip


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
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
