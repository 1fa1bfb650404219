"""``crobot-eval``: score controllers and policies on scenarios and seeds, one path for all."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from crobot_gym.evaluation import BACKENDS, evaluate, format_table, get_policy_factory, list_policies, summarize
from crobot_gym.metrics import METRICS
from crobot_gym.scenarios import get_scenario, list_scenarios

TABLE_METRICS = ["tracking_rms_deg", "tracking_final_deg", "force_rms", "force_max", "normal_force_rms_N",
                 "torque_rms", "chattering", "return", "compute_us_per_step"]  # fmt: skip
DEFAULT_CONTROLLERS = ["adaptive_vsc", "fixed_vsc", "computed_torque", "pd_gravity"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crobot-eval",
        description="Run controllers x scenarios x seeds on ConstrainedArm-v0, print a table of the "
        "metrics (mean ± std over seeds) and write metrics.json, metrics.csv and figures. With no "
        "options: every baseline on the paper scenario, figures in results/paper.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--controller", "-c", action="append", metavar="NAME",
                   help="controller or policy to evaluate (repeatable); default: every baseline "
                   f"({', '.join(DEFAULT_CONTROLLERS)}). See --list.")
    p.add_argument("--scenario", "-s", action="append", metavar="NAME",
                   help="scenario (repeatable); default: paper. See --list.")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds per pair: seeds 0..N-1")
    p.add_argument("--seed-start", type=int, default=0, help="first seed")
    p.add_argument("--backend", "-b", action="append", choices=list(BACKENDS),
                   help="simulation backend (repeatable, for a side-by-side table): analytic (exact "
                   "model), mujoco (MuJoCo, bilateral equality), mujoco_contact (MuJoCo, drum contact); "
                   "default: analytic")
    p.add_argument("--duration", type=float, default=None, help="override the episode length [s]")
    p.add_argument("--out", default=None, help="output folder (default: results/<first scenario>)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the known controllers and scenarios and exit")
    return p


def _write(out: Path, records: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(records, indent=1))
    if records:
        with open(out / "metrics.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(records[0]))
            w.writeheader()
            w.writerows(records)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        print("controllers/policies:", ", ".join(list_policies()))
        print("scenarios:", ", ".join(list_scenarios()))
        return 0
    controllers = args.controller or DEFAULT_CONTROLLERS
    scenarios = args.scenario or ["paper"]
    if args.seeds < 1:
        print("crobot-eval: --seeds must be at least 1", file=sys.stderr)
        return 2
    try:
        factories = {name: get_policy_factory(name) for name in controllers}
        for s in scenarios:
            get_scenario(s)
    except ValueError as exc:
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    out = Path(args.out or f"results/{scenarios[0]}")
    env_kwargs = {} if args.duration is None else {"duration": args.duration}

    backends = args.backend or ["analytic"]
    total = len(controllers) * len(scenarios) * args.seeds * len(backends)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)
    done: list[dict] = []

    def on_record(rec):
        done.append(rec)
        if bar is not None:
            bar.set_postfix_str(f"{rec['controller']}/{rec['scenario']}/seed {rec['seed']}")
            bar.update(1)

    t0 = time.perf_counter()
    try:
        result = evaluate(factories, scenarios, seeds, backend=backends, env_kwargs=env_kwargs,
                          keep_rollouts=not args.no_figures, on_record=on_record)  # fmt: skip
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        _write(out, done)
        print(f"\ninterrupted: {len(done)} of {total} episodes saved to {out}/metrics.json", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    _write(out, result.records)
    rows = summarize(result.records, [*METRICS, "compute_us_per_step"])
    print(format_table(rows, TABLE_METRICS))
    for row in rows:
        if row["terminated"]:
            print(f"note: {row['controller']} on {row['scenario']} ({row['backend']}): "
                  f"{row['terminated']} of {row['n']} episodes terminated early")
    written = [out / "metrics.json", out / "metrics.csv"]
    if not args.no_figures:
        from crobot_gym.plotting import paper_figures

        for b in backends:
            for scenario in scenarios:
                rollouts = {c: result.rollouts[(c, scenario, seeds[0], b)] for c in controllers}
                prefix = scenario if b == "analytic" else f"{scenario}_{b}"
                written += paper_figures(rollouts, out, scenario=prefix)
    print(f"\n{total} episodes in {elapsed:.1f} s; wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
