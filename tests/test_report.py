"""The results report (crobot_gym.report): its numbers, provenance and refusals, read from the
HTML; and the page in a real browser (headless Chromium through Selenium), where sorting,
filtering, images, the console and the page width are checked."""

import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest

import crobot_gym  # noqa: F401
from crobot_gym.cli import main as eval_main
from crobot_gym.evaluation import leaderboard, summarize
from crobot_gym.evaluation.tables import column_format, is_deterministic
from crobot_gym.report import main as report_main


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """One crobot-eval run: two controllers and a policy on a deterministic and a random scenario."""
    out = tmp_path_factory.mktemp("report") / "run"
    assert eval_main(["-c", "fixed_vsc", "-c", "pd_gravity", "-c", "residual_adaptive_vsc", "-s", "paper", "-s", "test_easy",
                      "--seeds", "3", "--duration", "0.5", "--no-progress", "--out", str(out)]) == 0  # fmt: skip
    return out


class _Table(HTMLParser):
    """The leaderboard's rows: each cell's text and data-value."""

    def __init__(self):
        super().__init__()
        self.rows, self.head, self._in, self._cell = [], [], None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and a.get("id") == "leaderboard":
            self._in = "table"
        elif self._in and tag == "tr":
            self.rows.append({"scenario": a.get("data-scenario"), "cells": []})
        elif self._in and tag in ("td", "th"):
            self._cell = [a.get("data-value"), ""]

    def handle_endtag(self, tag):
        if tag == "table" and self._in:
            self._in = None
        elif self._in and tag in ("td", "th") and self._cell is not None:
            (self.rows[-1]["cells"] if self.rows and self.rows[-1]["scenario"] else self.head).append(tuple(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data


def _table(page: str):
    t = _Table()
    t.feed(page)
    return [h for _, h in t.head], [r for r in t.rows if r["scenario"]]


def test_column_format_is_one_format_per_column():
    f = column_format([0.453, 17.7, 6153.6])
    assert [f(x) for x in (0.453, 17.7, 6153.6)] == ["0.453", "17.700", "6153.600"]
    assert column_format([0.0116, 26.3])(26.3) == "26.3000"  # 3 significant digits of the smallest, 4 decimals at most
    assert column_format([3e-6, 1.0])(1.0) == "1.00e+00" and column_format([2e5, 1.0])(1.0) == "1.00e+00"
    assert column_format([0.0, 0.0])(0.0) == "0" and column_format([float("nan"), 1.0])(float("nan")) == "nan"
    assert column_format([1.0])(None) == "n/a"


def test_leaderboard_says_deterministic_once_instead_of_plus_minus_zero(results):
    rows = summarize(json.loads((results / "metrics.json").read_text()))
    paper = [r for r in rows if r["scenario"] == "paper"]
    assert paper and all(is_deterministic(r, ["cost"]) for r in paper)
    assert not any(is_deterministic(r, ["cost"]) for r in rows if r["scenario"] == "test_easy")
    board = leaderboard(rows)
    assert "± 0 " not in board and "± 0 |" not in board
    assert "| paper (deterministic) |" in board and "| test_easy |" in board
    assert re.search(r"\| 1 \| \S+ \| 3 \(deterministic\) \|", board)


def test_the_page_shows_every_row_with_the_records_numbers_to_their_printed_digits(results):
    page = (results / "report.html").read_text()
    head, rows = _table(page)
    assert head[:4] == ["scenario", "backend", "controller", "seeds"] and "episode cost" in head
    summary = {(r["scenario"], r["controller"]): r for r in summarize(json.loads((results / "metrics.json").read_text()))}
    assert len(rows) == len(summary) == 6
    keys = [k for k in ("cost", "tracking_rms_deg", "tracking_max_deg", "force_rms", "force_max", "torque_rms", "chattering",
                        "compute_us_per_step")]  # fmt: skip
    checked = 0
    for row in rows:
        cells = row["cells"]
        s = summary[(cells[0][1], cells[2][1].replace(" (off task)", ""))]
        det = cells[3][1].endswith("(deterministic)")
        assert det == is_deterministic(s, keys)
        for (value, text), key in zip(cells[4:4 + len(keys)], keys):
            assert float(value) == pytest.approx(s[key], rel=1e-12)
            mean, _, ci = text.partition(" ± ")
            digits = len(mean.split(".")[1]) if "." in mean and "e" not in mean else None
            tol = 0.5 * 10 ** -digits if digits is not None else 0.005 * abs(s[key])
            assert abs(float(mean) - s[key]) <= tol + 1e-12, (key, text, s[key])
            assert (ci == "") == (det or s["n"] < 2)
            if ci:
                assert abs(float(ci) - s[key + "_ci95"]) <= tol + 1e-12
            checked += 1
    assert checked == 6 * len(keys)
    assert page.count("<svg") == 2 * 4  # per scenario: three interval plots and the trajectories
    for r in summary.values():  # each row links to its episodes
        assert page.count(f"{r['controller']} on {r['scenario']} (analytic): 3 episodes") == 1


def test_the_page_is_self_contained_and_says_where_it_came_from(results):
    page = (results / "report.html").read_text()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing from the network
    assert "<script src" not in page and "<link" not in page
    prov = json.loads((results / "run.json").read_text())
    assert prov["command"].startswith("crobot-eval -c fixed_vsc") and prov["seeds"] == {"first": 0, "count": 3}
    assert prov["backends"] == ["analytic"] and prov["engine"] == "batched" and prov["machine"]["cpus"] >= 1
    assert prov["policies"]["fixed_vsc"] == {"kind": "scripted"}
    shipped = prov["policies"]["residual_adaptive_vsc"]
    assert shipped["steps"] == 1200000 and "actor.safetensors" in shipped["file"] and "circle" in shipped["trained_on"]
    for text in (prov["command"], "batched", "trained on", str(prov["version"])):
        assert text in page or json.dumps(text)[1:-1] in page


def test_crobot_report_rebuilds_the_page_from_the_folder(results, tmp_path, capsys):
    copy = tmp_path / "run"
    shutil.copytree(results, copy)
    (copy / "report.html").unlink()
    assert report_main([str(copy)]) == 0
    rebuilt = (copy / "report.html").read_text()
    assert _table(rebuilt) == _table((results / "report.html").read_text())
    (copy / "trajectories.json").unlink()
    (copy / "run.json").unlink()
    assert report_main([str(copy), "--out", str(tmp_path / "bare.html")]) == 0
    bare = (tmp_path / "bare.html").read_text()
    assert "No trajectories kept" in bare and "provenance unknown" in bare and bare.count("<svg") == 2 * 3


def test_comparing_runs_puts_their_rows_on_one_page_and_refuses_different_seeds(results, tmp_path, capsys):
    other = tmp_path / "other"
    assert eval_main(["-c", "fixed_vsc", "-s", "paper", "-s", "test_easy", "--seeds", "3", "--duration", "0.5", "--no-progress",
                      "--no-figures", "--out", str(other)]) == 0  # fmt: skip
    page = tmp_path / "both.html"
    assert report_main([str(results), str(other), "--out", str(page)]) == 0
    head, rows = _table(page.read_text())
    assert head[0] == "run" and len(rows) == 6 + 2 and {r["cells"][0][1] for r in rows} == {"run", "other"}
    later = tmp_path / "later"
    assert eval_main(["-c", "fixed_vsc", "-s", "paper", "-s", "test_easy", "--seeds", "2", "--seed-start", "7", "--duration", "0.5",
                      "--no-progress", "--no-figures", "--out", str(later)]) == 0  # fmt: skip
    capsys.readouterr()
    assert report_main([str(results), str(later), "--out", str(page)]) == 2
    assert "ran seeds [7, 8]" in capsys.readouterr().err
    assert report_main([str(results), str(later), "--out", str(page), "--allow-different"]) == 0
    assert report_main([str(results), str(other)]) == 2 and "--out PAGE" in capsys.readouterr().err
    assert report_main([str(tmp_path / "nothing")]) == 2 and "no metrics.json" in capsys.readouterr().err


# ----------------------------------------------------------------------------- in a browser
def _browser():
    """Headless Chromium through Selenium and Debian's chromedriver, or a skip saying what is missing."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="the browser tests need selenium (the test extra)")
    driver_path, browser = shutil.which("chromedriver"), shutil.which("chromium") or shutil.which("chromium-browser")
    if not driver_path or not browser:
        pytest.skip("the browser tests need Debian's chromium and chromium-driver (apt-get install chromium chromium-driver; "
                    ".ci/run installs them)")  # fmt: skip
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = browser
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,900"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=opts)


@pytest.fixture(scope="module")
def browser():
    driver = _browser()
    yield driver
    driver.quit()


def _rows(driver):
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#leaderboard tbody tr')).filter(r => r.offsetParent !== null)"
        ".map(r => Array.from(r.cells).map(c => [c.dataset.value, c.innerText]))")


def _check_images_console_and_width(driver):
    """Every image of the open page loaded, no console error, and no horizontal scroll at 1280 px
    nor at a 390 px phone width."""
    assert driver.execute_script("return Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)")
    errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    for width in (1280, 390):
        driver.set_window_size(width, 900)
        scroll = driver.execute_script("return [document.documentElement.scrollWidth, document.documentElement.clientWidth]")
        assert scroll[0] <= scroll[1], (width, scroll)


@pytest.mark.slow
def test_in_a_browser_sorting_filtering_images_console_and_width(results, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait

    browser.set_window_size(1280, 900)
    browser.get((results / "report.html").resolve().as_uri())
    summary = summarize(json.loads((results / "metrics.json").read_text()))
    headers = browser.find_elements(By.CSS_SELECTOR, "#leaderboard thead th")
    names = [h.text for h in headers]
    cost = names.index("episode cost")
    expected = [(r["scenario"], r["controller"]) for r in sorted(summary, key=lambda r: r["cost"])]
    headers[cost].click()
    WebDriverWait(browser, 20).until(lambda d: headers[cost].get_attribute("aria-sort") == "ascending")
    order = [(r[0][1], r[2][1]) for r in _rows(browser)]
    assert order == expected
    headers[cost].click()  # again: descending
    WebDriverWait(browser, 20).until(lambda d: headers[cost].get_attribute("aria-sort") == "descending")
    assert [(r[0][1], r[2][1]) for r in _rows(browser)] == expected[::-1]
    tracking = names.index("tracking error RMS [deg]")
    headers[tracking].click()
    WebDriverWait(browser, 20).until(lambda d: headers[tracking].get_attribute("aria-sort") == "ascending")
    assert [float(r[tracking][0]) for r in _rows(browser)] == sorted(r["tracking_rms_deg"] for r in summary)
    for row in _rows(browser):  # what is shown is what the page holds, to its printed digits
        for value, text in row[4:-1]:
            mean = text.split(" ± ")[0]
            digits = len(mean.split(".")[1]) if "." in mean else 0
            assert abs(float(mean) - float(value)) <= 0.5 * 10 ** -digits + 1e-12
    Select(browser.find_element(By.ID, "scenario-filter")).select_by_value("paper")
    # the change event may be handled after select_by_value returns (seen on a loaded machine): wait for it
    WebDriverWait(browser, 20).until(lambda d: {r[0][1] for r in _rows(d)} == {"paper"})
    assert len(_rows(browser)) == 3
    hidden = browser.execute_script("return Array.from(document.querySelectorAll('section.scenario')).map(s => [s.dataset.scenario, s.hidden])")
    assert dict(hidden) == {"paper": False, "test_easy": True}
    Select(browser.find_element(By.ID, "scenario-filter")).select_by_value("*")
    WebDriverWait(browser, 20).until(lambda d: len(_rows(d)) == 6)
    sizes = browser.execute_script("return Array.from(document.querySelectorAll('svg')).map(s => {const b = s.getBoundingClientRect(); return [b.width, b.height];})")
    assert len(sizes) == 8 and all(w > 100 and h > 50 for w, h in sizes)
    _check_images_console_and_width(browser)
    link = browser.find_element(By.CSS_SELECTOR, "#leaderboard tbody tr td a")
    target = link.get_attribute("href").split("#")[1]
    assert browser.find_element(By.ID, target).tag_name == "details"


@pytest.mark.slow
def test_the_readme_picture_of_the_page_is_drawn_by_its_command(tmp_path):
    """benchmarks/report_picture.py into a scratch file (the documented command writes
    docs/figures/report.png; doc_commands.py --run slow runs it there)."""
    import sys

    if not shutil.which("chromium"):
        pytest.skip("needs Debian's chromium (apt-get install chromium; .ci/run installs it)")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import report_picture

    assert report_picture.main(["--out", str(tmp_path / "report.png")]) == 0
    assert (tmp_path / "report.png").stat().st_size > 20_000


@pytest.mark.slow
def test_the_rl_study_page_in_a_browser(browser):
    """docs/rl-study.html, as committed (benchmarks/rl_study.py writes it beside rl-study.md):
    its summary sorts by a click on a column header (the order checked against the Markdown),
    every number shown is the Markdown's, its figures load, the console has no errors, and the
    page has no horizontal scroll at 1280 px and at a 390 px phone width."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    from crobot_gym.report import _number

    docs = Path(__file__).resolve().parents[1] / "docs"
    summary = (docs / "rl-study.md").read_text().split("## Summary\n\n")[1].split("\n\n")[0].splitlines()
    head = [c.strip() for c in summary[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in summary[2:]]
    col = head.index("test family IQM")
    browser.set_window_size(1280, 900)
    browser.get((docs / "rl-study.html").resolve().as_uri())
    table = browser.find_elements(By.CSS_SELECTOR, "table.sortable")[0]  # the summary comes first
    shown = lambda: browser.execute_script(  # noqa: E731
        "return Array.from(arguments[0].querySelectorAll('tbody tr')).map(r => Array.from(r.cells).map(c => c.innerText))", table)
    assert shown() == rows  # every cell as written in the Markdown
    header = table.find_elements(By.CSS_SELECTOR, "thead th")[col]
    header.click()
    WebDriverWait(browser, 20).until(lambda d: header.get_attribute("aria-sort") == "ascending")
    assert [r[0] for r in shown()] == [r[0] for r in sorted(rows, key=lambda r: _number(r[col]))]
    header.click()
    WebDriverWait(browser, 20).until(lambda d: header.get_attribute("aria-sort") == "descending")
    assert [r[0] for r in shown()] == [r[0] for r in sorted(rows, key=lambda r: -_number(r[col]))]
    assert browser.execute_script("return document.images.length") == 4
    _check_images_console_and_width(browser)
