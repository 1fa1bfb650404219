"""Aggregates of evaluation records: means, spreads and confidence intervals over seeds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from crobot_gym.metrics import METRICS


def confidence_halfwidth(values: np.ndarray, level: float = 0.95) -> float:
    """Half-width of the Student-t confidence interval of the mean (0 for one value). The quantile
    is ``scipy.special.stdtrit``, the function ``scipy.stats.t.ppf`` returns (the same bits): the
    import of ``scipy.stats`` took 1.0-1.8 s, a third of a small ``crobot-eval`` run, and
    ``scipy.special`` 0.1 s."""
    n = len(values)
    if n < 2:
        return 0.0
    from scipy.special import stdtrit

    return float(stdtrit(n - 1, 0.5 + level / 2) * np.std(values, ddof=1) / np.sqrt(n))


def summarize(records: Sequence[Mapping], metrics: Sequence[str] | None = None) -> list[dict]:
    """Per (scenario, controller, backend): mean, sample standard deviation (``_std``) and
    95% confidence half-width (``_ci95``, Student t) over seeds;
    ``off_task`` when the policy ran on a task it was not trained for, and the records'
    ``force_unit`` (:class:`~crobot_gym.evaluation.records.EpisodeRecord`, or dicts with its keys)."""
    metrics = list(metrics or [*METRICS, "compute_us_per_step"])
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["scenario"], r["controller"], r["backend"]), []).append(r)
    rows = []
    for (scenario, controller, backend), recs in groups.items():
        row = {"scenario": scenario, "controller": controller, "backend": backend, "n": len(recs),
               "terminated": sum(bool(r["terminated"]) for r in recs),
               "off_task": any(bool(r.get("off_task")) for r in recs)}  # fmt: skip
        if recs[0].get("force_unit"):  # every EpisodeRecord has it
            row["force_unit"] = recs[0]["force_unit"]
        for m in metrics:
            vals = np.array([r[m] for r in recs], dtype=float)
            row[m] = float(np.mean(vals))
            row[m + "_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
            row[m + "_ci95"] = confidence_halfwidth(vals)
        rows.append(row)
    return rows
