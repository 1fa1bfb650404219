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


def load_policy_path(path: str) -> tuple[str, PolicyFactory]:
    """``(name, factory)`` for a trained policy stored at ``path``, through the
    ``crobot_gym.policy_loaders`` entry points (``agents`` provides the residual RL loader).
    The name is the folder's (or file's) name."""
    import os

    loaders = list(entry_points(group="crobot_gym.policy_loaders"))
    if not loaders:
        raise ValueError(f"No policy loader is installed to read {path}: install the rl extra (pip install \"crobot-gym[rl]\").")
    errors = []
    for ep in loaders:
        try:
            factory = ep.load()(path)
        except ValueError as exc:
            errors.append(f"{ep.name}: {exc}")
            continue
        name = os.path.basename(os.path.normpath(path))
        return (name[:-4] if name.endswith(".zip") else name), factory
    raise ValueError(f"No loader could read {path}: " + "; ".join(errors))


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
    """Records (one dict per policy x scenario x seed x backend, in a fixed order) and, if
    kept, the rollouts keyed by ``(policy, scenario, seed, backend)``."""

    records: list[dict] = field(default_factory=list)
    rollouts: dict[tuple[str, str, int, str], Rollout] = field(default_factory=dict)


def make_env(scenario, backend: str = "analytic", **env_kwargs) -> gym.Env:
    """``gym.make("ConstrainedArm-v0")`` for a scenario (name or object) and an evaluation
    backend name: ``analytic``, ``mujoco`` (bilateral equality), ``mujoco_contact`` (drum)."""
    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}; known backends: {', '.join(BACKENDS)}.")
    return gym.make("ConstrainedArm-v0", scenario=scenario, **BACKENDS[backend], **env_kwargs)


@dataclass(frozen=True)
class Job:
    """One episode to run: picklable, so it can go to another process or a Ray worker."""

    policy: str
    factory: object  # PolicyFactory, or None to resolve ``policy`` by name in the worker
    scenario: object  # name or Scenario
    seed: int
    backend: str
    env_kwargs: tuple
    keep_rollout: bool


_ENV_CACHE: dict = {}


def _scenario_name(s) -> str:
    return s if isinstance(s, str) else s.name


def run_job(job: Job) -> tuple[dict, Rollout | None]:
    """Run one job; envs are cached per process, keyed by value (a frozen Scenario hashes by
    its fields), and reset with the job's seed. Unhashable scenarios get a fresh env."""
    key = (job.backend, job.scenario, job.env_kwargs)
    try:
        env = _ENV_CACHE.get(key)
    except TypeError:
        key, env = None, None
    if env is None:
        env = make_env(job.scenario, job.backend, **dict(job.env_kwargs))
        if key is not None:
            _ENV_CACHE[key] = env
    factory = job.factory if job.factory is not None else get_policy_factory(job.policy)
    policy = factory(env.unwrapped.control_context)
    r = run_episode(env, policy, seed=job.seed)
    rec = {"controller": job.policy, "scenario": _scenario_name(job.scenario), "seed": job.seed, "backend": job.backend}
    rec.update(compute_metrics(r))
    rec.update(compute_us_per_step=r.compute_us_per_step, steps=r.steps,
               terminated=r.terminated, termination=r.termination)  # fmt: skip
    return rec, (r if job.keep_rollout else None)


def evaluate(
    policies: Sequence[str] | dict[str, PolicyFactory],
    scenarios: Sequence = ("paper",),
    seeds: Iterable[int] = (0,),
    *,
    backend: str | Sequence[str] = "analytic",
    env_kwargs: dict | None = None,
    keep_rollouts: bool | str = False,
    on_record: Callable[[dict], None] | None = None,
    workers: int = 1,
    ray_address: str | None = None,
) -> EvaluationResult:
    """Evaluate every policy on every scenario, seed and backend, one episode each.

    Args:
        policies: names (resolved with :func:`get_policy_factory`) or ``{name: factory}``
            (factories must pickle for ``workers > 1`` or Ray: module-level functions or
            ``functools.partial`` of them).
        scenarios: scenario names, family names (``train``, ``test``, ``all``: expanded to
            their members), or :class:`~crobot_gym.scenarios.Scenario` objects.
        seeds: episode seeds.
        backend: evaluation backend name(s), see :data:`BACKENDS`.
        env_kwargs: extra keywords for ``gym.make`` (for example ``duration``).
        keep_rollouts: ``True`` keeps every :class:`Rollout`, ``"first_seed"`` those of the
            first seed (for figures), ``False`` none.
        on_record: called with each record as soon as it is made (progress, partial saves).
        workers: local processes to run episodes in (1: in this process).
        ray_address: run the episodes as Ray tasks on this cluster (``"local"`` starts a local
            Ray; needs ``pip install "crobot-gym[ray]"``).

    Returns:
        An :class:`EvaluationResult`; records are in the same order however they were run:
        backend, scenario, policy, seed. Each holds ``controller``, ``scenario``, ``seed``,
        ``backend``, every metric of :data:`crobot_gym.metrics.METRICS`,
        ``compute_us_per_step``, ``steps``, ``terminated`` and ``termination``.
    """
    from crobot_gym.scenarios import expand_names

    if isinstance(policies, dict):
        factories = dict(policies)
    else:
        factories = {n: get_policy_factory(n) for n in policies}
        factories = {n: None for n in factories}  # resolved by name where they run
    flat: list = []
    for s in scenarios:  # unknown names fail here, before anything runs
        flat += [n for n in expand_names([s]) if n not in flat] if isinstance(s, str) else [s]
    backends = [backend] if isinstance(backend, str) else list(backend)
    for b in backends:
        if b not in BACKENDS:
            raise ValueError(f"Unknown backend {b!r}; known backends: {', '.join(BACKENDS)}.")
    seeds = [int(s) for s in seeds]
    kw = tuple(sorted((env_kwargs or {}).items()))
    jobs = [
        Job(name, f, sc, seed, b, kw, keep_rollouts is True or (keep_rollouts == "first_seed" and seed == seeds[0]))
        for b in backends for sc in flat for name, f in factories.items() for seed in seeds
    ]  # fmt: skip
    outputs: list = [None] * len(jobs)

    def done(i, out):
        outputs[i] = out
        if on_record is not None:
            on_record(out[0])

    if ray_address is not None:
        _run_ray(jobs, done, ray_address, workers)
    elif workers > 1:
        _run_pool(jobs, done, workers)
    else:
        for i, job in enumerate(jobs):
            done(i, run_job(job))
    result = EvaluationResult()
    for job, out in zip(jobs, outputs):
        if out is None:  # interrupted
            continue
        rec, rollout = out
        result.records.append(rec)
        if rollout is not None:
            result.rollouts[(job.policy, rec["scenario"], job.seed, job.backend)] = rollout
    return result


def _run_pool(jobs, done, workers):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run_job, job): i for i, job in enumerate(jobs)}
        try:
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            raise


def _run_ray(jobs, done, address, workers):
    try:
        import ray
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('--ray needs Ray: pip install "crobot-gym[ray]"') from exc
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(run_job)
        refs = {remote.remote(job): i for i, job in enumerate(jobs)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                done(refs[ref], ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def confidence_halfwidth(values: np.ndarray, level: float = 0.95) -> float:
    """Half-width of the Student-t confidence interval of the mean (0 for one value)."""
    n = len(values)
    if n < 2:
        return 0.0
    from scipy.stats import t

    return float(t.ppf(0.5 + level / 2, n - 1) * np.std(values, ddof=1) / np.sqrt(n))


def summarize(records: list[dict], metrics: Sequence[str] | None = None) -> list[dict]:
    """Per (scenario, controller, backend): mean, sample standard deviation (``_std``) and
    95% confidence half-width (``_ci95``, Student t) over seeds; ``cost = -return`` too."""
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
            row[m + "_ci95"] = confidence_halfwidth(vals)
        if "return" in metrics:
            row["cost"], row["cost_std"], row["cost_ci95"] = -row["return"], row["return_std"], row["return_ci95"]
        rows.append(row)
    return rows


def format_table(rows: list[dict], metrics: Sequence[str], spread: str = "ci95") -> str:
    """A Markdown table of ``mean ± spread`` per metric (``spread``: ``ci95`` or ``std``)."""
    head = ["scenario", "backend", "controller", "n"] + list(metrics)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for row in rows:
        cells = [row["scenario"], row["backend"], row["controller"], str(row["n"])]
        for m in metrics:
            mean, std = row[m], _spread(row[m], row[f"{m}_{spread}"])
            cells.append(_fmt(mean) + ("" if row["n"] < 2 else f" ± {_fmt(std)}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _spread(mean: float, spread: float) -> float:
    """Spreads at rounding level (deterministic scenarios) print as 0."""
    return 0.0 if abs(spread) <= 1e-9 * max(1.0, abs(mean)) else spread


def pivot_table(rows: list[dict], metric: str, backend: str | None = None) -> str:
    """Markdown: one row per scenario, one column per controller, ``mean ± 95% CI`` of ``metric``."""
    rows = [r for r in rows if backend is None or r["backend"] == backend]
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    keys = list(dict.fromkeys((r["scenario"], r["backend"]) for r in rows))
    by = {(r["scenario"], r["backend"], r["controller"]): r for r in rows}
    multi = len({b for _, b in keys}) > 1
    lines = ["| scenario | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for sc, b in keys:
        cells = []
        for c in ctrls:
            r = by.get((sc, b, c))
            cells.append("" if r is None else f"{_fmt(r[metric])} ± {_fmt(_spread(r[metric], r[metric + '_ci95']))}"
                         + ("" if not r["terminated"] else f" ({r['terminated']}/{r['n']} term.)"))
        lines.append(f"| {sc + (f' ({b})' if multi else '')} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 0.01:
        return f"{x:.3g}"
    return f"{x:.3f}" if abs(x) < 10 else f"{x:.2f}"


def leaderboard(rows: list[dict]) -> str:
    """A Markdown leaderboard: per scenario and backend, controllers ranked by episode cost
    (``-return``, mean ± 95% CI), then the mean rank of each controller over them."""
    out = ["# Leaderboard", "", "Episode cost = -return (lower is better); mean ± 95% CI over seeds.", "",
           "## Episode cost", "", pivot_table(rows, "cost"), "", "## Tracking error RMS [deg]", "",
           pivot_table(rows, "tracking_rms_deg"), "", "## Force error RMS [N/m]", "", pivot_table(rows, "force_rms"), ""]  # fmt: skip
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["backend"]), []).append(r)
    ranks: dict[str, list[int]] = {}
    cols = ["cost", "tracking_rms_deg", "force_rms", "torque_rms", "chattering"]
    for (scenario, backend), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["cost"])
        out += [f"## {scenario} ({backend})", "", "| rank | controller | n | " + " | ".join(cols) + " | terminated |",
                "|---|---|---|" + "---|" * len(cols) + "---|"]  # fmt: skip
        for i, r in enumerate(rs, 1):
            ranks.setdefault(r["controller"], []).append(i)
            cells = [f"{_fmt(r[c])} ± {_fmt(_spread(r[c], r[c + '_ci95']))}" for c in cols]
            out.append(f"| {i} | {r['controller']} | {r['n']} | " + " | ".join(cells) + f" | {r['terminated']} |")
        out.append("")
    out += ["## Mean rank over all scenarios", "", "| controller | mean rank | wins | scenarios |", "|---|---|---|---|"]
    for name, rk in sorted(ranks.items(), key=lambda kv: np.mean(kv[1])):
        out.append(f"| {name} | {np.mean(rk):.2f} | {sum(1 for x in rk if x == 1)} | {len(rk)} |")
    return "\n".join(out) + "\n"
