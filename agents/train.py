"""``crobot-train``: train a residual policy with Stable-Baselines3 (PPO, SAC, TD3).

See :data:`DESCRIPTION` (the ``--help`` text) and ``docs/residual-rl.md``.
"""

from __future__ import annotations

import argparse
import copy
import os
import shlex
import sys
import time
import warnings
from pathlib import Path

import yaml

ENV_ID = "ConstrainedArm-v1"
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
ALGOS = ("ppo", "sac", "td3")
VEC_KINDS = ("batched", "dummy", "subproc")
WRAPPER_PATH = "agents.residual.ResidualWrapper"
# Keys of rl-zoo3 files that are not algorithm arguments.
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "env_wrapper", "normalize", "env_kwargs")
VALIDATION_SEEDS = (0, 1)

DESCRIPTION = """\
Train a residual policy (a learned, bounded torque added to a scripted controller) with
Stable-Baselines3 PPO, SAC or TD3 on ConstrainedArm-v1.

Hyperparameters come from rl-zoo3 files keyed by env id (agents/hyperparams/<algo>.yml, or
--conf-file); the same files train with rl-zoo3:
  python -m rl_zoo3.train --algo ppo --env ConstrainedArm-v1 --gym-packages crobot_gym \\
      --conf-file agents/hyperparams/ppo.yml

The run folder (--out) keeps config.yml (everything resolved), command.txt, residual.yml,
TensorBoard logs (tb/), checkpoints, best_model.zip and best_actor.safetensors (lowest
validation cost), final_model.zip, final_actor.safetensors and evaluations.csv. Progress and
every validation result are printed (plain lines when stderr is not a terminal). Ctrl-C or
SIGTERM saves interrupted.zip; --resume RUN --trust-pickle continues from the newest model,
keeping the step count."""

EPILOG = """\
examples:
  crobot-train --algo ppo --base adaptive_vsc --timesteps 1200000 --out runs/ppo_avsc
  crobot-train --algo sac --base computed_torque --timesteps 300000 --seed 1 --out runs/sac_ct_1
  crobot-train --algo ppo --base none --out runs/plain_ppo            (plain RL: torques directly)
  crobot-train --resume runs/ppo_avsc --timesteps 2000000 --trust-pickle
  crobot-eval --policy runs/ppo_avsc --scenario test --seeds 10      (evaluate the run)"""


def load_hyperparams(path: str | Path, env_id: str = ENV_ID) -> dict:
    """The block for ``env_id`` of an rl-zoo3 hyperparameter file (a file keyed by the id's
    deprecated ``-v0``, the same env, is read with a warning)."""
    from crobot_gym.envs.legacy import legacy_id
    from crobot_gym.scenario_io import read_yaml

    path = Path(path)
    data = read_yaml(path, "hyperparameter file")
    if isinstance(data, dict) and env_id not in data and legacy_id(env_id) in data:
        warnings.warn(f"{path}: its block is keyed by the deprecated {legacy_id(env_id)}; read as {env_id} (the same env "
                      f"without the registered TimeLimit). Rename the key to {env_id}.", stacklevel=2)  # fmt: skip
        env_id = legacy_id(env_id)
    if not isinstance(data, dict) or env_id not in data or not isinstance(data[env_id], dict):
        raise ValueError(f"{path}: no hyperparameters for {env_id!r} (an rl-zoo3 file keyed by env id).")
    hp = copy.deepcopy(data[env_id])
    _check_kinds(hp, _HYPERPARAMETER_KINDS, f"{path}: {env_id}")
    return hp


#: The hyperparameters whose kind crobot-train relies on: ``key -> (types, what to write)``.
_HYPERPARAMETER_KINDS = {
    "env_kwargs": ((dict,), "a mapping of env keywords"),
    "env_wrapper": ((list, str, dict), "rl-zoo3's wrapper list"),
    "normalize": ((bool, dict), "true, false or a mapping of VecNormalize keywords"),
    "policy_kwargs": ((dict,), "a mapping of policy keywords"),
    "n_timesteps": ((int, float), "a positive number of steps"),
    "n_envs": ((int,), "a positive whole number"),
    "policy": ((str,), "a policy name such as MlpPolicy"),
}
#: What a run's config.yml holds (crobot-train writes it; --resume reads it back).
_RUN_KINDS = {
    "algo": ((str,), "ppo, sac or td3"),
    "seed": ((int,), "a whole number"),
    "timesteps": ((int,), "a positive whole number of steps"),
    "n_envs": ((int,), "a positive whole number"),
    "policy": ((str,), "a policy name such as MlpPolicy"),
    "env_kwargs": ((dict,), "a mapping of env keywords"),
    "wrapper": ((dict,), "the residual wrapper's mapping (base, scale, ...)"),
    "normalize": ((bool, dict), "true, false or a mapping of VecNormalize keywords"),
    "algo_kwargs": ((dict,), "a mapping of the algorithm's keywords"),
    "eval_freq": ((int,), "a positive whole number of steps"),
    "checkpoint_freq": ((int,), "a positive whole number of steps"),
}


def _check_kinds(data: dict, kinds: dict, where: str, required: bool = False) -> None:
    """Refuse a value of the wrong kind (or, if ``required``, a missing key) with one line."""
    from crobot_gym.model.params import quote

    for key, (types, what) in kinds.items():
        if key not in data:
            if required:
                raise ValueError(f"{where}: {key} is missing; it must be {what}.")
            continue
        v = data[key]
        wrong = not isinstance(v, types) or (isinstance(v, bool) and bool not in types)
        if not wrong and isinstance(v, int | float) and not isinstance(v, bool) and "positive" in what:
            wrong = not (v >= 1 and v < float("inf"))
        if wrong:
            raise ValueError(f"{where}: {key} must be {what}, got {quote(v)}.")


def read_run_config(run: Path) -> dict:
    """A run folder's ``config.yml`` (what ``--resume`` continues), checked key by key."""
    from crobot_gym.scenario_io import read_yaml

    path = run / "config.yml"
    cfg = read_yaml(path, "run configuration")
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: a run configuration is a mapping (crobot-train writes it); this one is not: "
                         "resume a folder made by crobot-train, or start a new run.")  # fmt: skip
    _check_kinds(cfg, _RUN_KINDS, str(path), required=True)
    if cfg["algo"] not in ALGOS:
        raise ValueError(f"{path}: algo must be one of {', '.join(ALGOS)}, got {cfg['algo'][:40]!r}.")
    return cfg


def parse_gate(text: str) -> dict | None:
    """``"0.5,0.5"`` -> ``{"angle_deg": 0.5, "force": 0.5}`` (the error gate), ``"observer"`` or
    ``"observer:0.3,0.3"`` -> ``{"kind": "observer", "accel": 0.3, "force": 0.3}`` (the observer
    gate), ``"none"`` -> None; bad input raises ``ValueError``."""
    from agents.residual import ObserverGate, ResidualGate, gate_config

    text = text.strip().lower()
    if text == "none":
        return None
    usage = f"--gate takes DEG,FORCE (the error gate, e.g. 0.5,0.5), observer[:ACCEL,FORCE] or none, got {text!r}."
    kind, sep, values = text.partition(":")
    if not sep and kind != "observer":
        kind, values = "error", text
    try:
        nums = [float(x) for x in values.split(",")] if values else []
    except ValueError:
        raise ValueError(usage) from None
    if kind == "observer" and len(nums) in (0, 2):
        return gate_config(ObserverGate(*nums))  # validates
    if kind == "error" and len(nums) == 2:
        return gate_config(ResidualGate(*nums))
    raise ValueError(usage)


#: The arguments rl-zoo3 reads as schedules when written ``lin_<value>`` (its ``ExperimentManager``).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "delta_std")


def parse_schedule(key: str, value, source="the hyperparameters"):
    """``value``, or SB3's ``LinearSchedule`` from ``<value>`` to 0 over the run for rl-zoo3's
    ``lin_<value>`` strings of :data:`SCHEDULE_KEYS` (parsed as rl-zoo3 does, never evaluated);
    any other string there is refused."""
    if key not in SCHEDULE_KEYS or not isinstance(value, str):
        return value
    try:
        float(value)
    except ValueError:
        pass
    else:
        raise ValueError(f"{source}: {key} is the string {value[:40]!r}: YAML reads a number like 1e-3 without a "
                         f"decimal point as text; write it as !!float {value[:40]} or 0.001.")
    kind, _, number = value.partition("_")
    try:
        initial = float(number)
    except ValueError:
        initial = None
    if kind != "lin" or initial is None or not (initial > 0 and initial < float("inf")):
        raise ValueError(f"{source}: {key} takes a number or rl-zoo3's linear schedule 'lin_<positive number>' "
                         f"(e.g. lin_1e-3), got {value[:40]!r}.")
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(initial, 0.0, 1.0)


NOISES = ("normal", "ornstein-uhlenbeck")


def action_noise(kwargs: dict, n_actions: int, source="the hyperparameters") -> dict:
    """rl-zoo3's ``noise_type`` (``normal`` or ``ornstein-uhlenbeck``) and ``noise_std`` keys as
    SB3's ``action_noise`` (an off-policy algorithm's exploration), as rl-zoo3 reads them."""
    kwargs = dict(kwargs)
    kind, std = kwargs.pop("noise_type", None), kwargs.pop("noise_std", None)
    if kind is None:
        if std is not None:
            raise ValueError(f"{source}: noise_std needs noise_type ({' or '.join(NOISES)}).")
        return kwargs
    if kind not in NOISES:
        raise ValueError(f"{source}: noise_type must be {' or '.join(NOISES)}, got {str(kind)[:40]!r}.")
    if isinstance(std, bool) or not isinstance(std, (int, float)) or not (0 < std < float("inf")):
        raise ValueError(f"{source}: noise_std must be a positive number, got {str(std)[:40]!r}.")
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
    kwargs["action_noise"] = cls(mean=np.zeros(n_actions), sigma=float(std) * np.ones(n_actions))
    return kwargs


def wrapper_kwargs(hp: dict) -> dict:
    """The kwargs of the ResidualWrapper entry of ``env_wrapper``."""
    wrappers = hp.get("env_wrapper") or []
    wrappers = wrappers if isinstance(wrappers, list) else [wrappers]
    for w in wrappers:
        if isinstance(w, dict) and WRAPPER_PATH in w:
            return dict(w[WRAPPER_PATH] or {})
        if w == WRAPPER_PATH:
            return {}
    raise ValueError(f"The hyperparameters need env_wrapper: - {WRAPPER_PATH}: {{base: ..., scale: ...}}.")


def _algo(name):
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}[name]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="crobot-train", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGOS, default="ppo", help="SB3 algorithm (default: ppo)")
    p.add_argument("--base", default=None, help="base controller (a baseline name, or 'none' for plain RL); default: the YAML's")
    p.add_argument("--scale", type=float, default=None, help="residual torque bound [N m]; default: the YAML's")
    p.add_argument("--gate", metavar="DEG,FORCE", default=None,
                   help="gate the residual by the base's errors (agents.residual.ResidualGate): in full from a "
                   "tracking error of DEG degrees or a force error of FORCE, shrunk in proportion below; "
                   "'observer[:ACCEL,FORCE]' gates it by the nominal model's one-step innovations "
                   "(agents.residual.ObserverGate, default 0.3,0.3); 'none' for no gate; default: the YAML's (none)")
    p.add_argument("--scenario", default=None, help="training scenario or family (default: the YAML's, 'train')")
    p.add_argument("--timesteps", type=int, default=None, help="total environment steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run: the networks' initialisation and the training "
                   "envs' episodes (envs get seed, seed+1, ...) (default: 0)")
    p.add_argument("--seeds", metavar="SPEC", default=None,
                   help="train one run per seed, '0-4' or '0,3,7', into OUT/seed_<s>/ (OUT default: runs/<algo>_<base>); "
                   "a seed whose run is finished is skipped, so the same command continues a sweep")
    p.add_argument("--workers", type=int, default=1, help="with --seeds: runs trained at once, one process each (default: 1)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="with --seeds: train each seed as a Ray task at ADDRESS ('auto', 'ray://host:port', or 'local' "
                   "to start one here with --workers CPUs); needs the ray extra")
    p.add_argument("--n-envs", type=int, default=None, help="training envs stepped together (default: the YAML's n_envs)")
    p.add_argument("--vec", choices=VEC_KINDS, default="batched",
                   help="how the training envs are vectorised: batched (one batched NumPy env, the fast "
                   "default), dummy (SB3 DummyVecEnv of single envs) or subproc (SubprocVecEnv: one process "
                   "per env); the MuJoCo backend needs dummy or subproc (default: batched)")
    p.add_argument("--conf-file", default=None, help="rl-zoo3 hyperparameter YAML (default: agents/hyperparams/<algo>.yml)")
    p.add_argument("--out", default=None, help="run folder (default: runs/<algo>_<base>_<seed>)")
    p.add_argument("--resume", metavar="RUN", default=None, help="continue the run in folder RUN up to --timesteps "
                   "(needs --trust-pickle: a run's checkpoints are SB3 zips and pickles)")
    p.add_argument("--force", action="store_true",
                   help="start a new run in an --out folder that already holds one, deleting its models, "
                   "checkpoints and validation records first (without it, such a folder is refused)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow --resume to load RUN's SB3 zips, normaliser and replay buffer: they are Python "
                   "pickles, which run code when loaded, so only for runs you made or trust")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads for the policy updates (default: 1; small minibatches gain nothing from a second "
                   "thread, large ones do: docs/speed.md)")
    p.add_argument("--eval-freq", type=int, default=50_000,
                   help="environment steps between validation evaluations (default: 50000)")
    p.add_argument("--checkpoint-freq", type=int, default=100_000,
                   help="environment steps between checkpoints (default: 100000)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar or progress lines (validation results are still printed)")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2),
                   help="SB3's own output: 0 none, 1 its training statistics after each rollout, 2 also debug messages (default: 0)")
    return p


_RESUME_KEEPS = ("resume", "timesteps", "trust_pickle", "no_progress", "verbose", "force", "workers", "ray", "threads")


def _changed_flags(args) -> list[str]:
    """The command-line options given with values other than their defaults (but those a resume may take)."""
    defaults = build_parser().parse_args([])
    return [f"--{k.replace('_', '-')}" for k, v in vars(args).items()
            if k not in _RESUME_KEEPS and v != getattr(defaults, k)]  # fmt: skip


def _resolve(args) -> dict:
    """Everything the run needs, from the YAML and the command line, as plain data."""
    if args.resume:
        run = Path(args.resume)
        if not (run / "config.yml").is_file():
            raise ValueError(f"{run} is not a run folder (no config.yml): --resume takes a folder made by crobot-train.")
        changed = _changed_flags(args)
        if changed:
            raise ValueError(
                f"--resume continues {run} with its own configuration (config.yml); these flags would change "
                f"it: {', '.join(changed)}. Drop them (only --timesteps and --threads may change), or start a new run."
            )
        cfg = read_run_config(run)
        cfg["out"] = str(run)  # the folder given, not the one it was first trained in (a copy stays a copy)
        if args.timesteps is not None:
            cfg["timesteps"] = args.timesteps
        if args.threads is not None:  # how fast, not what: a resume may change it
            cfg["threads"] = args.threads
        return cfg
    conf = args.conf_file or HYPERPARAMS_DIR / f"{args.algo}.yml"
    hp = load_hyperparams(conf)
    wk = wrapper_kwargs(hp)
    if args.base is not None:
        wk["base"] = None if args.base == "none" else args.base
    if args.scale is not None:
        wk["scale"] = args.scale
    if args.gate is not None:
        wk["gate"] = parse_gate(args.gate)
    env_kwargs = dict(hp.get("env_kwargs") or {})
    if args.scenario is not None:
        env_kwargs["scenario"] = args.scenario
    env_kwargs.setdefault("scenario", "train")
    base = wk.get("base", "adaptive_vsc")
    out = args.out or (f"runs/{args.algo}_{base or 'none'}" if args.seeds else f"runs/{args.algo}_{base or 'none'}_{args.seed}")
    algo_kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    threads = args.threads if args.threads is not None else 1
    return {
        "algo": args.algo, "conf_file": str(conf), "seed": args.seed, "out": out,
        "timesteps": int(args.timesteps if args.timesteps is not None else hp["n_timesteps"]),
        "n_envs": int(args.n_envs or hp.get("n_envs", 1)), "policy": hp.get("policy", "MlpPolicy"),
        "env_kwargs": env_kwargs, "wrapper": {"base": base, "scale": wk.get("scale", 20.0), "feature_scales": wk.get("feature_scales"),
                    "filter_time": wk.get("filter_time", 0.02), "gate": wk.get("gate")},
        "normalize": hp.get("normalize", False), "algo_kwargs": algo_kwargs,
        "eval_freq": args.eval_freq, "checkpoint_freq": args.checkpoint_freq, "vec": args.vec, "threads": threads,
    }  # fmt: skip


def make_env(cfg: dict, n_envs: int, seed: int):
    """The training ``VecEnv``: :class:`~agents.vec_env.ResidualVecEnv` (``vec: batched``) or
    SB3's ``DummyVecEnv``/``SubprocVecEnv`` of :class:`~agents.residual.ResidualWrapper` envs,
    with episode statistics (the same observations and rewards either way)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    import crobot_gym  # noqa: F401  (registers the env)
    from agents.residual import ResidualWrapper

    vec = cfg.get("vec", "dummy")
    if vec == "batched":
        from agents.vec_env import ResidualVecEnv

        if cfg["env_kwargs"].get("backend", "analytic") != "analytic":
            raise ValueError("--vec batched runs the analytic backend only; use --vec dummy or --vec subproc for MuJoCo.")
        return VecMonitor(ResidualVecEnv(n_envs, seed=seed, **cfg["wrapper"], **cfg["env_kwargs"]))
    if vec not in VEC_KINDS:
        raise ValueError(f"vec must be one of {', '.join(VEC_KINDS)}, got {vec!r}.")
    # No TimeLimit: the env truncates at the end of its reference itself, whatever duration the
    # configuration gives it.
    return make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=cfg["env_kwargs"],
                        wrapper_class=ResidualWrapper, wrapper_kwargs=cfg["wrapper"],
                        vec_env_cls=SubprocVecEnv if vec == "subproc" else DummyVecEnv)  # fmt: skip


def _normalize(env, cfg, run: Path, resume: bool):
    from stable_baselines3.common.vec_env import VecNormalize

    norm = cfg["normalize"]
    if not norm:
        return env
    kwargs = dict(norm) if isinstance(norm, dict) else {}
    if "gamma" in cfg["algo_kwargs"]:
        kwargs["gamma"] = cfg["algo_kwargs"]["gamma"]
    stats = run / "vecnormalize.pkl"
    if resume and stats.is_file():
        return VecNormalize.load(str(stats), env)
    return VecNormalize(env, **kwargs)


#: What a run folder holds besides its configuration: cleared by ``--force`` before a new run.
RUN_ARTEFACTS = ("best_model.zip", "best_actor.safetensors", "final_model.zip", "final_actor.safetensors",
                 "interrupted.zip", "interrupted_replay_buffer.pkl", "vecnormalize.pkl", "evaluations.csv",
                 "training_time.txt", "checkpoints")  # fmt: skip


def _models_newest_first(run: Path) -> list[Path]:
    cands = list((run / "checkpoints").glob("model_*_steps.zip")) + [run / "interrupted.zip", run / "final_model.zip"]
    return sorted((c for c in cands if c.is_file()), key=lambda c: c.stat().st_mtime, reverse=True)


def _load_newest(Algo, run: Path, env):
    """The newest model of ``run`` that loads; a corrupt one is skipped with a warning."""
    for path in _models_newest_first(run):
        try:
            return Algo.load(path, env=env, device="cpu", tensorboard_log=str(run / "tb")), path
        except Exception as exc:  # noqa: BLE001 - a truncated or corrupt zip: fall back to the one before
            print(f"crobot-train: warning: {path} does not load ({type(exc).__name__}: {exc}); trying the previous one",
                  file=sys.stderr)  # fmt: skip
    raise SystemExit(f"crobot-train: nothing to resume in {run} (no checkpoint, interrupted.zip or final_model.zip that loads).")


def prepare_run_folder(run: Path, force: bool) -> None:
    """Refuse a fresh run into a folder that holds one (unless ``force``: then clear it)."""
    found = [n for n in RUN_ARTEFACTS if (run / n).exists()]
    if not found:
        return
    if not force:
        raise ValueError(f"{run} already holds a run ({', '.join(found)}); use another --out, --resume {run}, or --force to replace it.")
    import shutil

    for n in found:
        (shutil.rmtree if (run / n).is_dir() else os.remove)(run / n)


def train(cfg: dict, *, resume: bool = False, progress: bool = True, verbose: int = 0, argv=None, label: str = ""):
    """Train (or resume) the run described by ``cfg``; return the model. ``label`` prefixes the
    progress and validation lines (a sweep's seed)."""
    import torch

    torch.set_num_threads(int(cfg.get("threads", 1)))  # 1 for small minibatches: a thread costs more than it gives
    run = Path(cfg["out"])
    _write_run_files(cfg, run, argv)
    env = _normalize(make_env(cfg, cfg["n_envs"], cfg["seed"]), cfg, run, resume)
    Algo = _algo(cfg["algo"])
    model = _resumed(Algo, run, env) if resume else _new_model(Algo, cfg, env, run, verbose)
    remaining = cfg["timesteps"] - model.num_timesteps
    if remaining <= 0:
        print(f"crobot-train: {run} already has {model.num_timesteps} >= {cfg['timesteps']} steps", file=sys.stderr)
        return model
    callbacks = _callbacks(cfg, run, progress, label, verbose)
    t0 = time.perf_counter()
    _learn(model, remaining, callbacks, env, cfg, run)
    elapsed = time.perf_counter() - t0
    model.save(run / "final_model.zip")
    from agents.actor import MlpActor

    MlpActor.from_sb3(model).save(run / "final_actor.safetensors")
    if bool(cfg["normalize"]):
        env.save(str(run / "vecnormalize.pkl"))
    trained = model.num_timesteps - (cfg["timesteps"] - remaining)
    with open(run / "training_time.txt", "a") as f:
        f.write(f"{trained} steps in {elapsed:.1f} s wall ({model.num_timesteps} total)\n")
    past = model.num_timesteps - cfg["timesteps"]
    whole = (f" ({past} past the {cfg['timesteps']} asked: {cfg['algo'].upper()} ends on a whole rollout of "
             f"{model.num_timesteps and _rollout(model)} steps)" if past > 0 else "")  # fmt: skip
    print(f"trained {trained} steps in {elapsed:.0f} s{whole}; run folder {run}", file=sys.stderr)
    return model


def _write_run_files(cfg: dict, run: Path, argv) -> None:
    """The run folder's ``config.yml``, ``command.txt`` (appended) and ``residual.yml`` (what
    the policy is: its base, scale, features, and the task and family it is trained on, which
    crobot-eval holds it to: ``--off-task``)."""
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    cmd = "crobot-train " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    with open(run / "command.txt", "a") as f:
        f.write(cmd + "\n")
    from crobot_gym.scenario_io import training_task

    task, family = training_task(str(cfg["env_kwargs"]["scenario"]))
    residual = {"algo": cfg["algo"], **cfg["wrapper"], "scenario": cfg["env_kwargs"]["scenario"],
                "task": task, "family": family}  # fmt: skip
    residual["scale"] = list(residual["scale"]) if isinstance(residual["scale"], (list, tuple)) else float(residual["scale"])
    (run / "residual.yml").write_text(yaml.safe_dump(residual, sort_keys=False))


def _resumed(Algo, run: Path, env):
    """The run's newest checkpoint (``interrupted.zip`` first), with its replay buffer where the
    algorithm has one."""
    model, newest = _load_newest(Algo, run, env)
    bufs = [run / "checkpoints" / f"model_replay_buffer_{model.num_timesteps}_steps.pkl"]
    if newest.name == "interrupted.zip":
        bufs.insert(0, run / "interrupted_replay_buffer.pkl")
    buf = next((b for b in bufs if b.is_file()), None)
    if hasattr(model, "load_replay_buffer") and buf is not None:
        model.load_replay_buffer(buf)
    print(f"resuming {newest.name} at {model.num_timesteps} steps", file=sys.stderr)
    return model


def _new_model(Algo, cfg: dict, env, run: Path, verbose: int):
    """A new SB3 model from the configuration's ``algo_kwargs``, each checked against the
    algorithm's signature first (a ``ValueError`` naming the file and the argument: SB3 itself
    would fail only in ``learn()`` for some)."""
    import inspect

    conf = cfg.get("conf_file", "the hyperparameters")
    kwargs = dict(cfg["algo_kwargs"])
    if "train_freq" in kwargs and isinstance(kwargs["train_freq"], list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    kwargs = {k: parse_schedule(k, v, conf) for k, v in kwargs.items()}
    kwargs = action_noise(kwargs, env.action_space.shape[0], conf)
    params = inspect.signature(Algo.__init__).parameters
    known = set(params) - {"self", "policy", "env"}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ValueError(f"{conf}: unknown {cfg['algo'].upper()} argument(s) {', '.join(unknown)}; "
                         f"{Algo.__name__} takes {', '.join(sorted(known))}.")  # fmt: skip
    for k, v in kwargs.items():  # a number where SB3's default is one
        default = params[k].default
        if k in SCHEDULE_KEYS and callable(v):
            continue
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{conf}: {k} must be a number, got {v!r}.")
    try:
        return Algo(cfg["policy"], env, seed=cfg["seed"], device="cpu", verbose=verbose, tensorboard_log=str(run / "tb"), **kwargs)
    except (TypeError, ValueError, AssertionError) as exc:
        raise ValueError(f"{conf}: {Algo.__name__} refuses them: {type(exc).__name__}: {exc}") from exc


def _callbacks(cfg: dict, run: Path, progress: bool, label: str, verbose: int):
    """Progress bar (or plain lines), checkpoints, and the validation on the training family."""
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    from agents.callbacks import MetricsEvalCallback, ProgressCallback
    from crobot_gym.episodes import expand_names

    val_scenarios = expand_names([cfg["env_kwargs"]["scenario"]])
    bar = ProgressCallback(cfg["timesteps"], label=label) if progress else None
    log = bar.write if bar is not None else (lambda line: print(f"{label}: {line}" if label else line, file=sys.stderr, flush=True))
    return CallbackList([*([bar] if bar is not None else []),
        CheckpointCallback(max(cfg["checkpoint_freq"] // cfg["n_envs"], 1), str(run / "checkpoints"), name_prefix="model",
                           save_replay_buffer=cfg["algo"] != "ppo", save_vecnormalize=bool(cfg["normalize"])),
        MetricsEvalCallback(cfg["eval_freq"], val_scenarios, VALIDATION_SEEDS, cfg["wrapper"]["base"],
                            cfg["wrapper"]["scale"], cfg["wrapper"]["feature_scales"], run, verbose=verbose,
                            filter_time=cfg["wrapper"].get("filter_time", 0.02), gate=cfg["wrapper"].get("gate"),
                            env_kwargs={k: v for k, v in cfg["env_kwargs"].items() if k != "scenario"}, log=log),
    ])  # fmt: skip


def _learn(model, remaining: int, callbacks, env, cfg: dict, run: Path) -> None:
    """``model.learn`` for the ``remaining`` steps; on Ctrl-C or SIGTERM the model, its
    normalisation and its replay buffer are saved for ``--resume``, then ``SystemExit(130)``."""
    import signal

    from crobot_gym.model import is_interrupt

    def _sigterm(signum, frame):  # a scheduler's or timeout's SIGTERM saves like Ctrl-C
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _sigterm)
    try:
        model.learn(remaining, callback=callbacks, reset_num_timesteps=False, tb_log_name="run")
    except (KeyboardInterrupt, SystemError) as exc:  # (numba's SystemError when the signal came during a kernel call)
        if not is_interrupt(exc):
            raise
        model.save(run / "interrupted.zip")
        if bool(cfg["normalize"]):
            env.save(str(run / "vecnormalize.pkl"))
        if hasattr(model, "save_replay_buffer"):  # SAC/TD3: the buffer, or a resume starts from an empty one
            model.save_replay_buffer(run / "interrupted_replay_buffer.pkl")
        print(f"\ninterrupted at {model.num_timesteps} steps: saved {run / 'interrupted.zip'}; "
              f"continue with crobot-train --resume {run} --trust-pickle (it reads that SB3 zip)", file=sys.stderr)  # fmt: skip
        raise SystemExit(130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)


def _rollout(model) -> int:
    """Steps per collection: PPO's ``n_steps x n_envs``, an off-policy ``train_freq x n_envs``."""
    n_steps = getattr(model, "n_steps", None)
    if n_steps is None:
        freq = getattr(model, "train_freq", None)
        n_steps = getattr(freq, "frequency", 1)
    return int(n_steps) * model.n_envs


#: Most runs one ``--seeds`` sweep trains.
MAX_TRAINING_SEEDS = 10_000


def parse_seeds(spec: str) -> list[int]:
    """``"0-4"`` -> ``[0, 1, 2, 3, 4]``; ``"0,3,7"`` -> ``[0, 3, 7]``; ranges and lists mix
    (``"0-2,9"``). Seeds are non-negative and distinct."""
    from crobot_gym.model.params import quote

    seeds: list[int] = []
    try:
        for part in str(spec).split(","):
            lo, sep, hi = part.strip().partition("-")
            n = int(hi) - int(lo) + 1 if sep else 1
            if len(seeds) + n > MAX_TRAINING_SEEDS:
                raise OverflowError
            seeds += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
    except OverflowError:
        raise ValueError(f"--seeds {quote(spec)} asks for more than {MAX_TRAINING_SEEDS} runs; a sweep trains at most "
                         f"{MAX_TRAINING_SEEDS}: split it.") from None  # fmt: skip
    except ValueError:
        raise ValueError(f"--seeds takes seeds like 0-4 or 0,3,7, got {quote(spec)}.") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds needs distinct non-negative seeds, got {spec!r} -> {seeds}.")
    return seeds


def seed_configs(cfg: dict, seeds: list[int]) -> list[dict]:
    """One run configuration per seed: ``cfg`` with its ``seed`` and ``out = <out>/seed_<s>``."""
    return [{**copy.deepcopy(cfg), "seed": s, "out": str(Path(cfg["out"]) / f"seed_{s}")} for s in seeds]


def _run_state(run: Path) -> str:
    """``"new"``, ``"done"`` (a finished run: final_actor.safetensors) or ``"partial"``."""
    if (run / "final_actor.safetensors").is_file():
        return "done"
    return "partial" if any((run / n).exists() for n in RUN_ARTEFACTS) else "new"


def _train_one(cfg: dict, resume: bool, progress: bool, verbose: int, argv, force: bool = False) -> str:
    """One seed of a sweep (in this process, a worker process or a Ray task): the run folder. A
    seed that another sweep finished since this one was planned is skipped, not trained again."""
    if not force and _run_state(Path(cfg["out"])) == "done":
        print(f"seed {cfg['seed']}: {cfg['out']} was finished meanwhile (another sweep?), skipped", file=sys.stderr)
        return cfg["out"]
    train(cfg, resume=resume, progress=progress, verbose=verbose, argv=argv, label=f"seed {cfg['seed']}")
    return cfg["out"]


def train_seeds(cfg: dict, seeds: list[int], *, workers: int = 1, ray_address: str | None = None, force: bool = False,
                trust_pickle: bool = False, progress: bool = True, verbose: int = 0, argv=None) -> list[str]:
    """Train one run per seed into ``<out>/seed_<s>/``; return the run folders. A finished seed
    is skipped; a partial one is resumed when ``trust_pickle`` (it loads the run's pickles) and
    refused otherwise, unless ``force`` starts it over; one stopped before its first checkpoint
    (nothing to resume) starts over. Runs go one at a time, in ``workers``
    processes, or as Ray tasks at ``ray_address``."""
    todo = []
    for c in seed_configs(cfg, seeds):
        run, state = Path(c["out"]), _run_state(Path(c["out"]))
        if state == "done" and not force:
            print(f"seed {c['seed']}: {run} is finished, skipped", file=sys.stderr)
            continue
        if state == "partial" and not force and not _models_newest_first(run):
            # killed before its first checkpoint (SIGKILL, a machine stopped): nothing to resume
            # and nothing lost but those steps, so it starts over instead of failing every rerun
            print(f"seed {c['seed']}: {run} stopped before its first checkpoint, so there is nothing to resume: "
                  "starting it over", file=sys.stderr)  # fmt: skip
            prepare_run_folder(run, True)
            state = "new"
        if state == "partial" and not force and not trust_pickle:
            raise ValueError(f"{run} holds an unfinished run: pass --trust-pickle to resume it (its checkpoints are "
                             "pickles), or --force to start it over.")  # fmt: skip
        resume = state == "partial" and not force
        if not resume:
            prepare_run_folder(run, force)
        todo.append((c, resume))
    runs = [c["out"] for c in seed_configs(cfg, seeds)]
    if ray_address:
        from gymnasium.error import DependencyNotInstalled

        from crobot_gym.evaluation.engines import ray_session

        try:
            with ray_session(ray_address, workers, log_to_driver=True) as ray:  # the seeds' validation lines
                remote = ray.remote(num_cpus=1)(_train_one)
                refs = [remote.remote(c, r, False, verbose, argv, force) for c, r in todo]
                for ref in refs:
                    print(f"finished {ray.get(ref)}", file=sys.stderr)
        except (DependencyNotInstalled, ConnectionError) as exc:
            raise ValueError(str(exc)) from None
    elif workers > 1 and len(todo) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
            futs = [pool.submit(_train_one, c, r, False, verbose, argv, force) for c, r in todo]
            for f in futs:
                print(f"finished {f.result()}", file=sys.stderr)
    else:
        for c, r in todo:
            _train_one(c, r, progress, verbose, argv, force)
    return runs


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import importlib.util

    missing = [m for m in ("torch", "stable_baselines3") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"crobot-train: training needs {' and '.join(missing)}, which the rl extra installs: "
              'pip install torch==2.13.0 && pip install -e ".[rl]" in the crobot-gym folder', file=sys.stderr)  # fmt: skip
        return 2
    for name in ("timesteps", "n_envs", "eval_freq", "checkpoint_freq", "threads"):
        v = getattr(args, name)
        if v is not None and v < 1:
            print(f"crobot-train: --{name.replace('_', '-')} must be at least 1, got {v}", file=sys.stderr)
            return 2
    from agents.residual import MAX_SCALE

    if args.scale is not None and not (0 < args.scale <= MAX_SCALE):
        print(f"crobot-train: --scale must be in (0, {MAX_SCALE:g}] N m, got {args.scale}", file=sys.stderr)
        return 2
    if args.resume and not args.trust_pickle:
        print(f"crobot-train: --resume {args.resume} loads SB3 zips and pickles, which can run code; pass "
              "--trust-pickle if you made this run or trust it.", file=sys.stderr)  # fmt: skip
        return 2
    if args.workers < 1:
        print(f"crobot-train: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        return 2
    if (args.workers > 1 or args.ray) and not args.seeds:
        print("crobot-train: --workers and --ray train several seeds at once: give --seeds too", file=sys.stderr)
        return 2
    try:
        if args.seeds and (args.resume or args.seed != 0):
            raise ValueError("--seeds trains several runs: it replaces --seed, and a sweep resumes itself (run the same "
                             "command again, with --trust-pickle), so it does not take --resume.")  # fmt: skip
        seeds = parse_seeds(args.seeds) if args.seeds else None
        cfg = _resolve(args)
    except (ValueError, OSError) as exc:
        print(f"crobot-train: {exc}", file=sys.stderr)
        return 2
    if seeds is not None:
        try:
            train_seeds(cfg, seeds, workers=args.workers, ray_address=args.ray, force=args.force,
                        trust_pickle=args.trust_pickle, progress=not args.no_progress, verbose=args.verbose, argv=argv)
        except ValueError as exc:
            print(f"crobot-train: {exc}", file=sys.stderr)
            return 2
        return 0
    if not args.resume:
        try:
            prepare_run_folder(Path(cfg["out"]), args.force)
        except (ValueError, OSError) as exc:
            print(f"crobot-train: {exc}", file=sys.stderr)
            return 2
    try:
        train(cfg, resume=bool(args.resume), progress=not args.no_progress, verbose=args.verbose, argv=argv)
    except ValueError as exc:
        print(f"crobot-train: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
