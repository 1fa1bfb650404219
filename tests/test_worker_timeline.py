"""benchmarks/worker_timeline.py, the pytest plugin that shows how the files share out among
xdist's workers: what it logs and how it reports it."""

import os
from pathlib import Path
from types import SimpleNamespace

from benchmarks import worker_timeline


def test_the_summary_gives_each_workers_files_in_order_and_its_wait_at_the_end():
    lines = ["100.0\tgw0\tstart\ttests/test_a.py::t1\n", "103.0\tgw0\tend\ttests/test_a.py::t1\n",
             "100.5\tgw1\tstart\ttests/test_b.py::t1\n", "101.0\tgw1\tend\ttests/test_b.py::t1\n",
             "101.0\tgw1\tstart\ttests/test_c.py::t[x]\n", "110.0\tgw1\tend\ttests/test_c.py::t[x]\n",
             "103.0\tgw0\tstart\ttests/test_b2.py::t\n", "104.5\tgw0\tend\ttests/test_b2.py::t\n"]  # fmt: skip
    assert worker_timeline.summary(lines) == [
        "worker timeline (s from the first test's start):",
        "  gw0: ended at 4.5 s, 5.5 s before the last",
        "    test_a 0-3, test_b2 3-4",
        "  gw1: ended at 10.0 s, 0.0 s before the last",
        "    test_b 0-1, test_c 1-10",
    ]


def test_the_workers_log_where_the_controller_said_and_the_controller_logs_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(worker_timeline._LOG, "")  # so that monkeypatch puts back its absence too
    monkeypatch.delenv(worker_timeline._LOG)
    monkeypatch.setattr(worker_timeline, "_logging", worker_timeline._logging)
    worker_timeline.pytest_configure(SimpleNamespace(option=SimpleNamespace(dist="loadfile")))  # xdist's controller
    path = Path(os.environ[worker_timeline._LOG])
    assert path.exists() and not worker_timeline._logging
    worker_timeline.pytest_runtest_logstart("tests/test_a.py::t", ("tests/test_a.py", 1, "t"))
    assert path.read_text() == ""  # the controller's own calls of the hook, as the workers report
    path.unlink()
    told = tmp_path / "from_the_controller.tsv"
    monkeypatch.setenv(worker_timeline._LOG, str(told))
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw1")
    worker_timeline.pytest_configure(SimpleNamespace(workerinput={}, option=SimpleNamespace(dist="no")))  # a worker
    worker_timeline.pytest_runtest_logstart("tests/test_a.py::t", ("tests/test_a.py", 1, "t"))
    worker_timeline.pytest_runtest_logfinish("tests/test_a.py::t", ("tests/test_a.py", 1, "t"))
    rows = [line.split("\t") for line in told.read_text().splitlines()]
    assert [r[1:] for r in rows] == [["gw1", "start", "tests/test_a.py::t"], ["gw1", "end", "tests/test_a.py::t"]]
    assert float(rows[0][0]) <= float(rows[1][0])


def test_the_controller_prints_the_report_and_removes_the_log_and_a_worker_does_neither(tmp_path, monkeypatch):
    from benchmarks import session_log

    log = tmp_path / "log.tsv"
    log.write_text("a\nb\n")
    monkeypatch.setenv("CROBOT_TEST_LOG", str(log))
    printed = []
    reporter = SimpleNamespace(write_line=printed.append)
    session_log.report(reporter, SimpleNamespace(workerinput={}), "CROBOT_TEST_LOG", lambda lines: ["never"], "none")
    assert log.exists() and printed == []
    session_log.report(reporter, SimpleNamespace(), "CROBOT_TEST_LOG", lambda lines: [f"{len(lines)} lines"], "none")
    assert not log.exists() and printed == ["2 lines"]
    log.write_text("")
    session_log.report(reporter, SimpleNamespace(), "CROBOT_TEST_LOG", lambda lines: ["never"], "nothing logged")
    assert printed == ["2 lines", "nothing logged"]
