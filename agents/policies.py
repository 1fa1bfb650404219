"""Loading trained residual policies: run folders, shipped policies, ``crobot-eval --policy``.

A policy folder holds ``residual.yml`` (the algorithm, the base controller, the residual scale
and the feature scales it was trained with; for shipped ones also the command that retrains it
and its training time) and the actor: a weights-only ``*actor.safetensors`` (see
:mod:`agents.actor`; ``crobot-train`` writes ``best_actor.safetensors`` and
``final_actor.safetensors``, shipped policies have ``actor.safetensors``) or, failing that, an
SB3 model zip (``model.zip``, ``best_model.zip``, ``final_model.zip``), from which the actor is
read. Weights files come first: reading them runs no code.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import yaml

from agents.actor import PICKLE_WARNING, MlpActor
from agents.residual import ResidualPolicy
from crobot_gym.policy import ControlContext

SHIPPED_DIR = Path(__file__).parent / "shipped"
#: What a policy folder may hold, in the order it is looked for.
MODEL_NAMES = ("actor.safetensors", "best_actor.safetensors", "final_actor.safetensors",
               "model.zip", "best_model.zip", "final_model.zip")  # fmt: skip


def _algo(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    algos = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in algos:
        raise ValueError(f"Unknown algorithm {name!r} in residual.yml; known: {', '.join(algos)}.")
    return algos[name]


def locate(path: str | Path, trust_pickle: bool = False) -> tuple[Path, Path]:
    """``(actor file, residual_yml)`` for a policy folder, run folder, actor or model file.

    An SB3 ``.zip`` is refused (``ValueError``) unless ``trust_pickle``: it is unpickled when
    loaded. ``.safetensors`` actors hold weights only."""
    found, cfg = _locate(Path(path))
    if found.suffix == ".zip" and not trust_pickle:
        raise ValueError(f"{found} {PICKLE_WARNING}")
    return found, cfg


def _locate(p: Path) -> tuple[Path, Path]:
    if p.is_dir():
        cfg = p / "residual.yml"
        files = [p / n for n in MODEL_NAMES if (p / n).is_file()]
        if not cfg.is_file() or not files:
            raise ValueError(
                f"{p} is not a residual policy folder: it needs residual.yml and one of "
                f"{', '.join(MODEL_NAMES)} (made by crobot-train)."
            )
        if resumed(p) and (p / "final_actor.safetensors").is_file() and files[0].name == "best_actor.safetensors":
            return p / "final_actor.safetensors", cfg  # trained on: the newest actor, validated at the run's end
        return files[0], cfg
    if p.suffix in (".zip", ".safetensors") and p.is_file():
        cfg = p.parent / "residual.yml"
        if not cfg.is_file():
            raise ValueError(f"{p}: residual.yml is missing beside the model; it records the base and scale.")
        return p, cfg
    raise ValueError(
        f"No residual policy at {p}: give a folder made by crobot-train, or an actor .safetensors or model .zip "
        "beside its residual.yml."
    )


def resumed(run: Path) -> bool:
    """Whether a run folder was trained on with ``crobot-train --resume`` (its
    ``training_time.txt`` has a line per training). ``--policy RUN`` then reads the newest
    actor (``final_actor.safetensors``, validated at the run's end), not the best of all
    validations: the user trained on to use what came of it; the best stays in
    ``best_actor.safetensors``, and the row's provenance names both."""
    f = run / "training_time.txt"
    return f.is_file() and sum(" s wall" in line for line in f.read_text().splitlines()) > 1


REQUIRED_KEYS = ("algo", "base", "scale")


def _stamp(path: str) -> tuple:
    st = os.stat(path)
    return st.st_mtime_ns, st.st_size


def _load(model_file: str, cfg_path: str):
    """The actor and configuration in these files, cached until either file changes (a run
    that trains on writes new weights under the same name)."""
    return _load_cached(model_file, cfg_path, _stamp(model_file), _stamp(cfg_path))


@functools.lru_cache(maxsize=16)
def _load_cached(model_file: str, cfg_path: str, *stamps):
    from crobot_gym.scenario_io import read_yaml

    cfg = read_yaml(cfg_path, "residual.yml")
    missing = [k for k in REQUIRED_KEYS if not isinstance(cfg, dict) or k not in cfg]
    if missing:
        raise ValueError(f"{cfg_path} lacks {', '.join(missing)}: residual.yml records the algorithm, the base "
                         "controller (or none) and the residual scale it was trained with (crobot-train writes it).")  # fmt: skip
    if model_file.endswith(".safetensors"):
        return MlpActor.load(model_file), cfg
    try:
        model = _algo(cfg["algo"]).load(model_file, device="cpu")
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - a truncated, empty or foreign zip
        raise ValueError(f"{model_file} is not a readable SB3 model ({type(exc).__name__}: {exc}).") from exc
    return MlpActor.from_sb3(model), cfg


def build_policy(path: str, context: ControlContext, trust_pickle: bool = False, deploy_gate=None) -> ResidualPolicy:
    """The policy stored at ``path`` for a scenario's control context (see :func:`locate`).

    ``deploy_gate``: a gate to run the policy with instead of the one it was trained with (a
    mapping as ``residual.yml`` records it, e.g. ``{"kind": "observer", "accel": 1.5, "force":
    1.0}``); ``None`` keeps the recorded one. A gate scales the residual and is not among the
    policy's inputs, so the same weights run under another gate (docs/residual-rl.md)."""
    model_zip, cfg_path = locate(path, trust_pickle)
    model, cfg = _load(str(model_zip), str(cfg_path))
    return ResidualPolicy(model, context, cfg["base"], cfg["scale"], cfg.get("feature_scales"), cfg.get("filter_time", 0.02),
                          cfg.get("gate") if deploy_gate is None else deploy_gate)


def _format_steps(steps: int) -> str:
    return f"{steps // 1000}k" if steps >= 1000 and steps % 1000 == 0 else str(steps)


def policy_name(found: Path, steps: int | None) -> str:
    """The row name of the policy in ``found``: a shipped policy's file gives its registered
    name; any other file gives ``<folder>/<file>@<steps>`` (``my_run/best_actor@900k``), so a
    run folder named like a shipped policy, or a half-trained run, never takes its name."""
    found = found.resolve()
    for shipped in SHIPPED_DIR.iterdir() if SHIPPED_DIR.is_dir() else ():
        if found == (shipped / MODEL_NAMES[0]).resolve():
            return shipped.name
    name = f"{found.parent.name}/{found.name.split('.')[0]}"
    return name if steps is None else f"{name}@{_format_steps(steps)}"


def trained_for(cfg: dict) -> tuple[tuple[str, ...] | None, str]:
    """``(tasks, words)`` of a ``residual.yml``: the task it records (``task``; older files: the
    task of its training ``scenario``) as the factory's ``tasks`` attribute, and what it was
    trained on in words (``"the circle task's train family"``). No recorded scenario, or one of
    a surface of its own, gives ``(None, ...)``: no task to hold the policy to."""
    from crobot_gym.scenario_io import training_task
    from crobot_gym.scenarios import list_families

    scenario = cfg.get("scenario")
    if scenario is None:
        return None, "an unrecorded scenario"
    try:
        task, rest = training_task(str(scenario))
    except (ValueError, OSError):
        return None, f"the scenario {str(scenario)[:60]!r}"
    task = cfg.get("task", task)
    what = f"{rest} family" if rest in list_families() else f"{rest} scenario"
    return ((task,) if task is not None else None), (f"the {task} task's {what}" if task else f"the {what}")


def _has_residual_yml(p: Path) -> bool:
    return (p / "residual.yml").is_file() if p.is_dir() else (p.parent / "residual.yml").is_file()


def load_policy_factory(path: str, trust_pickle: bool = False):
    """Entry point of ``crobot_gym.policy_loaders``: a picklable factory for ``path``, with the
    policy's row name as its ``name`` attribute (see :func:`policy_name`), the task it was
    trained for as ``tasks`` and ``trained_on`` (see :func:`trained_for`), and where it came from
    as ``provenance`` (file, kind, steps, what it was trained on).

    ``path`` is a residual policy (a folder, actor or model zip with ``residual.yml``), or a model
    trained elsewhere (:mod:`agents.sb3_models`): a folder that ``crobot-export`` wrote
    (``policy.yml``), an rl-zoo3 log folder, or a plain SB3 model zip. Zips (and rl-zoo3's
    ``vecnormalize.pkl``) are read only with ``trust_pickle``."""
    p = Path(path)
    if not _has_residual_yml(p):
        return _load_other(p, trust_pickle)
    found, cfg_path = locate(path, trust_pickle)  # fail now, with the reason, rather than in a worker
    actor, cfg = _load(str(found), str(cfg_path))
    factory = functools.partial(build_policy, str(p.resolve()), trust_pickle=trust_pickle)
    factory.name = policy_name(found, actor.steps)
    factory.tasks, factory.trained_on = trained_for(cfg)
    base = "none" if cfg["base"] in (None, "none") else cfg["base"]
    kind = f"residual {str(cfg['algo']).upper()} on {base}" + _selection(found)
    factory.provenance = {"file": str(found), "kind": kind, "steps": actor.steps, "trained_on": factory.trained_on}
    return factory


def _selection(found: Path) -> str:
    """How a run folder's actor was chosen, from its ``evaluations.csv``: for the best actor,
    its validation among the run's (so a resumed run says when its best was found); for the
    final one, the validation at its step if there was one."""
    csv = found.parent / "evaluations.csv"
    if found.name not in ("best_actor.safetensors", "final_actor.safetensors") or not csv.is_file():
        return ""
    rows = []
    for line in csv.read_text().splitlines()[1:]:
        parts = line.split(",")
        try:
            rows.append((int(float(parts[0])), float(parts[1])))
        except (IndexError, ValueError):
            continue
    if not rows:
        return ""
    last = max(step for step, _ in rows)
    if found.name == "best_actor.safetensors":
        step, cost = min(rows, key=lambda r: r[1])
        final_cost = dict(rows)[last]
        newer = f"; the newest, final_actor.safetensors at {last} steps, cost {final_cost:.4g}" if last > step else ""
        return f", the best of {len(rows)} validations (cost {cost:.4g} at {step} steps{newer})"
    step, cost = min(rows, key=lambda r: r[1])
    best = f"; the best of {len(rows)} validations, best_actor.safetensors, cost {cost:.4g} at {step} steps" if step != last else ""
    why = "the newest actor of a resumed run" if resumed(found.parent) else "the final actor"
    return f", {why} (validated at {last} steps, cost {dict(rows)[last]:.4g}{best})"


def _load_other(p: Path, trust_pickle: bool):
    """A model trained outside crobot-train (see :func:`load_policy_factory`)."""
    from agents import sb3_models as m

    if p.is_dir() and (p / m.POLICY_YML).is_file():
        loaded = m.load_exported(p)
    elif m.zoo_folder(p) is not None or (p.suffix == ".zip" and p.is_file()):
        what = m.zoo_folder(p)[0] if p.is_dir() else p
        if not trust_pickle:
            raise ValueError(f"{what} {PICKLE_WARNING} Or export its actor once: crobot-export {p} --trust-pickle --out DIR.")
        loaded = m.load_zoo(p) if p.is_dir() else m.load_zip(p)
    else:
        raise ValueError(
            f"No policy at {p}: give a folder made by crobot-train (residual.yml and an actor), one made by "
            "crobot-export (policy.yml and actor.safetensors), an rl-zoo3 log folder (<env>.zip beside "
            "<env>/config.yml), or an SB3 model .zip."
        )
    factory = functools.partial(loaded.build)
    factory.name = policy_name(loaded.found, loaded.steps)
    if loaded.scenario is None and loaded.task is None:
        factory.tasks, factory.trained_on = None, "an unrecorded scenario"
    else:
        factory.tasks, factory.trained_on = trained_for({"scenario": loaded.scenario or "paper", "task": loaded.task})
    factory.provenance = loaded.provenance(factory.trained_on)
    return factory


def residual_adaptive_vsc(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``adaptive_vsc``, trained on the ``train`` family."""
    return build_policy(str(SHIPPED_DIR / "residual_adaptive_vsc"), context)


def residual_computed_torque(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``computed_torque``, train family, behind the observer gate."""
    return build_policy(str(SHIPPED_DIR / "residual_computed_torque"), context)


def residual_wall_adaptive_vsc(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``adaptive_vsc``, the wall's train family, behind the observer gate."""
    return build_policy(str(SHIPPED_DIR / "residual_wall_adaptive_vsc"), context)


def residual_regressor_adaptive_observer(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``regressor_adaptive`` behind the observer gate (zero where the
    nominal model predicts the plant), trained on the ``train`` family; the "do no harm" design
    of docs/residual-rl.md, run with the deployment thresholds its ``residual.yml`` records."""
    return build_policy(str(SHIPPED_DIR / "residual_regressor_adaptive_observer"), context)


residual_adaptive_vsc.rank, residual_computed_torque.rank = 10, 11  # after the baselines (5 of them)
residual_regressor_adaptive_observer.rank = 12
residual_wall_adaptive_vsc.rank = 13
#: What a shipped policy needs beyond the core install: safetensors to read its weights (no torch).
SHIPPED_REQUIRES = {"safetensors": 'pip install -e ".[policies]" in the crobot-gym folder'}
for _shipped in (residual_adaptive_vsc, residual_computed_torque, residual_regressor_adaptive_observer, residual_wall_adaptive_vsc):
    _shipped.requires = SHIPPED_REQUIRES
    # the task each was trained for, as its residual.yml records it: crobot-eval's default rows of a
    # task are the policies made for it, and another task's scenarios are refused without --off-task
    _yml = yaml.safe_load((SHIPPED_DIR / _shipped.__name__ / "residual.yml").read_text())
    _shipped.tasks, _shipped.trained_on = trained_for(_yml)
    # what the results report records of it (crobot_gym.report.provenance)
    _shipped.shipped = {"kind": f"shipped residual {str(_yml.get('algo', '')).upper()}".strip(), "steps": _yml.get("timesteps"),
                        "file": f"agents/shipped/{_shipped.__name__}/actor.safetensors", "trained_on": _shipped.trained_on}  # fmt: skip
