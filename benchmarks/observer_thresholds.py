"""The observer gate's deployment thresholds, chosen on the train family (docs/residual-rl.md).

    python benchmarks/observer_thresholds.py                      # the study's observer runs, the default grid
    python benchmarks/observer_thresholds.py --grid 0.3,1,1.5 --episodes 4
    python benchmarks/observer_thresholds.py --policy agents/shipped/residual_computed_torque   # any policy folder

The observer-gated residual (``agents.residual.ObserverGate``) opens where the nominal model's
one-step innovations exceed ``accel`` [rad/s^2] and ``force`` [N/m]. The study trains it with
both at 0.3. This script runs every training seed's best actor (from ``benchmarks/rl_study.yml``'s
runs) under the gate ``observer:x,x`` for each ``x`` of the grid, and the base alone, on the
*train* family's members at episode seeds 100.. (not the validation's 0 and 1, nor a seeded
first reset; a run's ~500 unseeded resets hit one of ten such seeds with odds of about 1 in
200); ``--policy PATH`` (repeatable) runs those policy folders instead, each under the
observer gate, its base from its ``residual.yml`` (``--family wall:train`` for a wall policy).
It prints, per member, the mean episode cost and force error RMS over seeds x episodes, and
picks the smallest ``x`` at which no member's cost is above the base's and the fewest members'
force error RMS is (none, where that can be had: then neither is above the base's anywhere).
Nothing here sees the test family.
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
    from crobot_gym.episodes import expand_names
    from crobot_gym.evaluation import evaluate, get_policy_factory

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(ROOT / "benchmarks" / "rl_study.yml"))
    p.add_argument("--method", default="residual_ppo_regressor_adaptive_observer", help="the observer-gated method's runs")
    p.add_argument("--grid", default="0.3,0.6,1,1.5,2,3", help="thresholds x of the gate observer:x,x (default: %(default)s)")
    p.add_argument("--episodes", type=int, default=10, help="train-family episodes per member (seeds 100..; default 10)")
    p.add_argument("--family", default="train", help="the training family to choose on (default: train; wall:train for the wall)")
    p.add_argument("--policy", action="append", default=None, metavar="PATH",
                   help="policy folders to gate (residual.yml and an actor) instead of the study's runs; one base for all")
    args = p.parse_args(argv)
    if args.policy:
        import yaml

        from agents.policies import locate

        located = [locate(path) for path in args.policy]
        runs = [actor.parent for actor, _ in located]
        actors = {run: actor for run, (actor, _) in zip(runs, located)}
        bases = {yaml.safe_load(cfg_path.read_text())["base"] for _, cfg_path in located}
        if len(bases) != 1:
            raise SystemExit(f"--policy folders must share one base, got {sorted(map(str, bases))}")
        base = bases.pop()
    else:
        cfg = load_config(Path(args.config))
        runs = seed_runs(cfg, args.method)
        if not runs:
            raise SystemExit(f"no finished runs of {args.method} under {cfg['runs']}: train them first (rl_study.py --train)")
        actors = {run: run / "best_actor.safetensors" for run in runs}
        base = base_of(cfg["methods"][args.method])
    grid = [float(x) for x in args.grid.split(",")]
    policies = {base: get_policy_factory(base)}
    if args.policy:  # the policies with the gate they record (none for an ungated one), for comparison
        for run in runs:
            policies[f"recorded/{run.name}"] = functools.partial(build_policy, str(actors[run]))
    for x in grid:
        gate = gate_config(ObserverGate(accel=x, force=x))
        for run in runs:
            policies[f"{x:g}/{run.name}"] = functools.partial(build_policy, str(actors[run]), deploy_gate=gate)
    members = expand_names([args.family])
    t0 = time.perf_counter()
    records = evaluate(policies, members, range(100, 100 + args.episodes)).records
    print(f"{len(runs)} seeds x {len(grid)} thresholds x {len(members)} members x {args.episodes} episodes "
          f"in {time.perf_counter() - t0:.0f} s\n")  # fmt: skip

    def mean(key, sel, member):
        return float(np.mean([r[key] for r in records if sel(r["controller"]) and r["scenario"] == member]))

    head = "| gate x | " + " | ".join(f"{m}: cost / force RMS" for m in members) + " |"
    print(head + "\n" + "|---" * (len(members) + 1) + "|")
    ref = {m: (mean("cost", lambda c: c == base, m), mean("force_rms", lambda c: c == base, m)) for m in members}
    print(f"| {base} (base) | " + " | ".join(f"{c:.4g} / {f:.4g}" for c, f in ref.values()) + " |")
    candidates = []
    if args.policy:
        sel = lambda c: c.startswith("recorded/")  # noqa: E731
        print("| as recorded (no gate for an ungated policy) | " + " | ".join(f"{mean('cost', sel, m):.4g} / {mean('force_rms', sel, m):.4g}" for m in members) + " |")
    for x in grid:
        sel = lambda c, x=x: c.startswith(f"{x:g}/")  # noqa: E731
        vals = {m: (mean("cost", sel, m), mean("force_rms", sel, m)) for m in members}
        print(f"| {x:g} | " + " | ".join(f"{c:.4g} / {f:.4g}" for c, f in vals.values()) + " |")
        if all(vals[m][0] <= ref[m][0] for m in members):
            candidates.append((sum(vals[m][1] > ref[m][1] for m in members), x, [m for m in members if vals[m][1] > ref[m][1]]))
    if not candidates:
        print("\nno x keeps every member's cost at or below the base's")
        return 0
    worse, chosen, which = min(candidates)
    print(f"\nchosen: x = {chosen:g} (gate observer:{chosen:g},{chosen:g}), the smallest x at which no member's cost is above "
          f"the base's and the fewest members' force error RMS is ({worse} of {len(members)}"
          f"{': ' + ', '.join(which) if which else ''})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
