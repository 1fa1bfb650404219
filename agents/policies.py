"""Loading trained residual policies: run folders, shipped policies, ``crobot-eval --policy``.

A policy folder holds the SB3 model (``model.zip``, or a run's ``best_model.zip`` /
``final_model.zip``) and ``residual.yml``: the algorithm, the base controller, the residual scale
and the feature scales it was trained with (plus, for shipped ones, the command that retrains
it and its training time).
"""

from __future__ import annotations

import functools
from pathlib import Path

import yaml

from agents.residual import ResidualPolicy
from crobot_gym.policy import ControlContext

SHIPPED_DIR = Path(__file__).parent / "shipped"
MODEL_NAMES = ("model.zip", "best_model.zip", "final_model.zip")


def _algo(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    algos = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if name not in algos:
        raise ValueError(f"Unknown algorithm {name!r} in residual.yml; known: {', '.join(algos)}.")
    return algos[name]


def locate(path: str | Path) -> tuple[Path, Path]:
    """``(model_zip, residual_yml)`` for a policy folder, run folder, or model zip."""
    p = Path(path)
    if p.is_dir():
        cfg = p / "residual.yml"
        zips = [p / n for n in MODEL_NAMES if (p / n).is_file()]
        if not cfg.is_file() or not zips:
            raise ValueError(
                f"{p} is not a residual policy folder: it needs residual.yml and one of "
                f"{', '.join(MODEL_NAMES)} (made by crobot-train)."
            )
        return zips[0], cfg
    if p.suffix == ".zip" and p.is_file():
        cfg = p.parent / "residual.yml"
        if not cfg.is_file():
            raise ValueError(f"{p}: residual.yml is missing beside the model; it records the base and scale.")
        return p, cfg
    raise ValueError(f"No residual policy at {p}: give a folder made by crobot-train or a model .zip beside its residual.yml.")


@functools.lru_cache(maxsize=16)
def _load(model_zip: str, cfg_path: str):
    cfg = yaml.safe_load(Path(cfg_path).read_text())
    model = _algo(cfg["algo"]).load(model_zip, device="cpu")
    return model, cfg


def build_policy(path: str, context: ControlContext) -> ResidualPolicy:
    """The policy stored at ``path`` for a scenario's control context."""
    model_zip, cfg_path = locate(path)
    model, cfg = _load(str(model_zip), str(cfg_path))
    return ResidualPolicy(model, context, cfg["base"], cfg["scale"], cfg.get("feature_scales"), cfg.get("filter_time", 0.02))


def load_policy_factory(path: str):
    """Entry point of ``crobot_gym.policy_loaders``: a picklable factory for ``path``."""
    locate(path)  # fail now, with the reason, rather than in a worker
    return functools.partial(build_policy, str(Path(path).resolve()))


def shipped(name: str):
    """Factory of a policy shipped in ``agents/shipped/<name>``."""
    return load_policy_factory(str(SHIPPED_DIR / name))


def residual_adaptive_vsc(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``adaptive_vsc``, trained on the ``train`` family."""
    return build_policy(str(SHIPPED_DIR / "residual_adaptive_vsc"), context)


def residual_computed_torque(context: ControlContext) -> ResidualPolicy:
    """Shipped: residual PPO on ``computed_torque``, trained on the ``train`` family."""
    return build_policy(str(SHIPPED_DIR / "residual_computed_torque"), context)
