"""Markdown tables of summarised rows: the CLI's table, per-metric pivots and the leaderboard."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: What a row of a policy run on a task it was not trained for carries in every table.
OFF_TASK = "(off task)"


def _label(row: dict) -> str:
    """The controller's name, labelled when it ran off its task."""
    return f"{row['controller']} {OFF_TASK}" if row.get("off_task") else row["controller"]


def format_table(rows: list[dict], metrics: Sequence[str], spread: str = "ci95", backend: bool = True) -> str:
    """A Markdown table of ``mean ± spread`` per metric (``spread``: ``ci95`` or ``std``); the
    ``backend`` column only if asked (a run of one backend needs none)."""
    head = ["scenario", *(["backend"] if backend else []), "controller", "n"] + list(metrics)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for row in rows:
        cells = [row["scenario"], *([row["backend"]] if backend else []), _label(row), str(row["n"])]
        for m in metrics:
            mean, std = row[m], _spread(row[m], row[f"{m}_{spread}"])
            cells.append(_fmt(mean) + ("" if row["n"] < 2 else f" ± {_fmt(std)}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(r: dict, metric: str) -> str:
    """``mean ± 95% CI``; one episode has no interval, so it prints its value alone."""
    if r["n"] < 2:
        return _fmt(r[metric])
    return f"{_fmt(r[metric])} ± {_fmt(_spread(r[metric], r[metric + '_ci95']))}"


def _spread(mean: float, spread: float) -> float:
    """Spreads at rounding level (deterministic scenarios) print as 0."""
    return 0.0 if abs(spread) <= 1e-9 * max(1.0, abs(mean)) else spread


def pivot_table(rows: list[dict], metric: str, backend: str | None = None) -> str:
    """Markdown: one row per scenario, one column per controller, ``mean ± 95% CI`` of ``metric``."""
    rows = [r for r in rows if backend is None or r["backend"] == backend]
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    keys = list(dict.fromkeys((r["scenario"], r["backend"]) for r in rows))
    by = {(r["scenario"], r["backend"], r["controller"]): r for r in rows}
    multi = len({b for _, b in keys}) > 1
    lines = ["| scenario | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for sc, b in keys:
        cells = []
        for c in ctrls:
            r = by.get((sc, b, c))
            cells.append("" if r is None else _cell(r, metric)
                         + ("" if not r["terminated"] else f" ({r['terminated']}/{r['n']} term.)")
                         + (f" {OFF_TASK}" if r.get("off_task") else ""))
        lines.append(f"| {sc + (f' ({b})' if multi else '')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 0.01:
        return f"{x:.3g}"
    return f"{x:.3f}" if abs(x) < 10 else f"{x:.2f}"


def force_units(rows: list[dict]) -> str:
    """The unit of the force errors of these rows: ``lambda``'s on their scenarios' surfaces
    (``N/m`` on circles, ``N`` on walls, both named when the rows mix them)."""
    from crobot_gym.scenarios import get_scenario

    units: dict[str, None] = {}
    for r in rows:
        try:
            units[get_scenario(r["scenario"]).surface.force_unit] = None
        except ValueError:  # a scenario from a file, not registered: the circle's unit by default
            units["N/m"] = None
    return "; ".join(units) or "N/m"


def leaderboard(rows: list[dict]) -> str:
    """A Markdown leaderboard: per scenario and backend, controllers ranked by episode cost
    (mean ± 95% CI), then the mean rank of each controller over them, and every metric."""
    one = all(r["n"] < 2 for r in rows)
    spread = "one seed each, so no interval" if one else "mean ± 95% CI over seeds"
    away = (f" {OFF_TASK}: a trained policy run on a task it was not trained for (crobot-eval --off-task)."
            if any(r.get("off_task") for r in rows) else "")
    out = ["# Leaderboard", "", f"Episode cost: minus the episode's sum of rewards (lower is better); {spread}.{away}", "",
           "## Episode cost", "", pivot_table(rows, "cost"), "", "## Tracking error RMS [deg]", "",
           pivot_table(rows, "tracking_rms_deg"), "", f"## Force error RMS [{force_units(rows)}]", "", pivot_table(rows, "force_rms"), ""]  # fmt: skip
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["backend"]), []).append(r)
    ranks: dict[str, list[int]] = {}
    cols = ["cost", "tracking_rms_deg", "force_rms", "torque_rms", "chattering"]
    for (scenario, backend), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["cost"])
        out += [f"## {scenario} ({backend})", "", "| rank | controller | n | " + " | ".join(cols) + " | terminated |",
                "|---|---|---|" + "---|" * len(cols) + "---|"]  # fmt: skip
        for i, r in enumerate(rs, 1):
            ranks.setdefault(r["controller"], []).append(i)
            cells = [_cell(r, c) for c in cols]
            out.append(f"| {i} | {_label(r)} | {r['n']} | " + " | ".join(cells) + f" | {r['terminated']} |")
        out.append("")
    out += ["## Mean rank over all scenarios", "", "| controller | mean rank | wins | scenarios |", "|---|---|---|---|"]
    for name, rk in sorted(ranks.items(), key=lambda kv: np.mean(kv[1])):
        out.append(f"| {name} | {np.mean(rk):.2f} | {sum(1 for x in rk if x == 1)} | {len(rk)} |")
    from crobot_gym.metrics import METRICS

    every = [m for m in ("cost", *METRICS, "compute_us_per_step") if rows and m in rows[0]]
    every = list(dict.fromkeys(every))
    out += ["", "## Every metric", "", "`compute_us_per_step` is wall time per policy call on the machine that ran this, "
            "under its load: compare it between rows of one run, not across machines.", "",
            format_table(rows, every, backend=len({r['backend'] for r in rows}) > 1)]  # fmt: skip
    return "\n".join(out) + "\n"

