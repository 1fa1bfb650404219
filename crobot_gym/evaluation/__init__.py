"""One evaluation path for every controller and policy: policies x scenarios x seeds -> records.

The package is split by concern, in the order data flows:

- :mod:`~crobot_gym.evaluation.registry`: named policies (entry points, run-time, files);
- :mod:`~crobot_gym.evaluation.jobs`: what to run and running it, one episode at a time on the
  single env or all seeds at once on the batched env;
- :mod:`~crobot_gym.evaluation.engines`: where jobs run (here, a process pool, Ray);
- :mod:`~crobot_gym.evaluation.statistics` and :mod:`~crobot_gym.evaluation.tables`:
  aggregates and Markdown.

:func:`evaluate` ties them together; ``crobot-eval`` is a thin CLI over it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from crobot_gym.evaluation.engines import ENGINES, run_local, run_pool, run_ray, runner
from crobot_gym.evaluation.jobs import BACKENDS, BATCHED_BACKENDS, Job, make_env, run_batch, run_job
from crobot_gym.evaluation.records import EpisodeRecord
from crobot_gym.evaluation.registry import (
    ENTRY_POINT_GROUP,
    PolicyFactory,
    default_policies,
    describe_policy,
    get_policy_factory,
    list_policies,
    load_policy_path,
    missing_requirements,
    off_task_message,
    off_task_pairs,
    register_policy,
)  # fmt: skip
from crobot_gym.evaluation.statistics import confidence_halfwidth, summarize
from crobot_gym.evaluation.tables import format_table, leaderboard, pivot_table
from crobot_gym.rollout import Rollout


@dataclass
class EvaluationResult:
    """Records (one :class:`EpisodeRecord` per policy x scenario x seed x backend, in a fixed
    order) and, if kept, the rollouts keyed by ``(policy, scenario, seed, backend)``."""

    records: list[EpisodeRecord] = field(default_factory=list)
    rollouts: dict[tuple[str, str, int, str], Rollout] = field(default_factory=dict)


def evaluate(
    policies: Sequence[str] | dict[str, PolicyFactory],
    scenarios: Sequence = ("paper",),
    seeds: Iterable[int] = (0,),
    *,
    backend: str | Sequence[str] = "analytic",
    env_kwargs: dict | None = None,
    keep_rollouts: bool | str = False,
    on_record: Callable[[EpisodeRecord], None] | None = None,
    engine: str = "batched",
    workers: int = 1,
    ray_address: str | None = None,
    off_task: bool | str = False,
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
        env_kwargs: extra keywords for the env (for example ``duration``).
        keep_rollouts: ``True`` keeps every :class:`Rollout`, ``"first_seed"`` those of the
            first seed (for figures), ``False`` none.
        on_record: called with each record as soon as it is made (progress, partial saves).
        engine: ``"batched"`` (default): all seeds of a policy on a scenario in one batched
            rollout on the analytic backend (other backends one episode at a time);
            ``"serial"``: one episode at a time on the single env; ``"ray"``: the batched jobs
            as Ray tasks on ``ray_address`` (default ``"local"``). The records are the same to
            rounding (a test checks 1e-9) whatever the engine.
        workers: local processes to run jobs in (1: in this process); with Ray, the CPUs of a
            local cluster.
        ray_address: a Ray cluster (``"local"`` starts one here; needs the ray extra); given
            alone it implies ``engine="ray"``.
        off_task: what to do with a trained policy on a scenario of a task it was not trained
            for (its factory's ``tasks``): ``False`` raises ``ValueError`` before anything runs,
            ``True`` evaluates it (its records say ``off_task: true``), ``"skip"`` leaves such
            pairs out (what ``crobot-eval`` does for its default rows).

    Returns:
        An :class:`EvaluationResult`; records are in the same order however they were run:
        backend, scenario, policy, seed. Each is an :class:`EpisodeRecord`: ``controller``,
        ``scenario``, ``seed``, ``backend``, every metric of :data:`crobot_gym.metrics.METRICS`,
        ``compute_us_per_step``, ``steps``, ``terminated``, ``termination``, ``force_unit`` (of the force
        metrics on the scenario's surface: ``N/m`` on a circle, ``N`` on a wall) and ``off_task``,
        as attributes and as the keys of a read-only mapping (``record["cost"]``).
    """
    if ray_address is not None and engine == "batched":
        engine = "ray"
    if engine not in ENGINES:
        raise ValueError(f"Unknown engine {engine!r}; known engines: {', '.join(ENGINES)}.")
    if isinstance(policies, dict):
        factories = dict(policies)
    else:
        factories = {n: get_policy_factory(n) for n in policies}
        factories = {n: None for n in factories}  # resolved by name where they run
    flat = unique_scenarios(scenarios)
    away, skip = _off_task(factories, flat, off_task)
    backends = _backends(backend)
    seeds = _seeds(seeds)
    jobs = _plan_jobs(factories, flat, seeds, backends, engine, env_kwargs, keep_rollouts, skip)
    outputs: list = [None] * len(jobs)

    def done(i, out):
        out = [(rec.with_off_task((rec.controller, rec.scenario) in away), r) for rec, r in out]
        outputs[i] = out
        if on_record is not None:
            for rec, _ in out:
                on_record(rec)

    run = runner(engine)
    if engine == "ray":
        run_ray(jobs, done, run, ray_address or "local", workers)
    elif workers > 1:
        run_pool(jobs, done, run, workers)
    else:
        run_local(jobs, done, run)
    return _in_order(outputs, backends, flat, factories, seeds)


def _backends(backend: str | Sequence[str]) -> list[str]:
    backends = [backend] if isinstance(backend, str) else list(backend)
    for b in backends:
        if b not in BACKENDS:
            raise ValueError(f"Unknown backend {b!r}; known backends: {', '.join(BACKENDS)}.")
    return backends


def _seeds(seeds: Iterable[int]) -> list[int]:
    if hasattr(seeds, "__len__") and len(seeds) > MAX_SEEDS:
        raise ValueError(f"{len(seeds)} seeds asked; an evaluation takes at most {MAX_SEEDS:.0e} (its records are "
                         "held in memory): split the seeds over several runs.")  # fmt: skip
    seeds = [int(s) for s in seeds]
    if len(seeds) > MAX_SEEDS:
        raise ValueError(f"{len(seeds)} seeds asked; an evaluation takes at most {MAX_SEEDS:.0e}: split them over runs.")
    return seeds


def _plan_jobs(factories: dict, scenarios: list, seeds: list[int], backends: list[str], engine: str,
              env_kwargs: dict | None, keep_rollouts: bool | str, skip: set) -> list[Job]:  # fmt: skip
    """The jobs of an evaluation: one per episode on the serial engine and the backends that are
    not batched (the finest grain for a process pool, each episode saved as it ends), else one
    batched rollout per group of scenarios that can share a batched env, cut to at most
    :data:`MAX_BATCH_ARMS` arms. ``skip`` holds the ``(policy, scenario name)`` pairs left out."""
    kw = tuple(sorted((env_kwargs or {}).items()))
    keep = tuple(keep_rollouts is True or (keep_rollouts == "first_seed" and s == seeds[0]) for s in seeds)
    pol = tuple(factories.items())
    jobs = []
    for b in backends:
        if engine == "serial" or b not in BATCHED_BACKENDS:
            jobs += [Job(((n, f),), (sc,), (s,), b, kw, (k,)) for sc in scenarios for n, f in pol for s, k in zip(seeds, keep)
                     if (n, _name(sc)) not in skip]  # fmt: skip
            continue
        for group in _batchable_groups(scenarios, dict(kw)):
            by_policies: dict = {}
            for sc in group:
                by_policies.setdefault(tuple(x for x in pol if (x[0], _name(sc)) not in skip), []).append(sc)
            jobs += [job for ps, scs in by_policies.items() if ps for job in _chunks(ps, tuple(scs), seeds, b, kw, keep)]
    return jobs


def _in_order(outputs: list, backends: list, scenarios: list, factories: dict, seeds: list) -> EvaluationResult:
    """The jobs' outputs as one result, in the same order however they ran: backend, scenario,
    policy, seed (jobs cut short by an interrupt are missing)."""
    order = {(b, _name(sc), p, s): i for i, (b, sc, p, s) in enumerate(
        (b, sc, p, s) for b in backends for sc in scenarios for p in factories for s in seeds)}  # fmt: skip
    pairs = sorted(((rec, r) for out in outputs if out is not None for rec, r in out),
                   key=lambda x: order[(x[0]["backend"], x[0]["scenario"], x[0]["controller"], x[0]["seed"])])  # fmt: skip
    result = EvaluationResult()
    for rec, rollout in pairs:
        result.records.append(rec)
        if rollout is not None:
            result.rollouts[(rec.controller, rec.scenario, rec.seed, rec.backend)] = rollout
    return result


def _off_task(factories: dict, scenarios: list, off_task) -> tuple[set, set]:
    """``(pairs off their task, pairs to leave out)`` as ``(policy, scenario name)`` sets, or the
    ``ValueError`` that ``off_task=False`` raises for the first such pair."""
    if off_task not in (False, True, "skip"):
        raise ValueError(f"off_task must be False, True or 'skip', got {off_task!r}.")
    pairs = off_task_pairs(factories, scenarios)
    if pairs and off_task is False:
        named = {n: f if f is not None else get_policy_factory(n) for n, f in factories.items()}
        raise ValueError(off_task_message(pairs, named, "off_task=True"))
    away = {(p, sc) for p, sc, _, _ in pairs}
    return away, (away if off_task == "skip" else set())


#: Most seeds one evaluation takes (its records are held in memory).
MAX_SEEDS = 1_000_000
#: Most arms one batched rollout steps at once: a larger job is cut into several (by seeds, then
#: by policies), so that memory stays bounded (a random reference's table is 80 kB an arm) and
#: records arrive, and are saved, as each part ends.
MAX_BATCH_ARMS = 2048


def _chunks(policies: tuple, scenarios: tuple, seeds: list, backend: str, kw: tuple, keep: tuple) -> list[Job]:
    """Batched jobs of at most :data:`MAX_BATCH_ARMS` arms covering policies x scenarios x seeds."""
    per_seed = len(policies) * len(scenarios)
    if per_seed > MAX_BATCH_ARMS and len(policies) > 1:
        step = max(1, MAX_BATCH_ARMS // len(scenarios))
        return [j for i in range(0, len(policies), step) for j in _chunks(policies[i:i + step], scenarios, seeds, backend, kw, keep)]
    step = max(1, MAX_BATCH_ARMS // per_seed)
    return [Job(policies, scenarios, tuple(seeds[i:i + step]), backend, kw, keep[i:i + step]) for i in range(0, len(seeds), step)]


def unique_scenarios(scenarios: Sequence) -> list:
    """The scenarios with families expanded (unknown names raise ``ValueError`` here, before
    anything runs), each once; two different scenarios of one name (two files, or a file named
    like a registered scenario) are refused, since their records would merge into one row."""
    from crobot_gym.episodes import expand_names

    flat: list = []
    for s in scenarios:
        for sc in expand_names([s]) if isinstance(s, str) else [s]:
            same = [x for x in flat if _name(x) == _name(sc)]
            if not same:
                flat.append(sc)
            elif not any(x is sc or x == sc for x in same):
                raise ValueError(f"two different scenarios are named {_name(sc)!r}; their episodes would merge into one "
                                 "row: give each its own name (the name: field of a scenario file).")  # fmt: skip
    return flat


def _name(scenario) -> str:
    return scenario if isinstance(scenario, str) else scenario.name


def _batchable_groups(scenarios: list, env_kwargs: dict) -> list[list]:
    """The scenarios in groups that one batched env can hold (members must share
    :func:`~crobot_gym.envs.task.shared_settings`, the rule ``make_task`` applies), in order of
    first appearance. A scenario ``make_task`` refuses goes alone: its job reports why."""
    from crobot_gym.envs.task import make_task, shared_settings

    groups: list[tuple[tuple | None, list]] = []  # settings are compared with ==: not all of them hash
    for sc in scenarios:
        try:
            key = shared_settings(make_task(sc, **{k: v for k, v in env_kwargs.items() if k in _TASK_KEYS}).members[0])
        except ValueError:
            groups.append((None, [sc]))
            continue
        same = next((g for k, g in groups if k is not None and k == key), None)
        if same is None:
            groups.append((key, [sc]))
        else:
            same.append(sc)
    return [g for _, g in groups]


_TASK_KEYS = ("params", "nominal_params", "surface", "reference", "duration", "control_period", "torque_limit")


__all__ = [
    "BACKENDS", "BATCHED_BACKENDS", "ENGINES", "ENTRY_POINT_GROUP", "EpisodeRecord", "EvaluationResult", "Job", "PolicyFactory",
    "confidence_halfwidth", "default_policies", "describe_policy", "evaluate", "format_table", "get_policy_factory",
    "leaderboard", "list_policies", "MAX_BATCH_ARMS", "MAX_SEEDS", "load_policy_path", "make_env", "missing_requirements", "off_task_message", "off_task_pairs", "pivot_table", "register_policy", "run_batch",
    "run_job", "summarize", "unique_scenarios",
]  # fmt: skip
