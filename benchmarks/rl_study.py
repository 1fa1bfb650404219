"""The RL study: every learned method over its training seeds, beside every scripted baseline,
judged on held-out tasks with IQM, mean and stratified bootstrap intervals (docs/rl-study.md).

    python benchmarks/rl_study.py --train                 # train what is missing, then evaluate
    python benchmarks/rl_study.py                         # evaluate the runs that exist
    python benchmarks/rl_study.py --config my_study.yml --out /tmp/study

The configuration (``benchmarks/rl_study.yml``) lists the methods as ``crobot-train``
arguments, the training seeds, the tasks and the episodes per task. ``--train`` runs
``crobot-train ... --seeds S --out <runs>/<method>`` for each method (a finished seed is skipped,
so an interrupted study continues where it stopped). The evaluation scores every seed's best
validation actor (``best_actor.safetensors``) and every baseline on the same episodes, and
writes into ``--out`` (default ``docs/``): ``rl-study.md`` (the tables, the training wall time and
transitions of each method, the command), ``rl-study.html`` (the same page, its tables sortable and
its figures inlined: it works offline) and ``figures/rl_*.png`` (interval estimates, probabilities of
improvement against each base, performance profiles, learning curves with their band over seeds).
"""

from __future__ import annotations

import argparse
import csv
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def load_config(path: Path) -> dict:
    cfg = yaml.safe_load(Path(path).read_text())
    missing = [k for k in ("seeds", "episodes", "tasks", "runs", "baselines", "methods") if k not in (cfg or {})]
    if missing:
        raise SystemExit(f"{path}: missing {', '.join(missing)} (see benchmarks/rl_study.yml)")
    return cfg


def train_missing(cfg: dict, workers: int | None = None) -> None:
    """Train every (method, seed) whose run is not finished, ``workers`` at once (default: the
    configuration's ``workers``, else 1), each one ``crobot-train ARGS --seeds S --out
    <runs>/<method>`` in its own process, its output in ``<runs>/<method>/seed_<s>.log``. A
    finished seed is skipped and an interrupted one resumed, so the same command continues."""
    from concurrent.futures import ThreadPoolExecutor

    from agents.train import parse_seeds

    workers = int(workers or cfg.get("workers") or 1)
    if workers < 1:
        raise SystemExit(f"workers must be at least 1, got {workers}")
    jobs = [(m, s) for m in cfg["methods"] for s in parse_seeds(str(cfg["seeds"]))
            if not (Path(cfg["runs"]) / m / f"seed_{s}" / "final_actor.safetensors").is_file()]
    print(f"rl_study: {len(jobs)} runs to train, {workers} at once", flush=True)
    t0 = time.perf_counter()

    def one(i_job):
        i, (method, seed) = i_job
        folder = Path(cfg["runs"]) / method
        folder.mkdir(parents=True, exist_ok=True)
        cmd = ["crobot-train", *shlex.split(cfg["methods"][method]), "--seeds", str(seed), "--out", str(folder),
               "--no-progress", "--trust-pickle"]  # fmt: skip
        print(f"[{i + 1}/{len(jobs)}] $ {shlex.join(cmd)}", flush=True)
        t = time.perf_counter()
        with open(folder / f"seed_{seed}.log", "a") as log:
            rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
        state = "finished" if rc == 0 else f"FAILED (exit {rc}, see {folder / f'seed_{seed}.log'})"
        print(f"[{i + 1}/{len(jobs)}] {method} seed {seed} {state} in {time.perf_counter() - t:.0f} s "
              f"({time.perf_counter() - t0:.0f} s since the start)", flush=True)  # fmt: skip
        return rc

    with ThreadPoolExecutor(max_workers=workers) as pool:
        codes = list(pool.map(one, enumerate(jobs)))
    if any(codes):
        raise SystemExit(f"rl_study: {sum(1 for c in codes if c)} of {len(jobs)} runs failed (their logs are named above)")


def seed_runs(cfg: dict, method: str) -> list[Path]:
    from agents.train import parse_seeds

    folder = Path(cfg["runs"]) / method
    # finished seeds only (final_actor is written when training ends): a seed still training has
    # a best_actor already, from a validation halfway
    return [folder / f"seed_{s}" for s in parse_seeds(str(cfg["seeds"]))
            if (folder / f"seed_{s}" / "best_actor.safetensors").is_file() and (folder / f"seed_{s}" / "final_actor.safetensors").is_file()]


def wall_time(run: Path) -> float:
    """Seconds of training recorded in a run's training_time.txt (summed over resumes)."""
    f = run / "training_time.txt"
    if not f.is_file():
        return float("nan")
    return sum(float(line.split(" s wall")[0].split(" in ")[-1]) for line in f.read_text().splitlines() if " s wall" in line)


def transitions(run: Path) -> float:
    """Environment steps a run trained, from its training_time.txt (the last line's total)."""
    f = run / "training_time.txt"
    lines = [line for line in f.read_text().splitlines() if " total)" in line] if f.is_file() else []
    try:
        return float(lines[-1].rsplit("(", 1)[1].split()[0])
    except (IndexError, ValueError):
        return float("nan")


def base_of(args: str) -> str | None:
    words = shlex.split(args)
    b = words[words.index("--base") + 1] if "--base" in words else "adaptive_vsc"
    return None if b == "none" else b


def deployed(cfg: dict) -> dict[str, dict]:
    """The study's deployed methods: ``{name: {"runs_of": method, "gate": "observer:A,F"}}``, a
    trained method's runs evaluated under another gate (``crobot-train --gate`` syntax)."""
    out = cfg.get("deployed") or {}
    for name, spec in out.items():
        if not isinstance(spec, dict) or spec.get("runs_of") not in cfg["methods"] or "gate" not in spec:
            raise SystemExit(f"deployed method {name!r} needs runs_of (one of the methods) and gate (see benchmarks/rl_study.yml)")
    return out


def method_args(cfg: dict) -> dict[str, str]:
    """Every method's crobot-train arguments, a deployed method's those of the runs it reuses."""
    return {**cfg["methods"], **{name: cfg["methods"][spec["runs_of"]] for name, spec in deployed(cfg).items()}}


def evaluate_all(cfg: dict, methods: dict[str, list[Path]]):
    import functools

    from agents.policies import build_policy
    from agents.train import parse_gate
    from crobot_gym.episodes import expand_names
    from crobot_gym.evaluation import evaluate, get_policy_factory, load_policy_path

    policies, groups = {}, {}
    for b in cfg["baselines"]:
        policies[b] = get_policy_factory(b)
        groups[b] = [b]
    gates = {name: parse_gate(spec["gate"]) for name, spec in deployed(cfg).items()}
    for method, runs in methods.items():
        groups[method] = []
        for run in runs:
            if method in gates:
                factory = functools.partial(build_policy, str(run / "best_actor.safetensors"), deploy_gate=gates[method])
            else:
                _, factory = load_policy_path(str(run / "best_actor.safetensors"))
            name = f"{method}/{run.name}"
            policies[name] = factory
            groups[method].append(name)
    tasks = expand_names(cfg["tasks"])
    t0 = time.perf_counter()
    records = evaluate(policies, tasks, range(int(cfg["episodes"])), workers=int(cfg.get("workers", 1))).records
    print(f"evaluated {len(records)} episodes in {time.perf_counter() - t0:.1f} s", flush=True)
    return records, groups, tasks


def paired_costs(records: list[dict], groups: dict, cfg: dict, tasks: list[str]) -> dict:
    """Each residual method against its own base, task by task: ``{(method, task): row}``, a row
    holding the mean episode cost of both, the paired difference (method - base, the same
    episode seeds, every training seed) with its 95% Student-t half-width, the best scripted
    baseline there (mean and 95% half-width over its episodes) and the mean force error RMS of
    method and base."""
    from crobot_gym.evaluation import confidence_halfwidth

    cost = {(r["controller"], r["scenario"], r["seed"]): r["cost"] for r in records}
    force = {(r["controller"], r["scenario"], r["seed"]): r["force_rms"] for r in records}
    out = {}
    for method, args in method_args(cfg).items():
        base = base_of(args)
        if base is None or not groups.get(method):
            continue
        for task in tasks:
            pairs = [(name, seed) for name in groups[method] for (c, sc, seed) in cost if c == name and sc == task and (base, task, seed) in cost]
            if not pairs:
                continue
            m = np.array([cost[(n, task, e)] for n, e in pairs])
            b = np.array([cost[(base, task, e)] for _, e in pairs])
            d = m - b
            best_name, best_mean, best_hw = None, np.inf, 0.0
            for bl in cfg["baselines"]:
                vals = np.array([v for (c, sc, _), v in cost.items() if c == bl and sc == task])
                if len(vals) and vals.mean() < best_mean:
                    best_name, best_mean, best_hw = bl, vals.mean(), confidence_halfwidth(vals)
            out[(method, task)] = {
                "base": base, "method": m.mean(), "base_cost": b.mean(), "diff": d.mean(), "hw": confidence_halfwidth(d),
                "best": best_name, "best_mean": best_mean, "best_hw": best_hw,
                "force": np.mean([force[(n, task, e)] for n, e in pairs]), "base_force": np.mean([force[(base, task, e)] for _, e in pairs]),
            }  # fmt: skip
    return out


def verdict(row: dict) -> str:
    """``worse``, ``better`` or ``same`` against the base: the paired interval above, below or
    around 0 (to 1e-9 of the base's cost: identical episodes averaged differ in the last bits)."""
    tol = 1e-9 * abs(row["base_cost"])
    return "worse" if row["diff"] - row["hw"] > tol else "better" if row["diff"] + row["hw"] < -tol else "same"


def harm_table(paired: dict) -> str:
    """The "do no harm" table of :func:`paired_costs`: whether the method is worse than its base
    (the whole interval above 0) and whether it is within the best scripted baseline's interval
    or below it."""
    rows = ["| method | task | base | method cost | base cost | method - base [95% CI] | worse? | best scripted (cost ± CI) "
            "| vs best | force RMS, method / base |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for (method, task), r in paired.items():
        tol = 1e-9 * abs(r["best_mean"])  # equal episodes averaged over 50 and 10 runs differ in the last bits
        vs = "better" if r["method"] < r["best_mean"] - r["best_hw"] - tol else "within" if r["method"] <= r["best_mean"] + r["best_hw"] + tol else "worse"
        d, hw = r["diff"], r["hw"]
        rows.append(f"| {method} | {task} | {r['base']} | {r['method']:.4g} | {r['base_cost']:.4g} | {d:+.3g} [{d - hw:+.3g}, {d + hw:+.3g}] "
                    f"| {'**yes**' if verdict(r) == 'worse' else 'no'} | {r['best']} {r['best_mean']:.4g} ± {r['best_hw']:.3g} | {vs} | "
                    f"{r['force']:.3g} / {r['base_force']:.3g} |")  # fmt: skip
    return "\n".join(rows)


#: The members on which the study asks every residual to beat its base (issue 23).
HARD_MEMBERS = ("test_medium", "test_hard")


def summary_table(methods: dict, cfg: dict, est_test: dict, est_paper: dict, probs: dict, paired: dict,
                  records: list[dict], groups: dict) -> str:  # fmt: skip
    """One row per learned method: its algorithm and base, transitions and median training wall
    time per seed, IQM cost on the test family and the paper scenario, the probability of
    improvement over its base on the test family, how it does against its base on
    :data:`HARD_MEMBERS` (paired intervals), and how many of its episodes ended early."""
    all_args = method_args(cfg)
    rows = ["| method | base | transitions | training [s] | test family IQM | paper IQM | P(better than base) | "
            + " / ".join(HARD_MEMBERS) + " vs base | ended early |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    names = {name: m for m, members in groups.items() for name in members}
    ended, episodes = {}, {}
    for r in records:
        m = names.get(r["controller"])
        episodes[m] = episodes.get(m, 0) + 1
        ended[m] = ended.get(m, 0) + bool(r["terminated"])

    def iqm(est, m):
        if m not in est:
            return "-"
        p, lo, hi = est[m]["iqm"]
        return f"{p:.3g} [{lo:.3g}, {hi:.3g}]"

    for m, runs in methods.items():
        base = base_of(all_args[m])
        pr = probs.get((m, base))
        hard = " / ".join(verdict(paired[(m, t)]) if (m, t) in paired else "-" for t in HARD_MEMBERS)
        rows.append(f"| {m} | {base or '(none)'} | {np.median([transitions(x) for x in runs]):.3g} | "
                    f"{np.median([wall_time(x) for x in runs]):.0f} | {iqm(est_test, m)} | {iqm(est_paper, m)} | "
                    f"{'-' if pr is None else f'{pr[0]:.2f}'} | {hard if base else '-'} | {ended.get(m, 0)} of {episodes.get(m, 0)} |")  # fmt: skip
    return "\n".join(rows)


def learning_curves(runs: list[Path]) -> tuple[np.ndarray, list[np.ndarray]]:
    """The validation cost of each seed on the steps all seeds share."""
    tables = []
    for run in runs:
        rows = list(csv.DictReader(open(run / "evaluations.csv")))
        tables.append({int(float(r["timesteps"])): float(r["cost"]) for r in rows})
    steps = sorted(set.intersection(*(set(t) for t in tables))) if tables else []
    return np.array(steps), [np.array([t[s] for s in steps]) for t in tables]


def figures(out: Path, mats, est, probs, methods, cfg, reps: int = 2000) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from crobot_gym.evaluation.aggregate import learning_band, performance_profiles
    from crobot_gym.plotting import controller_styles

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)

    def finish(fig, ax, name):  # legend beside the data, grid, write, close
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8)
        ax.grid(alpha=0.3)
        fig.savefig(fig_dir / name, dpi=100)
        plt.close(fig)
        return fig_dir / name

    names = sorted(est, key=lambda m: est[m]["iqm"][0])
    colors = {m: st["color"] for m, st in controller_styles(names).items()}  # a baseline keeps its colour of every figure
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(10, 0.42 * len(names) + 1.4), sharey=True, layout="constrained")
    for ax, key in zip(axes, ("iqm", "mean")):
        for i, m in enumerate(names):
            p, lo, hi = est[m][key]
            ax.plot([lo, hi], [i, i], color=colors[m], lw=6, alpha=0.6, solid_capstyle="butt")
            ax.plot([p], [i], "|", color="k", ms=12)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"{key.upper() if key == 'iqm' else 'mean'} episode cost (lower is better)")
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(range(len(names)), names)
    axes[0].invert_yaxis()
    fig.suptitle(f"test family: 95% stratified bootstrap intervals over training seeds x {cfg['episodes']} episodes per member")
    paths.append(fig_dir / "rl_intervals.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    if probs:
        pairs = list(probs)
        fig, ax = plt.subplots(figsize=(8, 0.42 * len(pairs) + 1.4), layout="constrained")
        for i, (x, y) in enumerate(pairs):
            p, lo, hi = probs[(x, y)]
            ax.plot([lo, hi], [i, i], color=colors.get(x, "0.3"), lw=6, alpha=0.6, solid_capstyle="butt")
            ax.plot([p], [i], "|", color="k", ms=12)
        ax.axvline(0.5, color="0.5", ls="--", lw=1)
        ax.set_yticks(range(len(pairs)), [f"{x} < {y}" for x, y in pairs])
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.set_xlabel("P(an episode of X costs less than one of Y), 95% CI")
        ax.set_title("probability of improvement over each base, test family")
        paths.append(fig_dir / "rl_improvement.png")
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)

    allc = np.concatenate([m.ravel() for m in mats.values()])
    taus = np.logspace(np.log10(max(allc.min(), 1e-3)), np.log10(allc.max()), 60)
    prof, ci = performance_profiles(mats, taus, reps=reps)
    fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    for m in names:
        ax.plot(taus, prof[m], color=colors[m], label=m, lw=1.6)
        ax.fill_between(taus, ci[m][0], ci[m][1], color=colors[m], alpha=0.15)
    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set(xlabel="episode cost tau", ylabel="fraction of episodes with cost < tau", title="performance profiles, test family")
    paths.append(finish(fig, ax, "rl_profiles.png"))

    fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    for m, runs in methods.items():
        steps, curves = learning_curves(runs)
        if len(steps):
            mean, lo, hi = learning_band(curves, reps=reps)
            ax.plot(steps, mean, color=colors.get(m, "0.3"), label=f"{m} ({len(curves)} seeds)", lw=1.6)
            ax.fill_between(steps, lo, hi, color=colors.get(m, "0.3"), alpha=0.2)
    ax.set_yscale("log")
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set(xlabel="environment steps", ylabel="validation cost", title="learning curves: mean over seeds, 95% bootstrap band")
    paths.append(finish(fig, ax, "rl_learning_curves.png"))
    return paths


#: What the summary's columns mean (under its table in rl-study.md; the README quotes both).
SUMMARY_NOTE = ("IQM episode cost (lower is better) with its 95% stratified bootstrap interval over 5 training seeds x "
                "10 episodes per member; *P(better than base)*: the probability that an episode of the method costs "
                "less than one of its base, test family; the last column compares each residual with its own base "
                "episode by episode (paired 95% interval: better, same or worse); *ended early*: its episodes (every "
                "seed, test family and paper scenario) that a termination cut short; *training*: median wall time of "
                "a seed, two runs at once on this 2-core machine.")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=str(ROOT / "benchmarks" / "rl_study.yml"), help="the study (default: benchmarks/rl_study.yml)")
    p.add_argument("--train", action="store_true", help="train the methods' missing seeds first")
    p.add_argument("--out", default=str(ROOT / "docs"), help="where rl-study.md and figures/rl_*.png go (default: docs/)")
    p.add_argument("--workers", type=int, default=None,
                   help="with --train: runs trained at once, one process each (default: the configuration's workers)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default: 2000)")
    p.add_argument("--force", action="store_true",
                   help="write rl-study.md even when methods or seeds of the study are missing (it is refused then, so "
                   "that a page made from every run is never replaced by one made from fewer)")
    args = p.parse_args(argv)
    cfg = load_config(Path(args.config))
    if args.train:
        train_missing(cfg, args.workers)
    from crobot_gym.evaluation.aggregate import (
        estimates_table,
        improvement_table,
        interval_estimates,
        probability_of_improvement,
        score_matrices,
    )  # fmt: skip

    methods = {m: seed_runs(cfg, m) for m in cfg["methods"]}
    methods.update({m: seed_runs(cfg, spec["runs_of"]) for m, spec in deployed(cfg).items()})
    all_args = method_args(cfg)
    absent = [m for m, runs in methods.items() if not runs]
    from agents.train import parse_seeds

    wanted = len(parse_seeds(str(cfg["seeds"])))
    short = [f"{m} ({len(r)} of {wanted} seeds)" for m, r in methods.items() if r and len(r) < wanted]
    page = Path(args.out) / "rl-study.md"
    if (absent or short) and not args.force:
        if not methods or all(not r for r in methods.values()):
            print(f"rl_study: no trained runs under {cfg['runs']}: train them with python benchmarks/rl_study.py --train "
                  f"(hours of both cores). Nothing written.", file=sys.stderr)  # fmt: skip
            return 2
        if page.exists():
            missing = ", ".join([*(f"{m} (none)" for m in absent), *short])
            print(f"rl_study: {cfg['runs']} lacks runs of {missing}; writing now would replace {page} with a page of "
                  "fewer. Train them (--train), or pass --force to write the partial page anyway. Nothing written.",
                  file=sys.stderr)  # fmt: skip
            return 2
    methods = {m: r for m, r in methods.items() if r}
    if absent:
        print(f"not trained yet (left out): {', '.join(absent)}; --train trains them", file=sys.stderr)
    records, groups, tasks = evaluate_all(cfg, methods)
    out = Path(args.out)
    sections = [f"# RL study\n\nMade by `python benchmarks/rl_study.py{' --config ' + args.config if args.config != p.get_default('config') else ''}` "
                f"on {time.strftime('%Y-%m-%d')}; methods trained with `crobot-train ... --seeds {cfg['seeds']}` "
                f"(arguments in `{Path(args.config).name}`).\n",
                "> **A record of one study.** Costs depend on the training seeds (5 per method, with their intervals "
                "below), wall times on this 2-core machine and its load; no test re-measures the tables (training "
                "them takes hours). The command above makes the page again from the runs it trains.\n"]  # fmt: skip
    for name, spec in deployed(cfg).items():
        sections.append(f"`{name}` is `{spec['runs_of']}`'s trained weights run with the gate `{spec['gate']}` "
                        "(a deployment setting, chosen on the train family: see docs/residual-rl.md); its training "
                        "wall time is theirs.\n")  # fmt: skip
    paths, est_by, probs_by = [], {}, {}
    for label, task_names in (("test family", [t for t in tasks if t.startswith("test_")]), ("paper scenario", ["paper"])):
        task_names = [t for t in task_names if t in tasks]
        if not task_names:
            continue
        mats = score_matrices(records, groups, task_names)
        est = est_by[label] = interval_estimates(mats, reps=args.reps)
        counts = {m: (len(groups[m]) if m in methods else "scripted", mats[m].size) for m in mats}
        sections.append(f"## {label}: episode cost ({', '.join(task_names)})\n\n{estimates_table(est, counts)}\n")
        pairs = [(m, base_of(all_args[m])) for m in methods if base_of(all_args[m]) in mats]
        pairs += [(m, b) for m in methods for b in cfg["baselines"] if (m, b) not in pairs and b in mats]
        probs = probs_by[label] = probability_of_improvement(mats, pairs, reps=args.reps, workers=int(cfg.get("workers", 1))) if pairs else {}
        if probs:
            sections.append(f"### Probability of improvement ({label})\n\n{improvement_table(probs)}\n")
        if label == "test family":
            paths = figures(out, mats, est, {k: v for k, v in probs.items() if k[1] == base_of(all_args.get(k[0], ""))}, methods, cfg, args.reps)
    paired = paired_costs(records, groups, cfg, [t for t in tasks if t.startswith("test_")] + [t for t in tasks if t == "paper"])
    if paired:
        sections.append("## Do no harm: each residual against its own base, task by task\n\n" + harm_table(paired) + "\n\n"
                        "*worse?*: the paired interval of method - base lies above 0. *vs best*: the method's mean "
                        "below the best scripted baseline's interval (better), inside it (within) or above it (worse).\n")  # fmt: skip
    summary = summary_table(methods, cfg, est_by.get("test family", {}), est_by.get("paper scenario", {}),
                            probs_by.get("test family", {}), paired, records, groups)  # fmt: skip
    sections.insert(2 + len(deployed(cfg)), "## Summary\n\n" + summary + "\n\n" + SUMMARY_NOTE + "\n")
    times = [f"| {m} | {len(r)} | {np.median([transitions(x) for x in r]):.0f} | {np.median([wall_time(x) for x in r]):.0f} | "
             + ", ".join(f"{wall_time(x):.0f}" for x in r) + " |" for m, r in methods.items()]  # fmt: skip
    if times:
        sections.append("## Training wall time\n\n| method | seeds | transitions | median [s] | each seed [s] |\n|---|---|---|---|---|\n"
                        + "\n".join(times) + "\n\nEach seed's run on this 2-core machine, beside the other seeds of its sweep "
                        "(two at a time) and whatever else ran: the times follow the machine's load more than the method.\n")  # fmt: skip
    if absent:
        sections.append(f"Not trained yet: {', '.join(absent)}.\n")
    sections += [f"![{pth.stem}](figures/{pth.name})\n" for pth in paths]
    out.mkdir(parents=True, exist_ok=True)
    (out / "rl-study.md").write_text("\n".join(sections))
    from crobot_gym.report import markdown_page

    (out / "rl-study.html").write_text(markdown_page("RL study", "\n".join(sections), out, inline_images=False))
    print(f"wrote {out / 'rl-study.md'}, {out / 'rl-study.html'} (the same, sortable; its figures beside it in "
          f"{out / 'figures'}) and {len(paths)} figures", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
