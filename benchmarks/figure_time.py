"""The time the test suite spends drawing: a pytest plugin that times every results page and
every figure the tests' own processes make, and prints the totals and the tests that spent most.

    python -m pytest -q -n 2 --dist loadfile -p benchmarks.figure_time

It wraps ``crobot_gym.report.render`` (the results page, its interval and trajectory charts
drawn as SVG by matplotlib: ``crobot-eval`` writes one a run, ``--no-figures`` or not) and
``crobot_gym.plotting.paper_figures`` and ``summary_figure`` (the PNG figures). Each process,
the xdist workers too, appends a line a call to one file; the session's end prints what it
holds. Calls made in a subprocess (a ``crobot-eval`` a test starts, ``tests/preload.py``'s
forked commands) are not counted. Times are the machine's: read them as shares of the run.
"""

from __future__ import annotations

import collections
import functools
import os
import time

from benchmarks import session_log

#: ``(module, function)``: what is timed.
TIMED = (("crobot_gym.report", "render"), ("crobot_gym.plotting", "paper_figures"),
         ("crobot_gym.plotting", "summary_figure"))  # fmt: skip
_LOG = "CROBOT_FIGURE_TIME_LOG"


def _timed(fn, name: str, log: str):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" ", 1)[0]
            with open(log, "a") as f:
                f.write(f"{time.perf_counter() - start:.6f}\t{name}\t{test}\n")

    wrapper.log = log
    return wrapper


def pytest_configure(config):
    import importlib

    log = session_log.make(config, _LOG, "figure_time-")
    for module, name in TIMED:
        mod = importlib.import_module(module)
        setattr(mod, name, _timed(getattr(mod, name), name, log))


def summary(lines: list[str], top: int = 10) -> list[str]:
    """The report of a log's lines: each function's total, count and mean, then the ``top`` tests."""
    by_name, by_test, counts = collections.Counter(), collections.Counter(), collections.Counter()
    for line in lines:
        seconds, name, test = line.rstrip("\n").split("\t")
        by_name[name] += float(seconds)
        counts[name] += 1
        by_test[test] += float(seconds)
    total = sum(by_name.values())
    out = [f"figure time: {total:.2f} s in {sum(counts.values())} calls (the test processes' time, all workers')"]
    out += [f"  {name:16s} {s:7.2f} s in {counts[name]:4d} calls, {s / counts[name]:.3f} s each"
            for name, s in by_name.most_common()]  # fmt: skip
    out.append(f"  the {min(top, len(by_test))} tests that spent most:")
    out += [f"  {s:7.2f} s  {test}" for test, s in by_test.most_common(top)]
    return out


def pytest_terminal_summary(terminalreporter, config):
    session_log.report(terminalreporter, config, _LOG, summary, "figure time: no test drew a figure or a results page")
