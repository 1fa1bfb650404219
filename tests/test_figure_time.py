"""benchmarks/figure_time.py, the pytest plugin that times the suite's figures: what it logs and sums."""

import os
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from benchmarks import figure_time


def test_a_timed_call_logs_its_test_and_keeps_its_result_and_its_error(tmp_path, monkeypatch):
    log = tmp_path / "log.tsv"
    monkeypatch.setenv("PYTEST_CURRENT_TEST", "tests/test_x.py::test_y (call)")

    def fails():
        raise ValueError("bad figure")

    assert figure_time._timed(lambda x: 2 * x, "double", str(log))(21) == 42
    with pytest.raises(ValueError, match="bad figure"):
        figure_time._timed(fails, "fails", str(log))()
    rows = [line.split("\t") for line in log.read_text().splitlines()]
    # the phase ("(call)", "(setup)") is dropped: the total is the test's
    assert [(name, test) for _, name, test in rows] == [("double", "tests/test_x.py::test_y"),
                                                        ("fails", "tests/test_x.py::test_y")]
    assert all(float(seconds) >= 0 for seconds, *_ in rows)


def test_the_summary_sums_by_function_and_by_test():
    lines = ["1.5\trender\ta::t1\n", "0.5\trender\ta::t2\n", "2.5\tpaper_figures\ta::t2\n"]
    out = figure_time.summary(lines, top=1)
    assert out[0].startswith("figure time: 4.50 s in 3 calls")
    assert "paper_figures" in out[1] and "2.50 s in    1 calls" in out[1]  # the largest first
    assert "render" in out[2] and "2.00 s in    2 calls, 1.000 s each" in out[2]
    assert out[3:] == ["  the 1 tests that spent most:", "     3.00 s  a::t2"]


def test_configure_wraps_the_page_and_the_figures_and_a_worker_logs_where_the_controller_said(
        tmp_path, monkeypatch):
    import crobot_gym.plotting
    import crobot_gym.report

    for module, name in figure_time.TIMED:  # put back after the test
        monkeypatch.setattr(sys.modules[module], name, getattr(sys.modules[module], name))
    monkeypatch.setenv(figure_time._LOG, "")  # so that monkeypatch puts back its absence too
    monkeypatch.delenv(figure_time._LOG)
    render = crobot_gym.report.render
    figure_time.pytest_configure(SimpleNamespace())  # the controller: makes the log, tells the workers
    path = Path(os.environ[figure_time._LOG])
    assert path.exists() and crobot_gym.report.render is not render
    assert crobot_gym.report.render.__wrapped__ is render and crobot_gym.report.render.log == str(path)
    assert all(getattr(sys.modules[m], n).log == str(path) for m, n in figure_time.TIMED)
    path.unlink()
    told = tmp_path / "from_the_controller.tsv"
    monkeypatch.setenv(figure_time._LOG, str(told))
    figure_time.pytest_configure(SimpleNamespace(workerinput={}))  # a worker makes no log of its own
    assert all(getattr(sys.modules[m], n).log == str(told) for m, n in figure_time.TIMED)
    assert not told.exists()  # written at a worker's first timed call
