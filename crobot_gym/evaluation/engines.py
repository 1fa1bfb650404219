"""Where jobs run: in this process, in a local process pool, or on a Ray cluster."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager

from crobot_gym.evaluation.jobs import Job, run_batch, run_job

#: ``--engine`` names: how each job runs its episodes.
ENGINES = ("batched", "serial", "ray")


def runner(engine: str) -> Callable[[Job], list]:
    """The function that runs one job: batched (all seeds at once) or serial (one at a time)."""
    return run_batch if engine == "batched" else run_job


def run_local(jobs: list[Job], done: Callable[[int, list], None], run: Callable[[Job], list]) -> None:
    for i, job in enumerate(jobs):
        done(i, run(job))


def run_pool(jobs: list[Job], done: Callable[[int, list], None], run: Callable[[Job], list], workers: int) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run, job): i for i, job in enumerate(jobs)}
        try:
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            raise


@contextmanager
def ray_session(address: str, workers: int = 1, log_to_driver: bool = False):
    """Ray, connected to ``address`` (``"local"`` starts a cluster here with ``workers`` CPUs),
    shut down afterwards if this call started it; ``log_to_driver`` shows the tasks' output here.
    Without Ray: ``DependencyNotInstalled``."""
    try:
        import ray
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('--ray needs Ray: pip install -e ".[ray]" in the crobot-gym folder') from exc
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=log_to_driver)
        else:
            ray.init(address=address, log_to_driver=log_to_driver)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def run_ray(jobs: list[Job], done: Callable[[int, list], None], run: Callable[[Job], list], address: str, workers: int) -> None:
    with ray_session(address, workers) as ray:
        remote = ray.remote(run)
        refs = {remote.remote(job): i for i, job in enumerate(jobs)}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                done(refs[ref], ray.get(ref))
