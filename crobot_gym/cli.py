"""``crobot-eval``: score controllers and policies on scenarios and seeds, one path for all."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

from gymnasium.error import DependencyNotInstalled

from crobot_gym.evaluation import (
    BACKENDS,
    ENGINES,
    default_policies,
    evaluate,
    format_table,
    get_policy_factory,
    leaderboard,
    list_policies,
    load_policy_path,
    summarize,
)  # fmt: skip
from crobot_gym.metrics import METRICS
from crobot_gym.scenarios import expand_names, list_families, list_scenarios

TABLE_METRICS = ["tracking_rms_deg", "tracking_final_deg", "force_rms", "force_max", "normal_force_rms_N",
                 "torque_rms", "chattering", "return", "compute_us_per_step"]  # fmt: skip


def default_controllers() -> list[str]:
    """Every registered controller and shipped policy, in the order their factories rank them
    (the paper's first: see :func:`crobot_gym.evaluation.default_policies`)."""
    return default_policies()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crobot-eval",
        description="Run controllers x scenarios x seeds x backends on ConstrainedArm-v0, print a "
        "table of the metrics (mean ± 95% confidence interval over seeds) and write metrics.json, "
        "metrics.csv, leaderboard.md and figures. With no options: every baseline and shipped "
        "policy on the paper scenario, figures in results/paper.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--controller", "-c", action="append", metavar="NAME",
                   help="controller or policy to evaluate (repeatable); default: every registered "
                   "baseline and shipped policy. See --list.")
    p.add_argument("--policy", "-p", action="append", metavar="PATH",
                   help="a trained policy folder (made by crobot-train), actor .safetensors or model zip, evaluated exactly like a "
                   "controller (repeatable); shipped ones are also registered names for --controller")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow --policy to load an SB3 model zip: it holds Python pickles, which run code when "
                   "loaded, so only for files you made or trust (crobot-train's best_actor.safetensors, weights "
                   "only, needs no such flag)")
    p.add_argument("--scenario", "-s", action="append", metavar="NAME",
                   help="scenario, family (all, train, test) or YAML scenario file (repeatable); "
                   "default: paper. See --list.")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds per pair: seeds START..START+N-1")
    p.add_argument("--seed-start", type=int, default=0, help="first seed (START)")
    p.add_argument("--backend", "-b", action="append", choices=list(BACKENDS),
                   help="simulation backend (repeatable, for a side-by-side table): analytic (exact "
                   "model), mujoco (MuJoCo, bilateral equality), mujoco_contact (MuJoCo, drum contact); "
                   "default: analytic")
    p.add_argument("--duration", type=float, default=None, help="override the episode length [s]")
    p.add_argument("--engine", choices=ENGINES, default="batched",
                   help="how episodes run: batched (every controller x scenario member x seed in one batched "
                   "env on the analytic backend, each controller on its own arms; MuJoCo one episode at a "
                   "time), serial (one episode at a time on the single env, in --workers processes), ray "
                   "(the batched jobs on a Ray cluster, see --ray)")
    p.add_argument("--workers", "-j", type=int, default=1, help="local processes to run jobs in")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run episodes on a Ray cluster at ADDRESS ('auto', 'ray://host:port', or "
                   "'local' to start one here with --workers CPUs); needs the ray extra")
    p.add_argument("--out", default=None, help="output folder (default: results/<first scenario>)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the known controllers, scenarios and families, and exit")
    return p


def safe_name(name) -> str:
    """A file-name part from a scenario or controller name: no separators, no ``..``, nothing
    outside ``[A-Za-z0-9_.-]``, so a path built from it stays in its folder."""
    text = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name)).strip("._")
    return text or "unnamed"


def _strict(value):
    """JSON's ``null`` for undefined (non-finite) numbers: ``metrics.json`` stays strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename, so
    an interrupted write never leaves a half-written file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write(out: Path, records: list[dict]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    clean = [{k: _strict(v) for k, v in r.items()} for r in records]
    _atomic_write(out / "metrics.json", json.dumps(clean, indent=1, allow_nan=False))
    if clean:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(clean[0]))
        w.writeheader()
        w.writerows(clean)
        _atomic_write(out / "metrics.csv", buf.getvalue())


def _check_out(out: Path) -> str | None:
    """Why ``out`` cannot take the results, or None: checked before any episode runs."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".crobot-eval-check"):
            pass
    except OSError as exc:
        return f"cannot write the results to --out {out} ({exc.strerror or exc}); choose a folder you can write to."
    return None


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def _resolve_scenarios(values: list[str]) -> list:
    from crobot_gym.scenario_io import load_scenario

    out: list = []
    for v in values:
        if v.endswith((".yaml", ".yml")) or os.sep in v:
            out.append(load_scenario(v))
        else:
            out += [n for n in expand_names([v]) if n not in out]
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        print("controllers/policies:", ", ".join(list_policies()))
        print("scenarios:", ", ".join(list_scenarios()))
        for fam, members in list_families().items():
            print(f"family {fam}:", ", ".join(members))
        return 0
    controllers = args.controller or ([] if args.policy else default_controllers())
    if args.seeds < 1 or args.workers < 1:
        print("crobot-eval: --seeds and --workers must be at least 1", file=sys.stderr)
        return 2
    if args.seed_start < 0:
        print(f"crobot-eval: --seed-start must be >= 0 (seeds are non-negative integers), got {args.seed_start}", file=sys.stderr)
        return 2
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"crobot-eval: --duration must be a positive number of seconds, got {args.duration}", file=sys.stderr)
        return 2
    try:
        policies = {name: get_policy_factory(name) for name in controllers}
        for path in args.policy or []:
            name, factory = load_policy_path(path, trust_pickle=args.trust_pickle)
            policies[name] = factory
        controllers = list(policies)
        scenarios = _resolve_scenarios(args.scenario or ["paper"])
        from crobot_gym.envs.task import make_task

        for sc in scenarios:  # every scenario builds with these options, before any episode runs
            make_task(sc, **({} if args.duration is None else {"duration": args.duration}))
    except (ValueError, OSError) as exc:
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    names = [s if isinstance(s, str) else s.name for s in scenarios]
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    backends = args.backend or ["analytic"]
    out = Path(args.out or f"results/{safe_name((args.scenario or ['paper'])[0])}")
    problem = _check_out(out)
    if problem:
        print(f"crobot-eval: {problem}", file=sys.stderr)
        return 2
    env_kwargs = {} if args.duration is None else {"duration": args.duration}

    total = len(controllers) * len(scenarios) * args.seeds * len(backends)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="episodes", unit="ep", file=sys.stderr)
    done: list[dict] = []

    def on_record(rec):
        done.append(rec)
        if bar is not None:
            bar.set_postfix_str(f"{rec['controller']}/{rec['scenario']}/{rec['backend']}/seed {rec['seed']}")
            bar.update(1)

    t0 = time.perf_counter()
    # SIGTERM (a scheduler, timeout) ends the run like Ctrl-C: what is done is saved.
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        result = evaluate(policies, scenarios, seeds, backend=backends, env_kwargs=env_kwargs,
                          keep_rollouts=False if args.no_figures else "first_seed", on_record=on_record,
                          engine=args.engine, workers=args.workers, ray_address=args.ray)  # fmt: skip
    except DependencyNotInstalled as exc:  # --ray without Ray, MuJoCo without mujoco
        print(f"crobot-eval: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        _write(out, done)
        print(f"\ninterrupted: {len(done)} of {total} episodes saved to {out}/metrics.json", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    _write(out, result.records)
    rows = summarize(result.records, [*METRICS, "compute_us_per_step"])
    (out / "leaderboard.md").write_text(leaderboard(rows) + f"\nMeasured with: crobot-eval {' '.join(argv if argv is not None else sys.argv[1:])}\n")
    print(format_table(rows, TABLE_METRICS))
    if args.seeds > 1:
        print("(mean ± 95% confidence interval over seeds)")
    for row in rows:
        if row["terminated"]:
            print(f"note: {row['controller']} on {row['scenario']} ({row['backend']}): "
                  f"{row['terminated']} of {row['n']} episodes terminated early")  # fmt: skip
    written = [out / "metrics.json", out / "metrics.csv", out / "leaderboard.md"]
    if not args.no_figures:
        from crobot_gym.plotting import paper_figures, summary_figure

        for b in backends:
            for scenario in names:
                rollouts = {c: result.rollouts[(c, scenario, seeds[0], b)] for c in controllers}
                prefix = safe_name(scenario if b == "analytic" else f"{scenario}_{b}")
                written += paper_figures(rollouts, out, scenario=prefix)
        if len(names) > 1 or len(backends) > 1:
            written.append(summary_figure(rows, ["tracking_rms_deg", "force_rms", "cost"], out / "summary.png"))
    shown = written if len(written) <= 8 else [*written[:3], f"... ({len(written)} files)"]
    print(f"\n{total} episodes in {elapsed:.1f} s; wrote " + ", ".join(str(p) for p in shown))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
