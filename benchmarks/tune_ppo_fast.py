"""Optuna search for a PPO recipe that learns within a wall-clock budget (docs/residual-rl.md).

    python benchmarks/tune_ppo_fast.py --trials 40 --jobs 2            # two trials at a time, one core each
    python benchmarks/tune_ppo_fast.py --report                        # the trials so far, best first

Each trial trains residual PPO on ``adaptive_vsc`` on the *train* family (the batched training
env of ``crobot-train``) for ``--budget`` seconds of training wall time (the validations' own
time excluded, as in ``evaluations.csv``), validating every ``--every`` seconds on the training
family at the validation seeds (never the test family), and scores the best validation cost
within the budget. Optuna's TPE sampler proposes the hyperparameters and its median pruner stops
a trial whose best cost at a checkpoint is worse than the median of earlier trials at the same
checkpoint. Trials run in ``--jobs`` processes that share the study through SQLite
(``--storage``, default ``runs/tune_ppo_fast/study.db``), so the command can be run again to add
trials. Trials run beside each other on one core each: a recipe that fits the budget there fits
it alone, with both cores, with room to spare.

This searches the recipe for wall time (issue 23, item 1) on the project's batched path, which
rl-zoo3's ``--optimize`` cannot drive (it builds its envs with ``make_vec_env``, 30x slower to
collect here: docs/speed.md); ``agents/hyperparams/ppo.yml`` stays an rl-zoo3 file.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = "adaptive_vsc"


def suggest(trial) -> dict:
    """The hyperparameters of one trial (what the search varies; the rest is ppo.yml's)."""
    n_envs = trial.suggest_categorical("n_envs", [64, 128, 256])
    n_steps = trial.suggest_categorical("n_steps", [32, 64, 128])
    batch = trial.suggest_categorical("batch_size", [512, 1024, 2048, 4096])
    lr = trial.suggest_float("learning_rate", 2e-4, 3e-3, log=True)
    schedule = trial.suggest_categorical("lr_schedule", ["constant", "linear"])
    width = trial.suggest_categorical("width", [64, 128])
    return {
        "n_envs": n_envs,
        "n_steps": n_steps,
        "batch_size": min(batch, n_envs * n_steps),
        "n_epochs": trial.suggest_categorical("n_epochs", [3, 5, 10, 15]),
        "learning_rate": f"lin_{lr:.3g}" if schedule == "linear" else float(f"{lr:.3g}"),
        "gamma": trial.suggest_categorical("gamma", [0.99, 0.995, 0.998]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "max_grad_norm": trial.suggest_categorical("max_grad_norm", [0.5, 1.0]),
        "log_std_init": trial.suggest_categorical("log_std_init", [-3.0, -2.0, -1.0]),
        "net_arch": [width, width],
    }


def trial_config(params: dict, seed: int, out: Path) -> dict:
    """A crobot-train run configuration (``agents.train``) with these hyperparameters."""
    from agents.train import HYPERPARAMS_DIR, ZOO_KEYS, load_hyperparams

    hp = load_hyperparams(HYPERPARAMS_DIR / "ppo.yml")
    algo = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    algo.update({k: params[k] for k in ("n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "gae_lambda",
                                        "clip_range", "max_grad_norm")})  # fmt: skip
    algo["policy_kwargs"] = {**algo.get("policy_kwargs", {}), "net_arch": params["net_arch"], "log_std_init": params["log_std_init"]}
    return {"algo": "ppo", "conf_file": "benchmarks/tune_ppo_fast.py", "seed": seed, "out": str(out), "timesteps": 10**9,
            "n_envs": params["n_envs"], "policy": "MlpPolicy", "env_kwargs": {"scenario": "train"},
            "wrapper": {"base": BASE, "scale": 20.0, "feature_scales": None, "filter_time": 0.02, "gate": None},
            "normalize": hp["normalize"], "algo_kwargs": algo, "eval_freq": 10**12, "checkpoint_freq": 10**12,
            "vec": "batched", "threads": 1}  # fmt: skip


def run_trial(params: dict, seed: int, out: Path, budget: float, every: float, report=None) -> tuple[float, list]:
    """Train for ``budget`` seconds of training wall time, validating every ``every`` seconds;
    ``report(value, step)`` returns True to stop (pruned). Returns the best validation cost and
    the ``(wall_s, steps, cost)`` of every validation."""
    import torch
    from stable_baselines3 import PPO

    from agents.callbacks import MetricsEvalCallback
    from agents.train import VALIDATION_SEEDS, _normalize, make_env, parse_schedule
    from crobot_gym.episodes import expand_names

    torch.set_num_threads(1)
    cfg = trial_config(params, seed, out)
    out.mkdir(parents=True, exist_ok=True)
    env = _normalize(make_env(cfg, cfg["n_envs"], seed), cfg, out, False)
    kwargs = {k: parse_schedule(k, v) for k, v in cfg["algo_kwargs"].items()}
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    history: list = []

    class TimedEval(MetricsEvalCallback):
        def _on_step(self) -> bool:
            wall = self.training_wall()
            if wall < every * (len(history) + 1):
                return True
            means = self.evaluate_now()  # its own time is left out of training_wall()
            history.append((round(every * (len(history) + 1)), self.num_timesteps, means["cost"]))
            if report is not None and report(self.best_cost, history[-1][0]):
                raise _Pruned
            return wall < budget

    cb = TimedEval(10**12, expand_names(["train"]), VALIDATION_SEEDS, BASE, 20.0, None, out, log=lambda line: None)
    try:
        # the learning-rate schedule runs over an assumed 2M steps; trials stop on time, not steps
        model.learn(2_000_000, callback=cb)
    except _Pruned:
        pass
    return cb.best_cost, history


class _Pruned(Exception):
    pass


def _study(name: str, storage: str, every: float, seed: int):
    import optuna

    return optuna.create_study(study_name=name, storage=storage, direction="minimize", load_if_exists=True,
                               sampler=optuna.samplers.TPESampler(seed=seed, n_startup_trials=8),
                               pruner=optuna.pruners.MedianPruner(n_startup_trials=6, n_warmup_steps=int(2 * every)))  # fmt: skip


def _worker(storage: str, name: str, n_trials: int, budget: float, every: float, root: str, seed: int) -> None:
    import optuna

    study = _study(name, storage, every, seed)  # a sampler seed per worker: they propose different trials

    def objective(trial):
        params = suggest(trial)
        pruned = []

        def report(value, step):
            trial.report(value, step)
            if trial.should_prune():
                pruned.append(step)
                return True
            return False

        t0 = time.perf_counter()
        best, history = run_trial(params, seed=0, out=Path(root) / f"trial_{trial.number}", budget=budget, every=every, report=report)
        trial.set_user_attr("history", history)
        trial.set_user_attr("seconds", time.perf_counter() - t0)
        print(f"trial {trial.number}: best {best:.4g}{' (pruned)' if pruned else ''}, {history[-1][1] if history else 0} steps, "
              f"{params}", flush=True)  # fmt: skip
        if pruned:
            raise optuna.TrialPruned()
        return best

    study.optimize(objective, n_trials=n_trials)


def report_table(study) -> str:
    """Markdown: every finished or pruned trial, best first."""
    import optuna

    done = [t for t in study.trials if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)]
    done.sort(key=lambda t: (t.state != optuna.trial.TrialState.COMPLETE, t.value if t.value is not None else float("inf")))
    keys = ["n_envs", "n_steps", "batch_size", "n_epochs", "learning_rate", "lr_schedule", "gamma", "gae_lambda",
            "clip_range", "max_grad_norm", "log_std_init", "width"]  # fmt: skip
    lines = ["| trial | best cost | state | steps | " + " | ".join(keys) + " |", "|---" * (len(keys) + 4) + "|"]
    for t in done:
        hist = t.user_attrs.get("history", [])
        best = min((h[2] for h in hist), default=float("nan"))
        state = "complete" if t.state == optuna.trial.TrialState.COMPLETE else f"pruned at {hist[-1][0] if hist else '?'} s"
        cells = [f"{t.params[k]:.3g}" if isinstance(t.params.get(k), float) else str(t.params.get(k)) for k in keys]
        lines.append(f"| {t.number} | {best:.4g} | {state} | {hist[-1][1] if hist else 0} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trials", type=int, default=40, help="trials to add, over all jobs (default: 40)")
    p.add_argument("--jobs", type=int, default=2, help="trials at a time, one process and one core each (default: 2)")
    p.add_argument("--budget", type=float, default=150.0, help="training wall seconds per trial (default: 150)")
    p.add_argument("--every", type=float, default=25.0, help="training seconds between validations (default: 25)")
    p.add_argument("--root", default=str(ROOT / "runs" / "tune_ppo_fast"))
    p.add_argument("--storage", default=None, help="Optuna storage URL (default: sqlite:///<root>/study.db)")
    p.add_argument("--name", default="ppo_fast")
    p.add_argument("--report", action="store_true", help="print the trials so far and exit")
    args = p.parse_args(argv)
    import optuna

    Path(args.root).mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"sqlite:///{Path(args.root) / 'study.db'}"
    study = _study(args.name, storage, args.every, 0)
    if args.report:
        print(report_table(study))
        return 0
    per = [args.trials // args.jobs + (1 if i < args.trials % args.jobs else 0) for i in range(args.jobs)]
    start = len(study.trials)  # a later run of the command draws other trials
    procs = [mp.get_context("spawn").Process(target=_worker, args=(storage, args.name, n, args.budget, args.every, args.root, start + i))
             for i, n in enumerate(per) if n]  # fmt: skip
    import signal

    def _stop(signum, frame):  # SIGTERM (kill, a scheduler) stops the workers too, as Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _stop)
    for pr in procs:
        pr.daemon = True  # never outlive this process
        pr.start()
    try:
        for pr in procs:
            pr.join()
    except KeyboardInterrupt:
        for pr in procs:
            pr.terminate()
        for pr in procs:
            pr.join()
        print("interrupted: the finished trials are in the study; run the command again to add more", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(report_table(study))
    return 0


if __name__ == "__main__":
    sys.exit(main())
