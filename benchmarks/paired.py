"""Paired comparison of each residual policy against its base, from crobot-eval's metrics.json.

    python benchmarks/paired.py results/test/metrics.json

For each residual policy (a shipped policy, whose ``residual.yml`` names its base, or a controller
named ``residual_<base>`` or ``residual_<base>_<variant>``, the base being the longest controller of
the file that the name starts with) and each scenario, and over
all of them: the mean episode cost of the base and of the residual, the reduction, and the
paired difference (base - residual, same scenario and seed) with its 95% Student-t interval.
Prints a Markdown table; asserts nothing.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from crobot_gym.evaluation import confidence_halfwidth


def _shipped_base(name: str) -> str | None:
    """The base a shipped policy's ``residual.yml`` records (None for any other name)."""
    import yaml

    from agents.policies import SHIPPED_DIR

    cfg = SHIPPED_DIR / name / "residual.yml"
    return yaml.safe_load(cfg.read_text())["base"] if cfg.is_file() else None


def main(path: str) -> None:
    recs = json.load(open(path))
    cost = {(r["controller"], r["scenario"], r["seed"]): r["cost"] for r in recs}
    policies = sorted({c for c, _, _ in cost if c.startswith("residual_")})
    scenarios = list(dict.fromkeys(s for _, s, _ in cost))
    print("| policy | episodes | base cost | residual cost | reduction | paired difference (base - residual) |")
    print("|---|---|---|---|---|---|")
    controllers = {c for c, _, _ in cost}
    for pol in policies:
        base = _shipped_base(pol)
        rest = pol[len("residual_"):]
        bases = [base] if base in controllers else [c for c in controllers if rest == c or rest.startswith(c + "_")]
        if not bases:
            continue
        base = max(bases, key=len)
        for label, scs in [(f"all {sum(1 for c, s, _ in cost if c == pol)}", scenarios)] + [(s, [s]) for s in scenarios]:
            keys = [(s, seed) for c, s, seed in cost if c == pol and s in scs and (base, s, seed) in cost]
            if not keys:
                continue
            b = np.array([cost[(base, s, seed)] for s, seed in keys])
            r = np.array([cost[(pol, s, seed)] for s, seed in keys])
            d = b - r
            red = 100 * (1 - r.mean() / b.mean())
            print(f"| {pol} | {label} | {b.mean():.2f} | {r.mean():.2f} | {red:.1f}% | {d.mean():.1f} ± {confidence_halfwidth(d):.1f} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/test/metrics.json")
