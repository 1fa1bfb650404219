"""rl-zoo3's Optuna search (``python -m rl_zoo3.train -optimize``) of SAC and TD3 over a search
space that prices their updates (docs/offpolicy-search.md).

SAC's and TD3's cost here is their gradient updates, not the env: on one core a [64, 64] SAC
update takes 6 ms and a [256, 256] one 22 ms (batch 256), against well under 0.1 ms for a batched env step of an
arm (``python benchmarks/tune_offpolicy.py --update-rate`` measures them). rl-zoo3's own SAC
space samples networks up to [400, 300] and batches up to 2048, so one trial of 1e5 transitions
took 15 minutes. This space keeps what changes the learning and bounds the cost:

- ``net_arch``: [64, 64] or [256, 256];
- ``gradient_steps``: 1 or 2 updates per step of the ``n_envs`` (8) training envs, that is 1/8
  or 1/4 update per transition (``train_freq`` 1);
- ``batch_size`` 64 to 512, ``learning_rate`` 1e-4 to 3e-3, ``gamma`` 0.97 to 0.999, ``tau``
  0.002 to 0.05, ``learning_starts`` 1000 / 5000 / 20000;
- SAC: ``log_std_init`` -3 to 0 (the initial exploration); TD3: Gaussian action noise 0.05 to 0.5.

Everything else is rl-zoo3's: the hyperparameter file, TPE, the median pruner, its evaluation
(``--eval-episodes`` episodes of the train family every ``n_timesteps / n_evaluations`` steps,
scored by the mean episode return) and the report. Arguments are rl-zoo3's, passed through;
``--space zoo`` keeps rl-zoo3's own sampler; ``--report STORAGE STUDY`` prints a search's
trials and its best parameters; ``--update-rate`` measures the updates per second::

    python benchmarks/tune_offpolicy.py --algo sac --env ConstrainedArm-v1 --gym-packages crobot_gym --conf-file agents/hyperparams/sac.yml -optimize --n-trials 30 --n-timesteps 100000 --sampler tpe --pruner median --n-evaluations 5 --eval-episodes 5 --storage sqlite:///runs/tune_sac/study.db --study-name sac_train
"""

from __future__ import annotations

import sys
import time

import numpy as np

NETS = {"small": [64, 64], "medium": [256, 256]}


def _common(trial) -> dict:
    return {
        "gamma": 1.0 - trial.suggest_float("one_minus_gamma", 1e-3, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size": 2 ** trial.suggest_int("batch_size_pow", 6, 9),
        "tau": trial.suggest_float("tau", 0.002, 0.05, log=True),
        "train_freq": 1,
        "gradient_steps": trial.suggest_categorical("gradient_steps", [1, 2]),
        "learning_starts": trial.suggest_categorical("learning_starts", [1000, 5000, 20000]),
    }


def sample_sac(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """SAC's cost-aware space (the module docstring)."""
    net = trial.suggest_categorical("net_arch", list(NETS))
    log_std = trial.suggest_float("log_std_init", -3.0, 0.0)
    return {**_common(trial), "policy_kwargs": {"net_arch": NETS[net], "log_std_init": log_std}}


def sample_td3(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """TD3's cost-aware space (the module docstring): Gaussian exploration noise."""
    from stable_baselines3.common.noise import NormalActionNoise

    net = trial.suggest_categorical("net_arch", list(NETS))
    sigma = trial.suggest_float("noise_std", 0.05, 0.5, log=True)
    noise = NormalActionNoise(mean=np.zeros(n_actions), sigma=sigma * np.ones(n_actions))
    return {**_common(trial), "action_noise": noise, "policy_kwargs": {"net_arch": NETS[net]}}


def update_rate(repeats: int = 300) -> None:
    """Print SAC's and TD3's gradient updates per second on one thread, per network and batch."""
    import gymnasium as gym
    import torch
    from gymnasium import spaces
    from stable_baselines3 import SAC, TD3

    torch.set_num_threads(1)

    class Blank(gym.Env):  # the residual features' and actions' shapes; no env cost
        observation_space = spaces.Box(-10, 10, (13,))
        action_space = spaces.Box(-1, 1, (2,))

        def reset(self, seed=None, options=None):
            return np.zeros(13, np.float32), {}

        def step(self, a):
            return np.zeros(13, np.float32), 0.0, False, False, {}

    print("| algorithm | net_arch | batch | updates/s (1 thread) |\n|---|---|---|---|")
    for Algo in (SAC, TD3):
        for net in NETS.values():
            for batch in (64, 256, 512):
                model = Algo("MlpPolicy", Blank(), policy_kwargs={"net_arch": net}, batch_size=batch, learning_starts=0, device="cpu")
                model.learn(batch + 10)
                t0 = time.perf_counter()
                model.train(gradient_steps=repeats, batch_size=batch)
                print(f"| {Algo.__name__} | {net} | {batch} | {repeats / (time.perf_counter() - t0):.0f} |", flush=True)


def report(storage: str, study_name: str) -> None:
    """Print a search's trials (value: rl-zoo3's mean evaluation return, higher is better; its
    negative is the episode cost) and the best trial's parameters, from its Optuna storage."""
    import optuna

    study = optuna.load_study(study_name=study_name, storage=storage)
    trials = sorted(study.trials, key=lambda t: t.number)
    done = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    pruned = [t for t in trials if t.state == optuna.trial.TrialState.PRUNED]
    keys = sorted({k for t in trials for k in t.params})
    print(f"{study_name}: {len(trials)} trials, {len(done)} complete, {len(pruned)} pruned, "
          f"{len(trials) - len(done) - len(pruned)} other (running, stopped with the search, or failed)")
    print("\n| trial | state | cost (last evaluation) | minutes | " + " | ".join(keys) + " |")
    print("|---|---|---|---|" + "---|" * len(keys))
    for t in trials:
        value = t.value if t.value is not None else (list(t.intermediate_values.values()) or [None])[-1]
        cost = "" if value is None else f"{-value:.4g}"
        minutes = "" if t.datetime_complete is None else f"{(t.datetime_complete - t.datetime_start).total_seconds() / 60:.1f}"
        cells = [f"{t.params[k]:.3g}" if isinstance(t.params.get(k), float) else str(t.params.get(k, "")) for k in keys]
        state = "running or stopped" if t.state == optuna.trial.TrialState.RUNNING else t.state.name.lower()
        print(f"| {t.number} | {state} | {cost} | {minutes} | " + " | ".join(cells) + " |")
    if done:
        best = max(done, key=lambda t: t.value)
        print(f"\nbest: trial {best.number}, cost {-best.value:.4g}: {best.params}")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--update-rate" in argv:
        update_rate()
        return
    if "--report" in argv:
        i = argv.index("--report")
        report(argv[i + 1], argv[i + 2])
        return
    space = "cost"
    if "--space" in argv:
        i = argv.index("--space")
        space = argv[i + 1]
        del argv[i : i + 2]
        if space not in ("cost", "zoo"):
            raise SystemExit(f"tune_offpolicy.py: --space is cost or zoo, got {space!r}")
    import rl_zoo3.hyperparams_opt as hpo
    from rl_zoo3.train import train

    if space == "cost":  # rl-zoo3's ExperimentManager reads this dict when a trial samples
        hpo.HYPERPARAMS_SAMPLER.update(sac=sample_sac, td3=sample_td3)
    sys.argv = ["rl_zoo3.train", *argv]
    train()


if __name__ == "__main__":
    main()
