"""Models trained outside ``crobot-train``, scored like any controller: a plain SB3 model, an
rl-zoo3 log folder, and the actor of either exported to weights.

- **A plain SB3 model**, trained on the env itself (``PPO("MlpPolicy", "ConstrainedArm-v1")``,
  ``model.save("plain_ppo")``): it reads the env's observation and outputs the torque.
  :class:`ObservationPolicy` runs its deterministic actor as ``model.predict(obs,
  deterministic=True)`` does (PPO's mean clipped to the action box; SAC's and TD3's ``tanh``
  output scaled to it), on one arm or a batch.
- **An rl-zoo3 log folder** (``logs/<algo>/<env>_<n>/``): the final model ``<env>.zip`` (what
  rl-zoo3's ``enjoy`` loads by default), the hyperparameters in ``<env>/config.yml`` and, when
  observations were normalised, their statistics in ``<env>/vecnormalize.pkl``. A folder whose
  ``env_wrapper`` is ``agents.residual.ResidualWrapper`` is a residual policy (that wrapper's
  base, scale, filter and gate); any other is a plain one.
- **Exported**: ``crobot-export MODEL --trust-pickle --out DIR`` writes the actor as weights
  (``actor.safetensors``) and what running it needs (``policy.yml``; ``residual.yml`` for a
  residual), so that ``crobot-eval --policy DIR`` reads it with no pickle.

An SB3 zip and ``vecnormalize.pkl`` hold Python pickles, which can run code when loaded: they are
read only with ``trust_pickle`` (``--trust-pickle``).
"""

from __future__ import annotations

import argparse
import functools
import pickle
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from agents.actor import PICKLE_WARNING, MlpActor
from crobot_gym.policy import ControlContext, observation_size

#: The metadata file of an exported plain policy (beside its ``actor.safetensors``).
POLICY_YML = "policy.yml"
#: What an rl-zoo3 log folder's ``env_wrapper`` names for residual RL.
RESIDUAL_WRAPPER = "agents.residual.ResidualWrapper"
ZOO_ALGOS = ("ppo", "a2c", "sac", "td3", "ddpg", "tqc")


# ------------------------------------------------------------------ observation statistics
@dataclass(frozen=True)
class ObsNormalization:
    """SB3's ``VecNormalize`` on observations: ``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)``."""

    mean: np.ndarray
    var: np.ndarray
    clip: float = 10.0
    epsilon: float = 1e-8

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "clip": float(self.clip), "epsilon": float(self.epsilon)}

    @classmethod
    def from_dict(cls, d, source="policy.yml") -> ObsNormalization:
        try:
            mean, var = np.asarray(d["mean"], dtype=float), np.asarray(d["var"], dtype=float)
            norm = cls(mean, var, float(d.get("clip", 10.0)), float(d.get("epsilon", 1e-8)))
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f"{source}: obs_normalization needs mean and var lists of numbers ({exc}).") from None
        if mean.shape != var.shape or mean.ndim != 1 or not (np.all(np.isfinite(mean)) and np.all(var >= 0)):
            raise ValueError(f"{source}: obs_normalization's mean and var must be finite lists of one length, var >= 0.")
        return norm


def read_vecnormalize(path: Path) -> ObsNormalization | None:
    """The observation statistics of an SB3 ``vecnormalize.pkl`` (a pickle: trusted files only),
    or None when it did not normalise observations."""
    try:
        with open(path, "rb") as f:
            vn = pickle.load(f)  # noqa: S301 - read only with trust_pickle
    except Exception as exc:  # noqa: BLE001 - a truncated or foreign pickle
        raise ValueError(f"{path} is not a readable VecNormalize file ({type(exc).__name__}: {exc}).") from None
    if not getattr(vn, "norm_obs", False):
        return None
    rms = vn.obs_rms
    return ObsNormalization(np.asarray(rms.mean, float), np.asarray(rms.var, float), float(vn.clip_obs), float(vn.epsilon))


class NormalizedActor:
    """An actor behind the observation normalisation it was trained with (SB3's ``predict``)."""

    def __init__(self, actor: MlpActor, norm: ObsNormalization | None):
        self.actor, self.norm = actor, norm
        self.steps = actor.steps

    def raw(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        return self.actor.raw(self.norm(x) if self.norm is not None else x)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.raw(obs), -1.0, 1.0)

    def predict(self, obs, deterministic: bool = True):
        return self(obs), None


# ------------------------------------------------------------------ the plain policy
@dataclass(frozen=True)
class PlainSpec:
    """What running a plain model needs beyond its actor (``policy.yml``).

    Attributes:
        algo: the SB3 algorithm (``ppo``, ``sac``, ...), for the row's provenance.
        action_low, action_high: the action box it was trained on [N m].
        obs_normalization: the ``VecNormalize`` statistics of its observations, if any.
        env_id, env_kwargs: the env it was trained on, where known.
        source: the file it was read from.
    """

    algo: str
    action_low: tuple
    action_high: tuple
    obs_normalization: ObsNormalization | None = None
    env_id: str | None = None
    env_kwargs: dict = field(default_factory=dict)
    source: str = ""

    def to_dict(self) -> dict:
        return {"kind": "observation", "algo": self.algo, "env_id": self.env_id, "env_kwargs": dict(self.env_kwargs),
                "action_low": list(self.action_low), "action_high": list(self.action_high),
                "obs_normalization": None if self.obs_normalization is None else self.obs_normalization.to_dict(),
                "source": self.source}  # fmt: skip


class ObservationPolicy:
    """A plain SB3 model behind the Policy interface: ``(size,) -> (n,)`` or a batch.

    The action is SB3's deterministic ``predict``: the actor's output clipped to the action box
    (PPO, A2C), or a ``tanh`` output scaled to it (SAC, TD3)."""

    batched = True

    def __init__(self, actor: MlpActor, spec: PlainSpec, context: ControlContext):
        nominal = context.nominal
        size = observation_size(nominal.n, nominal.m)
        out = actor.weights[-1].shape[0]
        if actor.n_inputs != size or out != nominal.n:
            raise ValueError(f"{spec.source}: the model maps {actor.n_inputs} inputs to {out} actions, and this scenario's "
                             f"arm gives {size} observations for {nominal.n} torques: it was trained on another arm or "
                             "with wrappers that change the observation (a residual policy needs its residual.yml).")  # fmt: skip
        self.actor = NormalizedActor(actor, spec.obs_normalization)
        self.low, self.high = np.asarray(spec.action_low, float), np.asarray(spec.action_high, float)
        self.squash = actor.squash
        self.signals: dict = {}

    def reset(self) -> None:
        self.signals = {}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = self.actor.raw(obs)
        if self.squash:  # SB3's unscale_action of a tanh output
            return self.low + 0.5 * (a + 1.0) * (self.high - self.low)
        return np.clip(a, self.low, self.high)


def _make_plain(actor: MlpActor, spec: PlainSpec, context: ControlContext) -> ObservationPolicy:
    return ObservationPolicy(actor, spec, context)


def _make_residual(actor, cfg: dict, context: ControlContext):
    from agents.residual import ResidualPolicy

    return ResidualPolicy(actor, context, cfg["base"], cfg["scale"], cfg.get("feature_scales"),
                          cfg.get("filter_time", 0.02), cfg.get("gate"))  # fmt: skip


# ------------------------------------------------------------------ reading SB3 and rl-zoo3 files
def _algo_of_zip(path: Path) -> str:
    """The algorithm of an SB3 zip, from the policy class its ``data`` names."""
    try:
        with zipfile.ZipFile(path) as z:
            data = z.read("data").decode("utf-8", "replace")
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        raise ValueError(f"{path} is not an SB3 model zip ({type(exc).__name__}: {exc}).") from None
    for algo, marker in (("tqc", "sb3_contrib.tqc"), ("sac", "stable_baselines3.sac"), ("td3", "stable_baselines3.td3"),
                         ("ddpg", "stable_baselines3.td3")):  # fmt: skip
        if marker in data:
            return algo
    return "ppo"  # ActorCriticPolicy: PPO or A2C, whose actors read alike


def _algo_class(name: str):
    if name == "tqc":
        from sb3_contrib import TQC

        return TQC
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3, "ddpg": sb3.DDPG}[name]


def load_sb3(path: Path, algo: str | None = None):
    """``(actor, algo, action_low, action_high)`` of an SB3 model zip (unpickled: trusted files only)."""
    algo = algo or _algo_of_zip(path)
    try:
        model = _algo_class(algo).load(str(path), device="cpu")
    except Exception as exc:  # noqa: BLE001 - a truncated, empty or foreign zip
        raise ValueError(f"{path} is not a readable SB3 {algo.upper()} model ({type(exc).__name__}: {exc}).") from None
    box = model.action_space
    if not hasattr(box, "low"):
        raise ValueError(f"{path}: the model's action space is {type(box).__name__}; a torque box is needed.")
    return MlpActor.from_sb3(model), algo, tuple(map(float, box.low)), tuple(map(float, box.high))


class _ZooLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """YAML's safe loader plus the one Python tag rl-zoo3 writes (``OrderedDict``, as a list of pairs).
    On libyaml's parser where PyYAML has it, as :func:`~crobot_gym.scenario_io.read_yaml`'s default:
    Python's took 4 s to refuse a 3 000-deep nesting (at its recursion limit), libyaml 1.4 ms."""


def _ordered_dict(loader, node):
    return dict(*loader.construct_sequence(node, deep=True))  # OrderedDict(pairs): its one argument


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)


def read_zoo_yaml(path: Path) -> dict:
    """An rl-zoo3 ``config.yml`` or ``args.yml`` as a dict (no other Python tag is constructed)."""
    from crobot_gym.scenario_io import read_yaml

    data = read_yaml(path, "rl-zoo3 configuration", loader=_ZooLoader)
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not an rl-zoo3 hyperparameter file (a mapping).")
    return data


def zoo_folder(p: Path) -> tuple[Path, Path] | None:
    """``(model zip, config.yml)`` of an rl-zoo3 log folder (``<env>.zip`` beside ``<env>/config.yml``), or None."""
    if not p.is_dir():
        return None
    for cfg in sorted(p.glob("*/config.yml")):
        final = p / f"{cfg.parent.name}.zip"
        if final.is_file():
            return final, cfg
    return None


def _residual_wrapper(config: dict) -> dict | None:
    """The ResidualWrapper keywords of an rl-zoo3 config's ``env_wrapper``, or None."""
    wrappers = config.get("env_wrapper") or []
    for w in wrappers if isinstance(wrappers, list) else [wrappers]:
        if w == RESIDUAL_WRAPPER:
            return {}
        if isinstance(w, dict) and RESIDUAL_WRAPPER in w:
            return dict(w[RESIDUAL_WRAPPER] or {})
    return None


def _normalization(config: dict, folder: Path) -> ObsNormalization | None:
    norm = config.get("normalize")
    wants = norm is True or (isinstance(norm, dict) and norm.get("norm_obs", True)) or (isinstance(norm, str) and "norm_obs=False" not in norm)
    if not wants:
        return None
    pkl = folder / "vecnormalize.pkl"
    if not pkl.is_file():
        raise ValueError(f"{folder}: the run normalised observations but vecnormalize.pkl is missing, so its statistics are unknown.")
    return read_vecnormalize(pkl)


@dataclass
class Loaded:
    """A model read from files: how to build its policy, and where it came from."""

    build: functools.partial
    found: Path
    steps: int | None
    kind: str
    scenario: str | None
    task: str | None

    def provenance(self, trained_on: str) -> dict:
        return {"file": str(self.found), "kind": self.kind, "steps": self.steps, "trained_on": trained_on}


def _env_task(env_id: str | None) -> str | None:
    """The task of an env id (its deprecated ``-v0`` too: a model trained on it ran the same env)."""
    from crobot_gym.envs.legacy import legacy_id
    from crobot_gym.tasks import get_task, list_tasks

    for name in list_tasks():
        if env_id in (get_task(name).env_id, legacy_id(get_task(name).env_id)):
            return name
    return None


def load_zoo(folder: Path) -> Loaded:
    """An rl-zoo3 log folder (trusted: it is unpickled)."""
    model, config_path = zoo_folder(folder)
    config = read_zoo_yaml(config_path)
    args_path = config_path.parent / "args.yml"
    args = read_zoo_yaml(args_path) if args_path.is_file() else {}
    env_id, algo = args.get("env", config_path.parent.name), args.get("algo", folder.parent.name)
    algo = algo if algo in ZOO_ALGOS else None
    env_kwargs = dict(config.get("env_kwargs") or {})
    actor, algo, low, high = load_sb3(model, algo)
    norm = _normalization(config, config_path.parent)
    scenario, task = env_kwargs.get("scenario"), _env_task(env_id)
    residual = _residual_wrapper(config)
    if residual is not None:
        cfg = {"algo": algo, "base": residual.get("base", "adaptive_vsc"), "scale": residual.get("scale", 20.0),
               "feature_scales": residual.get("feature_scales"), "filter_time": residual.get("filter_time", 0.02),
               "gate": residual.get("gate")}  # fmt: skip
        return Loaded(functools.partial(_make_residual, NormalizedActor(actor, norm), cfg), model, actor.steps,
                      f"rl-zoo3 residual {algo.upper()} on {cfg['base']}", scenario, task)  # fmt: skip
    spec = PlainSpec(algo, low, high, norm, env_id, env_kwargs, str(model))
    return Loaded(functools.partial(_make_plain, actor, spec), model, actor.steps, f"rl-zoo3 {algo.upper()} model", scenario, task)


def load_zip(path: Path) -> Loaded:
    """A plain SB3 model zip (trusted), with ``vecnormalize.pkl`` beside it if there is one."""
    actor, algo, low, high = load_sb3(path)
    pkl = path.parent / "vecnormalize.pkl"
    norm = read_vecnormalize(pkl) if pkl.is_file() else None
    spec = PlainSpec(algo, low, high, norm, None, {}, str(path))
    return Loaded(functools.partial(_make_plain, actor, spec), path, actor.steps, f"SB3 {algo.upper()} model", None, None)


def read_policy_yml(path: Path) -> PlainSpec:
    """An exported plain policy's ``policy.yml``."""
    from crobot_gym.scenario_io import read_yaml

    d = read_yaml(path, "policy file")
    if not isinstance(d, dict) or d.get("kind") != "observation":
        raise ValueError(f"{path} is not a plain policy's file: it needs kind: observation (crobot-export writes it).")
    try:
        low, high = tuple(float(x) for x in d["action_low"]), tuple(float(x) for x in d["action_high"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: action_low and action_high must be lists of numbers (the action box).") from None
    if len(low) != len(high) or not all(np.isfinite(low + high)) or any(a >= b for a, b in zip(low, high)):
        raise ValueError(f"{path}: action_low and action_high must be finite, of one length, low < high.")
    norm = d.get("obs_normalization")
    return PlainSpec(str(d.get("algo", "ppo")), low, high, None if norm is None else ObsNormalization.from_dict(norm, str(path)),
                     d.get("env_id"), dict(d.get("env_kwargs") or {}), str(path.parent / "actor.safetensors"))  # fmt: skip


def load_exported(folder: Path) -> Loaded:
    spec = read_policy_yml(folder / POLICY_YML)
    actor = MlpActor.load(folder / "actor.safetensors")
    return Loaded(functools.partial(_make_plain, actor, spec), folder / "actor.safetensors", actor.steps,
                  f"exported {spec.algo.upper()} model", spec.env_kwargs.get("scenario"), _env_task(spec.env_id))  # fmt: skip


# ------------------------------------------------------------------ crobot-export
def export(source: str | Path, out: str | Path, trust_pickle: bool = False, force: bool = False) -> Path:
    """Write the actor of an SB3 zip or rl-zoo3 log folder as weights (``actor.safetensors``) and
    its metadata (``policy.yml``; ``residual.yml`` for a residual), into ``out``."""

    src, out = Path(source), Path(out)
    if not trust_pickle:
        raise ValueError(f"{src} {PICKLE_WARNING}")
    if out.exists() and any((out / n).exists() for n in ("actor.safetensors", POLICY_YML, "residual.yml")) and not force:
        raise ValueError(f"{out} already holds a policy; pass --force to replace it, or choose another --out.")
    zoo = zoo_folder(src)
    if zoo is None and not (src.suffix == ".zip" and src.is_file()):
        raise ValueError(f"{src} is neither an SB3 model zip nor an rl-zoo3 log folder (<env>.zip beside <env>/config.yml).")
    loaded = load_zoo(src) if zoo is not None else load_zip(src)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (POLICY_YML, "residual.yml"):  # --force: no metadata of the replaced policy stays
        (out / stale).unlink(missing_ok=True)
    first = loaded.build.args[0]
    actor = first.actor if isinstance(first, NormalizedActor) else first
    if isinstance(first, NormalizedActor) and first.norm is not None:
        raise ValueError(f"{src}: a residual policy trained on normalised features cannot be exported (residual.yml has no place for the statistics).")
    actor.save(out / "actor.safetensors")
    if loaded.build.func is _make_residual:
        cfg = {**loaded.build.args[1], "scenario": loaded.scenario, "task": loaded.task, "timesteps": loaded.steps,
               "source": str(loaded.found)}  # fmt: skip
        (out / "residual.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    else:
        (out / POLICY_YML).write_text(yaml.safe_dump(loaded.build.args[1].to_dict(), sort_keys=False))
    return out


def export_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="crobot-export", description="Write the actor of an SB3 model zip or an rl-zoo3 log "
                                "folder as weights only (actor.safetensors, with policy.yml or residual.yml), so that "
                                "crobot-eval --policy DIR scores it with no pickle.")  # fmt: skip
    p.add_argument("model", help="an SB3 model .zip or an rl-zoo3 log folder (logs/<algo>/<env>_<n>)")
    p.add_argument("--out", required=True, help="the folder to write")
    p.add_argument("--trust-pickle", action="store_true", help="read the zip (and vecnormalize.pkl), which are unpickled: only files you made or trust")
    p.add_argument("--force", action="store_true", help="replace a policy already in --out")
    args = p.parse_args(argv)
    try:
        out = export(args.model, args.out, args.trust_pickle, args.force)
    except (ValueError, OSError) as exc:
        print(f"crobot-export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out}/actor.safetensors and {POLICY_YML if (out / POLICY_YML).is_file() else 'residual.yml'}: crobot-eval --policy {out}")
    return 0
