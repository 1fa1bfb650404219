"""The log file the suite's measuring plugins (``figure_time``, ``worker_timeline``) share between
pytest-xdist's controller and its workers: the controller (or a run without xdist) makes it and
names it in an environment variable, which the workers, started after, inherit; each process
appends its lines; the controller reads them at the end, removes the file and prints the report."""

from __future__ import annotations

import os
import tempfile


def make(config, variable: str, prefix: str) -> str:
    """The log's path: made by the controller, or a run without xdist, unless ``variable`` names one."""
    if not hasattr(config, "workerinput") and variable not in os.environ:
        fd, path = tempfile.mkstemp(prefix=prefix, suffix=".tsv")
        os.close(fd)
        os.environ[variable] = path  # the workers start after this and inherit it
    return os.environ[variable]


def report(terminalreporter, config, variable: str, summary, nothing: str) -> None:
    """In the controller: ``summary(lines)`` of the log's lines (``nothing`` if it has none), printed; the log removed."""
    if hasattr(config, "workerinput"):
        return
    path = os.environ[variable]
    with open(path) as f:
        lines = f.readlines()
    os.unlink(path)
    for line in summary(lines) if lines else [nothing]:
        terminalreporter.write_line(line)
