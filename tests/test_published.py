"""The numbers the README publishes, pinned: the paper table, re-measured and compared with the
README's own cells, so the doc and this test cannot drift apart (change one, the other fails)."""

from pathlib import Path

import pytest

import crobot_gym  # noqa: F401
from crobot_gym.evaluation import evaluate

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("tracking_rms_deg", "force_rms", "force_max", "torque_rms", "chattering", "cost")


def _readme_paper_table() -> dict[str, list[str]]:
    text = (ROOT / "README.md").read_text()
    head = text.index("| controller | tracking_rms_deg | force_rms [N/m]")
    rows = {}
    for line in text[head:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


def _half_unit(cell: str) -> float:
    """Half a unit of the last printed digit: what rounding to the printed cell allows."""
    mantissa, _, exp = cell.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (-decimals) * (10.0 ** int(exp) if exp else 1.0)


def test_readme_paper_table_reproduces():
    """Every controller's row of the README's paper table, to its printed digits (the paper
    scenario is deterministic; tolerance: half a unit of the last digit, plus 1e-9 relative for
    another machine's rounding). A broken law moves these by far more: halving the VSC robust
    term or doubling eta changes adaptive_vsc's tracking error by more than 1%."""
    table = _readme_paper_table()
    assert {"adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"} <= set(table)
    recs = {r["controller"]: r for r in evaluate(list(table), ["paper"], [0]).records}
    for name, cells in table.items():
        rec = {**recs[name], "cost": -recs[name]["return"]}
        for col, cell in zip(COLUMNS, cells):
            value = float(cell)
            assert rec[col] == pytest.approx(value, abs=_half_unit(cell) * 1.0001, rel=1e-9), (name, col, rec[col], cell)
