"""Learning curves of residual runs: validation cost and errors against environment steps.

    python benchmarks/learning_curves.py runs/residual_adaptive_vsc runs/residual_computed_torque \
        --baseline adaptive_vsc --baseline computed_torque --out docs/figures/learning_curves.png

Reads each run's ``evaluations.csv`` (written by crobot-train's metrics callback: the training
family at the validation seeds) and draws, beside each run, its base controller's value on the
same validation episodes, measured here through the same evaluation path.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    p.add_argument("--baseline", action="append", default=[], help="base controller of each run, in order")
    p.add_argument("--out", default="learning_curves.png")
    args = p.parse_args()
    for run in args.runs:
        for need in ("evaluations.csv", "config.yml"):
            if not (Path(run) / need).is_file():
                print(f"learning_curves: {run} has no {need}: give run folders of crobot-train that validated at least once "
                      "(a run validates every --eval-freq steps and at its end).", file=sys.stderr)  # fmt: skip
                raise SystemExit(2)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import yaml

    from agents.train import VALIDATION_SEEDS
    from crobot_gym.episodes import expand_names
    from crobot_gym.evaluation import evaluate
    from crobot_gym.plotting import controller_styles

    metrics = ("cost", "tracking_rms_deg", "force_rms")
    names = [Path(r).name for r in args.runs]
    bases = [args.baseline[i] if i < len(args.baseline) else None for i in range(len(names))]
    styles = controller_styles(names + [b for b in bases if b])  # each policy and base in its colour of every figure
    fig, axes = plt.subplots(1, len(metrics), figsize=(12, 3.6), layout="constrained")
    for i, run in enumerate(args.runs):
        rows = list(csv.DictReader(open(Path(run) / "evaluations.csv")))
        steps = np.array([float(r["timesteps"]) for r in rows])
        cfg = yaml.safe_load((Path(run) / "config.yml").read_text())
        base = args.baseline[i] if i < len(args.baseline) else cfg["wrapper"]["base"]
        recs = evaluate([base], expand_names([cfg["env_kwargs"]["scenario"]]), VALIDATION_SEEDS).records
        base_vals = {"cost": np.mean([r["cost"] for r in recs])}
        for m in metrics[1:]:
            base_vals[m] = np.mean([r[m] for r in recs])
        color = styles[names[i]]["color"]
        for ax, m in zip(axes, metrics):
            ax.plot(steps, [float(r[m]) for r in rows], "-o", ms=3, color=color, label=names[i])
            ax.axhline(base_vals[m], color=styles.get(base, {"color": color})["color"], ls="--", lw=1.2, label=f"{base} (base)")
            print(f"{Path(run).name}: {m} base {base_vals[m]:.4g}, first {float(rows[0][m]):.4g}, last {float(rows[-1][m]):.4g}")
    for ax, m in zip(axes, metrics):
        ax.set(xlabel="environment steps", title=f"validation {m}")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.suptitle(f"validation on the training family, seeds {', '.join(map(str, VALIDATION_SEEDS))} (analytic backend)")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4, frameon=False)
    fig.savefig(args.out, dpi=100)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
