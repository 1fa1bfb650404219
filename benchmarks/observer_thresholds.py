"""The observer gate's deployment thresholds, chosen on the train family (docs/residual-rl.md).

    python benchmarks/observer_thresholds.py                      # the study's observer runs, the default grid
    python benchmarks/observer_thresholds.py --grid 0.3,1,1.5 --episodes 4

The observer-gated residual (``agents.residual.ObserverGate``) opens where the nominal model's
one-step innovations exceed ``accel`` [rad/s^2] and ``force`` [N/m]. The study trains it with
both at 0.3. This script runs every training seed's best actor (from ``benchmarks/rl_study.yml``'s
runs) under the gate ``observer:x,x`` for each ``x`` of the grid, and the base alone, on the
*train* family's members at episode seeds 100.. (not the validation's 0 and 1, nor a seeded
first reset; a run's ~500 unseeded resets hit one of ten such seeds with odds of about 1 in
200). It prints, per member, the mean
episode cost and force error RMS over seeds x episodes, and picks the smallest ``x`` at which,
on every member, neither is above the base's. Nothing here sees the test family.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    from rl_study import base_of, load_config, seed_runs

    from agents.policies import build_policy
    from agents.residual import ObserverGate, gate_config
    from crobot_gym.evaluation import evaluate, get_policy_factory
    from crobot_gym.scenarios import expand_names

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(ROOT / "benchmarks" / "rl_study.yml"))
    p.add_argument("--method", default="residual_ppo_regressor_adaptive_observer", help="the observer-gated method's runs")
    p.add_argument("--grid", default="0.3,0.6,1,1.5,2,3", help="thresholds x of the gate observer:x,x (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=10, help="train-family episodes per member (seeds 100..; default 10)")
    args = p.parse_args(argv)
    cfg = load_config(Path(args.config))
    runs = seed_runs(cfg, args.method)
    if not runs:
        raise SystemExit(f"no finished runs of {args.method} under {cfg['runs']}: train them first (rl_study.py --train)")
    base = base_of(cfg["methods"][args.method])
    grid = [float(x) for x in args.grid.split(",")]
    policies = {base: get_policy_factory(base)}
    for x in grid:
        gate = gate_config(ObserverGate(accel=x, force=x))
        for run in runs:
            policies[f"{x:g}/{run.name}"] = functools.partial(build_policy, str(run / "best_actor.safetensors"), deploy_gate=gate)
    members = expand_names(["train"])
    t0 = time.perf_counter()
    records = evaluate(policies, members, range(100, 100 + args.episodes)).records
    print(f"{len(runs)} seeds x {len(grid)} thresholds x {len(members)} members x {args.episodes} episodes "
          f"in {time.perf_counter() - t0:.0f} s\n")  # fmt: skip

    def mean(key, sel, member):
        return float(np.mean([(-r["return"] if key == "cost" else r[key]) for r in records if sel(r["controller"]) and r["scenario"] == member]))

    head = "| gate x | " + " | ".join(f"{m}: cost / force RMS" for m in members) + " |"
    print(head + "\n" + "|---" * (len(members) + 1) + "|")
    ref = {m: (mean("cost", lambda c: c == base, m), mean("force_rms", lambda c: c == base, m)) for m in members}
    print(f"| {base} (base) | " + " | ".join(f"{c:.4g} / {f:.4g}" for c, f in ref.values()) + " |")
    chosen = None
    for x in grid:
        sel = lambda c, x=x: c.startswith(f"{x:g}/")  # noqa: E731
        vals = {m: (mean("cost", sel, m), mean("force_rms", sel, m)) for m in members}
        print(f"| {x:g} | " + " | ".join(f"{c:.4g} / {f:.4g}" for c, f in vals.values()) + " |")
        if chosen is None and all(vals[m][0] <= ref[m][0] and vals[m][1] <= ref[m][1] for m in members):
            chosen = x
    print(f"\nsmallest x with neither cost nor force error RMS above the base's on any member: "
          f"{'none' if chosen is None else f'{chosen:g} (gate observer:{chosen:g},{chosen:g})'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
