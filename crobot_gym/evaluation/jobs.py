"""Episodes to run, and running them: one episode on the single env (:func:`run_job`), or every
seed of one policy on one scenario at once on the batched env (:func:`run_batch`)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym

from crobot_gym.envs import env_id, make_vector_env
from crobot_gym.episodes import force_unit
from crobot_gym.evaluation.records import EpisodeRecord
from crobot_gym.evaluation.registry import get_policy_factory
from crobot_gym.metrics import compute_metrics
from crobot_gym.rollout import Rollout, run_batched_episodes, run_episode

#: Backend names of the evaluation: ``name -> gym.make keywords``.
BACKENDS = {
    "analytic": {"backend": "analytic"},
    "mujoco": {"backend": "mujoco", "surface_model": "bilateral"},
    "mujoco_contact": {"backend": "mujoco", "surface_model": "contact"},
}
#: One line per backend, for ``crobot-eval --list``.
BACKEND_DESCRIPTIONS = {
    "analytic": "the exact reduced-order model, RK4 on the constraint manifold (batched by default)",
    "mujoco": "MuJoCo, the surface as a bilateral equality constraint (needs the mujoco extra)",
    "mujoco_contact": "MuJoCo, the surface as a rigid drum with soft contact the arm can leave (mujoco extra)",
}
#: Backends the batched engine runs batched; the others run one episode at a time.
BATCHED_BACKENDS = ("analytic",)


def make_env(scenario, backend: str = "analytic", **env_kwargs) -> gym.Env:
    """``gym.make("ConstrainedArm-v1")`` (``ConstrainedArm3Wall-v1`` for a three-link scenario)
    for a scenario (name or object) and an evaluation backend name: ``analytic``, ``mujoco``
    (bilateral equality), ``mujoco_contact`` (drum)."""
    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}; known backends: {', '.join(BACKENDS)}.")
    ident = env_id(scenario=scenario, **env_kwargs)
    if ident != "ConstrainedArm-v1":
        env_kwargs = {"task": None, **env_kwargs}  # the scenario names its task ("wall3:test_hard")
    return gym.make(ident, scenario=scenario, **BACKENDS[backend], **env_kwargs)


@dataclass(frozen=True)
class Job:
    """Episodes to run: every policy x scenario x seed of it, on one backend. Picklable, so it
    can go to another process or a Ray worker.

    Attributes:
        policies: ``(name, factory)`` pairs (``factory`` ``None``: resolve ``name`` where it runs).
        scenarios: names or :class:`~crobot_gym.scenarios.Scenario` objects, resolved where the
            job runs (so a re-registered name runs its new plant).
        seeds: episode seeds.
        backend: evaluation backend name.
        env_kwargs: extra env keywords, as sorted ``(key, value)`` pairs.
        keep_rollout: per seed, whether to return its rollouts.
    """

    policies: tuple
    scenarios: tuple
    seeds: tuple[int, ...]
    backend: str
    env_kwargs: tuple
    keep_rollout: tuple[bool, ...]

    def cases(self):
        """``(policy name, factory, scenario, seed, keep)`` in record order."""
        for name, factory in self.policies:
            for sc in self.scenarios:
                for seed, keep in zip(self.seeds, self.keep_rollout):
                    yield name, factory, sc, seed, keep


def _record(name: str, scenario, seed: int, backend: str, r: Rollout, unit: str | None = None) -> EpisodeRecord:
    return EpisodeRecord(name, scenario if isinstance(scenario, str) else scenario.name, seed, backend, compute_metrics(r),
                         unit or force_unit(scenario), compute_us_per_step=float(r.compute_us_per_step), steps=r.steps,
                         terminated=r.terminated, termination=r.termination)  # fmt: skip


#: BLAS threads while a job runs its episodes. A learned policy's layers are small matrix products
#: (50 arms x 256 x 256), which OpenBLAS splits over every core; beside any other process (a pool's
#: other worker, a training run) each product then waits for a time slice: 16 ms instead of 0.25 ms
#: (benchmarks/speed.py, "BLAS threads"). One thread per job keeps them at their own cost.
BLAS_THREADS = 1


def _blas_threads(run):
    """``run`` under :data:`BLAS_THREADS` BLAS threads (threadpoolctl, the limit scikit-learn uses)."""
    import functools

    @functools.wraps(run)
    def limited(job):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(BLAS_THREADS, user_api="blas"):
            return run(job)

    return limited


def _factory(name: str, factory):
    return factory if factory is not None else get_policy_factory(name)


@_blas_threads
def run_job(job: Job) -> list[tuple[EpisodeRecord, Rollout | None]]:
    """Run the job's episodes one at a time on the single env (one env per scenario)."""
    out, envs = [], {}
    try:
        for name, factory, sc, seed, keep in job.cases():
            key = id(sc)
            if key not in envs:
                envs[key] = make_env(sc, job.backend, **dict(job.env_kwargs))
            env = envs[key]
            r = run_episode(env, _factory(name, factory)(env.unwrapped.control_context), seed=seed)
            out.append((_record(name, sc, seed, job.backend, r), r if keep else None))
    finally:
        for env in envs.values():
            env.close()
    return out


@_blas_threads
def run_batch(job: Job) -> list[tuple[EpisodeRecord, Rollout | None]]:
    """Run all the job's episodes at once on one batched env: arm by arm, policy x scenario x
    seed, each policy acting on its block of arms (a policy that takes batches serves its whole
    block). The scenarios must share what controllers are told and the timing (the evaluation
    groups them so). Backends that are not batched run :func:`run_job`."""
    if job.backend not in BATCHED_BACKENDS:
        return run_job(job)
    cases = list(job.cases())
    per_policy = len(job.scenarios) * len(job.seeds)
    members = [j for _ in job.policies for j in range(len(job.scenarios)) for _ in job.seeds]
    venv = make_vector_env(len(cases), scenario=list(job.scenarios), arm_members=members,
                           **BACKENDS[job.backend], **dict(job.env_kwargs))  # fmt: skip
    ctx = venv.control_context
    spec = [((lambda f=_factory(name, factory): f(ctx)), per_policy) for name, factory in job.policies]
    rollouts = run_batched_episodes(venv, spec, [c[3] for c in cases], keep_signals=any(job.keep_rollout))
    units = {id(sc): force_unit(sc) for sc in job.scenarios}
    return [(_record(name, sc, seed, job.backend, r, units[id(sc)]), r if keep else None)
            for (name, _, sc, seed, keep), r in zip(cases, rollouts)]  # fmt: skip
