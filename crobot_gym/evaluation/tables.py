"""Markdown tables of summarised rows: the CLI's table, per-metric pivots and the leaderboard."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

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


def column_format(values) -> Callable[[float], str]:
    """One format for every number of a column (the report's and ``leaderboard.md``'s rule):
    three significant digits for the smallest non-zero magnitude, at most 4 decimals; scientific
    when the largest is 1e5 or more or the smallest below 1e-4. Non-finite numbers print as they
    are, ``None`` (an undefined metric) as ``n/a``."""
    mags = [abs(v) for v in values if v is not None and math.isfinite(v) and v != 0]
    if not mags:
        return lambda x: _nonfinite(x) or f"{x:.0f}"
    lo, hi = min(mags), max(mags)
    if hi >= 1e5 or lo < 1e-4:
        return lambda x: _nonfinite(x) or f"{x:.2e}"
    decimals = min(4, max(0, 2 - math.floor(math.log10(lo))))
    return lambda x: _nonfinite(x) or f"{x:.{decimals}f}"


def _nonfinite(x) -> str | None:
    if x is None:
        return "n/a"
    return None if math.isfinite(x) else str(x)


def is_deterministic(row: dict, metrics) -> bool:
    """Every seed of the row gave the same numbers (its intervals are zero to rounding): its
    cells print without an interval and the row says "deterministic" once. A metric undefined on
    the row (NaN: a force error where no force is asked) does not count."""
    defined = [m for m in metrics if m in row and row[m] is not None and math.isfinite(row[m])]
    return row["n"] > 1 and all(abs(row.get(f"{m}_ci95", 0.0)) <= 1e-9 * max(1.0, abs(row[m])) for m in defined)


def _interval(row: dict, metric: str, fmt, plain: bool) -> str:
    """``mean ± 95% CI`` in the column's format; the mean alone where ``plain`` (deterministic, one seed)."""
    if plain or row["n"] < 2 or not math.isfinite(row[metric]):
        return fmt(row[metric])
    return f"{fmt(row[metric])} ± {fmt(row[metric + '_ci95'])}"


def force_units(rows: list[dict]) -> str:
    """The unit of the force errors of these rows: ``lambda``'s on their scenarios' surfaces
    (``N/m`` on circles, ``N`` on walls, both named when the rows mix them), as their records carry
    it (``force_unit``: :func:`summarize` copies it from the
    :class:`~crobot_gym.evaluation.records.EpisodeRecord`\\ s). ``ValueError`` for a row without one."""
    units: dict[str, None] = {}
    for r in rows:
        if not r.get("force_unit"):
            raise ValueError(f"The row of {r.get('controller')!r} on {r.get('scenario')!r} has no force_unit: summarize "
                             "EpisodeRecords (crobot_gym.evaluation.evaluate's, or EpisodeRecord.from_dict of a file's), "
                             "or give each row the unit of its surface's lambda.")  # fmt: skip
        units[r["force_unit"]] = None
    return "; ".join(units) or "N/m"


def _pivot(rows: list[dict], metric: str) -> str:
    """``leaderboard.md``'s pivot: one row per scenario (and backend), one column per controller,
    every cell in one format; a scenario whose rows are all deterministic says so once."""
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    keys = list(dict.fromkeys((r["scenario"], r["backend"]) for r in rows))
    by = {(r["scenario"], r["backend"], r["controller"]): r for r in rows}
    fmt = column_format([r[metric] for r in rows])
    multi = len({b for _, b in keys}) > 1
    lines = ["| scenario | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for sc, b in keys:
        present = [by[(sc, b, c)] for c in ctrls if (sc, b, c) in by]
        det = all(is_deterministic(r, [metric]) for r in present)
        cells = []
        for c in ctrls:
            r = by.get((sc, b, c))
            cells.append("" if r is None else _interval(r, metric, fmt, det or is_deterministic(r, [metric]))
                         + ("" if not r["terminated"] else f" ({r['terminated']}/{r['n']} term.)")
                         + (f" {OFF_TASK}" if r.get("off_task") else ""))
        label = sc + (f" ({b})" if multi else "") + (" (deterministic)" if det and present[0]["n"] > 1 else "")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def leaderboard(rows: list[dict]) -> str:
    """A Markdown leaderboard: per scenario and backend, controllers ranked by episode cost
    (mean ± 95% CI), then the mean rank of each controller over them, and every metric. Numbers
    follow the report's rule (one format per column, "deterministic" once instead of ``± 0``)."""
    one = all(r["n"] < 2 for r in rows)
    spread = "one seed each, so no interval" if one else ("mean ± 95% CI over seeds; deterministic: every seed gave the "
                                                           "same numbers, so no interval")  # fmt: skip
    away = (f" {OFF_TASK}: a trained policy run on a task it was not trained for (crobot-eval --off-task)."
            if any(r.get("off_task") for r in rows) else "")
    out = ["# Leaderboard", "", f"Episode cost: minus the episode's sum of rewards (lower is better); {spread}.{away}", "",
           "## Episode cost", "", _pivot(rows, "cost"), "", "## Tracking error RMS [deg]", "",
           _pivot(rows, "tracking_rms_deg"), "", f"## Force error RMS [{force_units(rows)}]", "", _pivot(rows, "force_rms"), ""]  # fmt: skip
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["backend"]), []).append(r)
    ranks: dict[str, list[int]] = {}
    cols = ["cost", "tracking_rms_deg", "force_rms", "torque_rms", "chattering"]
    fmts = {c: column_format([r[c] for r in rows]) for c in cols}
    for (scenario, backend), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["cost"])
        out += [f"## {scenario} ({backend})", "", "| rank | controller | n | " + " | ".join(cols) + " | terminated |",
                "|---|---|---|" + "---|" * len(cols) + "---|"]  # fmt: skip
        for i, r in enumerate(rs, 1):
            ranks.setdefault(r["controller"], []).append(i)
            det = is_deterministic(r, cols)
            cells = [_interval(r, c, fmts[c], det) for c in cols]
            n = f"{r['n']} (deterministic)" if det else str(r["n"])
            out.append(f"| {i} | {_label(r)} | {n} | " + " | ".join(cells) + f" | {r['terminated']} |")
        out.append("")
    out += ["## Mean rank over all scenarios", "", "| controller | mean rank | wins | scenarios |", "|---|---|---|---|"]
    for name, rk in sorted(ranks.items(), key=lambda kv: np.mean(kv[1])):
        out.append(f"| {name} | {np.mean(rk):.2f} | {sum(1 for x in rk if x == 1)} | {len(rk)} |")
    from crobot_gym.metrics import METRICS

    every = [m for m in ("cost", *METRICS, "compute_us_per_step") if rows and m in rows[0]]
    every = list(dict.fromkeys(every))
    fmts = {m: column_format([r[m] for r in rows]) for m in every}
    multi = len({r["backend"] for r in rows}) > 1
    head = ["scenario", *(["backend"] if multi else []), "controller", "n", *every]
    table = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r in rows:
        det = is_deterministic(r, every)
        table.append("| " + " | ".join([r["scenario"], *([r["backend"]] if multi else []), _label(r),
                                        f"{r['n']} (deterministic)" if det else str(r["n"]),
                                        *(_interval(r, m, fmts[m], det) for m in every)]) + " |")  # fmt: skip
    out += ["", "## Every metric", "", "`compute_us_per_step` is wall time per policy call on the machine that ran this, "
            "under its load: compare it between rows of one run, not across machines.", "", *table]  # fmt: skip
    return "\n".join(out) + "\n"
