"""How the test suite's files share out among pytest-xdist's workers: a pytest plugin that logs
when each test starts and ends in each worker and prints, at the end, each worker's files in the
order it ran them, with when each started and ended and how long the worker waited for the
other at the end.

    python -m pytest -q --run-slow -n 2 --dist loadfile -p benchmarks.worker_timeline

With ``--dist loadfile`` a file goes whole to one worker, so a long file that starts late leaves
the other worker idle while it runs (``tests/conftest.py``'s ``LONGEST_FIRST``). Times are
seconds from the first test's start (the workers' start-up and collection come before it), read
from the clock of the machine: read them as shares of the run. Without xdist it prints the one
process's files.
"""

from __future__ import annotations

import os
import time

from benchmarks import session_log

_LOG = "CROBOT_WORKER_TIMELINE_LOG"
_logging = False  # whether this process logs: a worker, or a run without xdist (not its controller)


def pytest_configure(config):
    global _logging
    session_log.make(config, _LOG, "worker_timeline-")
    # xdist's controller calls the log hooks too, as its workers report: only the workers log then
    _logging = hasattr(config, "workerinput") or getattr(config.option, "dist", "no") == "no"


def _log(event: str, nodeid: str) -> None:
    if _logging:
        with open(os.environ[_LOG], "a") as f:
            f.write(f"{time.time():.3f}\t{os.environ.get('PYTEST_XDIST_WORKER', 'main')}\t{event}\t{nodeid}\n")


def pytest_runtest_logstart(nodeid, location):
    _log("start", nodeid)


def pytest_runtest_logfinish(nodeid, location):
    _log("end", nodeid)


def summary(lines: list[str]) -> list[str]:
    """The report of a log's lines: per worker, its files in order as ``name start-end`` [s] and
    when it ended, and how long before the last worker's end."""
    rows = [line.rstrip("\n").split("\t") for line in lines if line.strip()]
    t0 = min(float(r[0]) for r in rows)
    files: dict[str, list[list]] = {}
    for stamp, worker, _, nodeid in sorted(rows, key=lambda r: float(r[0])):
        name = nodeid.split("::")[0].rsplit("/", 1)[-1].removesuffix(".py")
        runs = files.setdefault(worker, [])
        if not runs or runs[-1][0] != name:
            runs.append([name, float(stamp) - t0, float(stamp) - t0])
        runs[-1][2] = float(stamp) - t0
    last = max(runs[-1][2] for runs in files.values())
    out = ["worker timeline (s from the first test's start):"]
    for worker in sorted(files):
        runs = files[worker]
        out.append(f"  {worker}: ended at {runs[-1][2]:.1f} s, {last - runs[-1][2]:.1f} s before the last")
        out.append("    " + ", ".join(f"{name} {a:.0f}-{b:.0f}" for name, a, b in runs))
    return out


def pytest_terminal_summary(terminalreporter, config):
    session_log.report(terminalreporter, config, _LOG, summary, "worker timeline: no test ran")
