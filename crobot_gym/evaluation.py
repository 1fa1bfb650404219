"""One evaluation path for every controller and policy: policies x scenarios x seeds -> records.

Policies are named factories ``f(context) -> policy`` (see :mod:`crobot_gym.policy`). The
scripted baselines and any plugin register theirs as ``crobot_gym.policies`` entry points;
:func:`register_policy` adds more at run time. ``crobot_gym`` itself imports none of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import gymnasium as gym
import numpy as np

from crobot_gym.metrics import METRICS, compute_metrics
from crobot_gym.policy import ControlContext, Policy
from crobot_gym.rollout import Rollout, run_episode
from crobot_gym.scenarios import get_scenario

PolicyFactory = Callable[[ControlContext], Policy]
ENTRY_POINT_GROUP = "crobot_gym.policies"
#: Backend names of the evaluation: ``name -> gym.make keywords``.
BACKENDS = {
    "analytic": {"backend": "analytic"},
    "mujoco": {"backend": "mujoco", "surface_model": "bilateral"},
    "mujoco_contact": {"backend": "mujoco", "surface_model": "contact"},
}

_RUNTIME: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory, *, overwrite: bool = False) -> None:
    """Make ``name`` resolvable by :func:`get_policy_factory` and ``crobot-eval --controller``."""
    if name in _RUNTIME and not overwrite:
        raise ValueError(f"Policy {name!r} is already registered; pass overwrite=True to replace it.")
    _RUNTIME[name] = factory


def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def list_policies() -> list[str]:
    """Names of every registered policy (entry points and run-time registrations)."""
    return sorted(set(_entry_points()) | set(_RUNTIME))


def get_policy_factory(name: str) -> PolicyFactory:
    """Resolve a policy name. Unknown names raise ``ValueError`` listing the known ones."""
    if name in _RUNTIME:
        return _RUNTIME[name]
    eps = _entry_points()
    if name not in eps:
        known = ", ".join(list_policies()) or "(none: is the package installed with pip install -e .?)"
        raise ValueError(f"Unknown controller/policy {name!r}. Known: {known}.")
    return eps[name].load()


@dataclass
class EvaluationResult:
    """Records (one dict per policy x scenario x seed x backend) and, if kept, the rollouts keyed
    by ``(policy, scenario, seed, backend)``."""

    records: list[dict] = field(default_factory=list)
    rollouts: dict[tuple[str, str, int, str], Rollout] = field(default_factory=dict)


def make_env(scenario: str, backend: str = "analytic", **env_kwargs) -> gym.Env:
    """``gym.make("ConstrainedArm-v0")`` for a scenario and an evaluation backend name
    (``analytic``, ``mujoco`` (bilateral equality), ``mujoco_contact`` (drum contact))."""
    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}; known backends: {', '.join(BACKENDS)}.")
    return gym.make("ConstrainedArm-v0", scenario=scenario, **BACKENDS[backend], **env_kwargs)


def evaluate(
    policies: Sequence[str] | dict[str, PolicyFactory],
    scenarios: Sequence[str] = ("paper",),
    seeds: Iterable[int] = (0,),
    *,
    backend: str | Sequence[str] = "analytic",
    env_kwargs: dict | None = None,
    keep_rollouts: bool = False,
    on_record: Callable[[dict], None] | None = None,
) -> EvaluationResult:
    """Evaluate every policy on every scenario and seed, one episode each.

    Args:
        policies: names (resolved with :func:`get_policy_factory`) or ``{name: factory}``.
        scenarios: scenario names (see :func:`crobot_gym.list_scenarios`).
        seeds: episode seeds.
        backend: evaluation backend name(s), see :data:`BACKENDS`.
        env_kwargs: extra keywords for ``gym.make`` (for example ``duration``).
        keep_rollouts: also return each :class:`Rollout` (for figures).
        on_record: called with each record as soon as it is made (progress, partial saves).

    Returns:
        An :class:`EvaluationResult`; each record holds ``controller``, ``scenario``,
        ``seed``, ``backend``, every metric of :data:`crobot_gym.metrics.METRICS`,
        ``compute_us_per_step``, ``steps``, ``terminated`` and ``termination``.
    """
    factories = dict(policies) if isinstance(policies, dict) else {n: get_policy_factory(n) for n in policies}
    for s in scenarios:
        get_scenario(s)  # fail fast on unknown names
    backends = [backend] if isinstance(backend, str) else list(backend)
    for b in backends:
        if b not in BACKENDS:
            raise ValueError(f"Unknown backend {b!r}; known backends: {', '.join(BACKENDS)}.")
    seeds = list(seeds)
    result = EvaluationResult()
    for b in backends:
        for scenario in scenarios:
            env = make_env(scenario, b, **(env_kwargs or {}))
            context = env.unwrapped.control_context
            for name, factory in factories.items():
                policy = factory(context)
                for seed in seeds:
                    r = run_episode(env, policy, seed=int(seed))
                    rec = {"controller": name, "scenario": scenario, "seed": int(seed), "backend": b}
                    rec.update(compute_metrics(r))
                    rec.update(compute_us_per_step=r.compute_us_per_step, steps=r.steps,
                               terminated=r.terminated, termination=r.termination)  # fmt: skip
                    result.records.append(rec)
                    if keep_rollouts:
                        result.rollouts[(name, scenario, int(seed), b)] = r
                    if on_record is not None:
                        on_record(rec)
            env.close()
    return result


def summarize(records: list[dict], metrics: Sequence[str] | None = None) -> list[dict]:
    """Mean and sample standard deviation over seeds, per (scenario, controller)."""
    metrics = list(metrics or [*METRICS, "compute_us_per_step"])
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["scenario"], r["controller"], r["backend"]), []).append(r)
    rows = []
    for (scenario, controller, backend), recs in groups.items():
        row = {"scenario": scenario, "controller": controller, "backend": backend, "n": len(recs),
               "terminated": sum(bool(r["terminated"]) for r in recs)}  # fmt: skip
        for m in metrics:
            vals = np.array([r[m] for r in recs], dtype=float)
            row[m] = float(np.mean(vals))
            row[m + "_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        rows.append(row)
    return rows


def format_table(rows: list[dict], metrics: Sequence[str]) -> str:
    """A plain-text (Markdown) table of ``mean ± std`` per metric."""
    head = ["scenario", "backend", "controller", "n"] + list(metrics)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for row in rows:
        cells = [row["scenario"], row["backend"], row["controller"], str(row["n"])]
        for m in metrics:
            mean, std = row[m], row[m + "_std"]
            cells.append(_fmt(mean) + ("" if row["n"] < 2 else f" ± {_fmt(std)}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 0.01:
        return f"{x:.3g}"
    return f"{x:.3f}" if abs(x) < 10 else f"{x:.2f}"
