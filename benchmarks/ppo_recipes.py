"""PPO recipes compared by wall-clock time: validation cost against seconds and against steps.

    python benchmarks/ppo_recipes.py --train          # train what is missing (5 seeds a recipe), then draw
    python benchmarks/ppo_recipes.py                  # draw from the runs that exist
    python benchmarks/ppo_recipes.py --out /tmp/r.png --target 38.12 --budget 150

Each recipe of ``benchmarks/ppo_recipes.yml`` is a ``crobot-train`` command line (a hyperparameter
file) trained on the config's seeds into ``<runs>/<recipe>/seed_<s>/`` with ``workers`` processes
at once (two: torch on one thread, each run has a core). Every validation of a run
(``evaluations.csv``: the training family at the validation seeds) records its steps and its
training wall time, the validations' own time excluded (``wall_s``).

The training time of a run excludes its validations (8 episodes of 5 s each, a few seconds at
every ``--eval-freq`` steps; a user sets how often), so the table also gives each run's whole
wall time, validations and checkpoints included (``training_time.txt``).

The figure draws, for each recipe, the validation cost of the best model so far (what the run
would ship if stopped there: ``best_actor.safetensors``) against wall-clock seconds and against
environment steps, the mean over seeds with its 95% bootstrap band. The table gives, per recipe,
the seconds each seed took to reach ``--target`` (the shipped policy's validation cost) and the
best cost within ``--budget`` seconds, with the mean over seeds and its 95% t interval.

With no finished run it prints why and exits 2, writing nothing: it never replaces a figure by
an empty one.
"""

from __future__ import annotations

import argparse
import csv
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def load_config(path: Path) -> dict:
    cfg = yaml.safe_load(Path(path).read_text())
    if not isinstance(cfg, dict) or not isinstance(cfg.get("recipes"), dict) or "runs" not in cfg or "seeds" not in cfg:
        raise SystemExit(f"{path}: needs runs, seeds and recipes (see benchmarks/ppo_recipes.yml)")
    return cfg


def train_missing(cfg: dict) -> None:
    for name, spec in cfg["recipes"].items():
        cmd = ["crobot-train", *shlex.split(spec["args"]), "--seeds", str(cfg["seeds"]), "--out", f"{cfg['runs']}/{name}",
               "--workers", str(spec.get("workers", 1)), "--no-progress", "--trust-pickle"]  # fmt: skip
        print("$", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)


def read_run(run: Path) -> dict[str, np.ndarray]:
    """A run's validations: ``steps``, ``wall_s``, ``cost`` and ``best`` (the lowest cost so far),
    and ``elapsed``, the seconds of the whole run with its validations (NaN if not recorded)."""
    rows = list(csv.DictReader(open(run / "evaluations.csv")))
    if not rows or "wall_s" not in rows[0]:
        raise ValueError(f"{run}/evaluations.csv has no wall_s column (a run from before it was recorded)")
    cost = np.array([float(r["cost"]) for r in rows])
    elapsed = float("nan")  # the whole learn(), validations and checkpoints included (training_time.txt)
    log = run / "training_time.txt"
    if log.is_file() and log.read_text().split():
        elapsed = float(log.read_text().splitlines()[-1].split(" in ")[1].split()[0])
    return {"steps": np.array([float(r["timesteps"]) for r in rows]), "wall_s": np.array([float(r["wall_s"]) for r in rows]),
            "cost": cost, "best": np.minimum.accumulate(cost), "elapsed": elapsed}  # fmt: skip


def finished_runs(cfg: dict, name: str) -> list[Path]:
    from agents.train import parse_seeds

    folder = Path(cfg["runs"]) / name
    return [folder / f"seed_{s}" for s in parse_seeds(str(cfg["seeds"])) if (folder / f"seed_{s}" / "final_actor.safetensors").is_file()]


def on_grid(curves: list[dict], key: str, grid: np.ndarray) -> np.ndarray:
    """Each seed's best-so-far cost at each grid point of ``key`` (NaN before its first validation)."""
    out = np.full((len(curves), len(grid)), np.nan)
    for i, c in enumerate(curves):
        idx = np.searchsorted(c[key], grid, side="right") - 1
        ok = idx >= 0
        out[i, ok] = c["best"][idx[ok]]
    return out


def reach_time(c: dict, target: float) -> float:
    """Seconds of training until a validation first reached ``target`` (inf if none did)."""
    hit = np.nonzero(c["best"] <= target)[0]
    return float(c["wall_s"][hit[0]]) if len(hit) else float("inf")


def best_within(c: dict, budget: float) -> float:
    """The best validation cost recorded within ``budget`` seconds of training (inf if none)."""
    ok = c["wall_s"] <= budget
    return float(c["best"][ok][-1]) if ok.any() else float("inf")


def summary_table(curves: dict[str, list[dict]], target: float, budget: float) -> str:
    from crobot_gym.evaluation.statistics import confidence_halfwidth

    lines = [f"| recipe | seeds | seconds to reach cost {target:g}, per seed | best cost within {budget:g} s, per seed "
             f"| mean best within {budget:g} s [95% CI] | steps in {budget:g} s (median) | training s of the whole run "
             f"(median) | the whole run with its validations, s (median) |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, cs in curves.items():
        reach = [reach_time(c, target) for c in cs]
        best = np.array([best_within(c, budget) for c in cs])
        steps = [float(np.interp(budget, c["wall_s"], c["steps"], right=np.nan)) for c in cs]
        hw = confidence_halfwidth(best) if np.isfinite(best).all() else float("nan")
        fmt_reach = ", ".join("never" if not np.isfinite(t) else f"{t:.0f}" for t in reach)
        fmt_steps = "beyond the run" if np.isnan(steps).any() else f"{np.median(steps) / 1e6:.2f}M"
        lines.append(f"| {name} | {len(cs)} | {fmt_reach} | {', '.join(f'{b:.1f}' for b in best)} | "
                     f"{best.mean():.1f} [{best.mean() - hw:.1f}, {best.mean() + hw:.1f}] | {fmt_steps} | "
                     f"{np.median([c['wall_s'][-1] for c in cs]):.0f} | {np.median([c['elapsed'] for c in cs]):.0f} |")  # fmt: skip
    return "\n".join(lines)


def figure(curves: dict[str, list[dict]], target: float, budget: float, out: Path, labels: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crobot_gym.evaluation.aggregate import learning_band

    labels = labels or {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained", sharey=True)
    for k, (name, cs) in enumerate(curves.items()):
        color = f"C{k}"
        for ax, key, label in ((axes[0], "wall_s", "training wall time [s]"), (axes[1], "steps", "environment steps")):
            top = min(c[key][-1] for c in cs)
            grid = np.linspace(0, top, 200)
            vals = on_grid(cs, key, grid)
            keep = ~np.isnan(vals).any(axis=0)
            mean, lo, hi = learning_band(list(vals[:, keep]))
            ax.plot(grid[keep], mean, color=color, label=f"{labels.get(name, name)} ({len(cs)} seeds)")
            ax.fill_between(grid[keep], lo, hi, color=color, alpha=0.25, lw=0)
            ax.set_xlabel(label)
    axes[0].axvline(budget, color="k", ls=":", lw=1, label=f"{budget:g} s")
    for ax in axes:
        ax.axhline(target, color="k", ls="--", lw=1, label=f"shipped policy's validation cost ({target:g})")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("validation cost of the best model so far")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=2, frameon=False, fontsize=8)
    fig.suptitle("residual PPO on adaptive_vsc, train family: mean over seeds, 95% bootstrap band")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(ROOT / "benchmarks" / "ppo_recipes.yml"))
    p.add_argument("--train", action="store_true", help="train the missing seeds of every recipe first")
    p.add_argument("--target", type=float, default=38.12, help="validation cost to reach (default: the shipped policy's, 38.12)")
    p.add_argument("--budget", type=float, default=150.0, help="training seconds for the 'best within' column (default: 150)")
    p.add_argument("--out", default=str(ROOT / "docs" / "figures" / "ppo_recipes.png"))
    args = p.parse_args(argv)
    cfg = load_config(Path(args.config))
    if args.train:
        train_missing(cfg)
    curves, missing = {}, []
    for name in cfg["recipes"]:
        runs = finished_runs(cfg, name)
        if runs:
            curves[name] = [read_run(r) for r in runs]
        else:
            missing.append(name)
    if missing:
        print(f"ppo_recipes: no finished runs of {', '.join(missing)} under {cfg['runs']}; train them first "
              f"(python benchmarks/ppo_recipes.py --train). Nothing written.", file=sys.stderr)  # fmt: skip
        return 2
    print(summary_table(curves, args.target, args.budget))
    figure(curves, args.target, args.budget, Path(args.out), {n: r.get("label", n) for n, r in cfg["recipes"].items()})
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
