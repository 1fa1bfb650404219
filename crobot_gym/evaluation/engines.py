"""Where jobs run: in this process, in a local process pool, or on a Ray cluster."""

from __future__ import annotations

import sys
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


def _ignore_interrupts() -> None:
    """A pool worker's start: Ctrl-C (sent to the whole process group) is the parent's to handle;
    it ends the pool with SIGTERM."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_indexed(item: tuple) -> tuple[int, list]:
    i, run, job = item
    return i, run(job)


def check_spawnable() -> None:
    """Refuse (``ValueError``) a process pool when this program's main module cannot be read
    again by a spawned worker (``python - < script``, ``python -c``'s stdin variants): each
    worker would fail at its start, and ``multiprocessing.Pool`` starts another, for ever."""
    import os

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if path is not None and not os.path.exists(path):
        raise ValueError(f"workers > 1 starts processes that import this program's main module, {path!r}, which is "
                         "not a file they can read (a script piped to python?): save it to a file and run that, "
                         "or use workers=1.")  # fmt: skip


def run_pool(jobs: list[Job], done: Callable[[int, list], None], run: Callable[[Job], list], workers: int) -> None:
    """The jobs in ``workers`` spawned processes, each result handed to ``done`` as it ends.
    An interrupt (``KeyboardInterrupt``) terminates the workers at once and is raised again:
    the workers ignore Ctrl-C, so that the pool is stopped by this process, never half."""
    import multiprocessing as mp
    import signal

    check_spawnable()
    # Ctrl-C is ignored while the workers are started: an ignored signal stays ignored across their
    # exec, so one that reaches them while they import (before their initializer runs) cannot kill
    # them with a traceback. One pressed in those few milliseconds is lost; press it again.
    import threading

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        pool = mp.get_context("spawn").Pool(workers, initializer=_ignore_interrupts)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    try:
        for i, out in pool.imap_unordered(_run_indexed, [(i, run, job) for i, job in enumerate(jobs)]):
            done(i, out)
        pool.close()
    except BaseException:
        previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            pool.terminate()
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
        raise
    finally:
        pool.join()


#: Seconds to wait for a Ray cluster's port to answer before refusing its address.
RAY_CONNECT_TIMEOUT = 5.0


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Refuse (``ValueError``) a ``host:port`` or ``ray://host:port`` address whose port does not
    answer within ``timeout`` seconds: Ray itself retries such an address for many minutes, deaf
    to SIGTERM. ``local`` and ``auto`` are left to Ray (``auto`` fails at once without a cluster)."""
    import socket

    if address in ("local", "auto"):
        return
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--ray takes 'local', 'auto', 'host:port' or 'ray://host:port', got {address[:60]!r}.")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(f"no Ray cluster answers at {address[:60]} ({exc.strerror or exc}); start one there "
                         "(ray start --head), or use --ray local.") from None


@contextmanager
def ray_session(address: str, workers: int = 1, log_to_driver: bool = False):
    """Ray, connected to ``address`` (``"local"`` starts a cluster here with ``workers`` CPUs),
    shut down afterwards if this call started it; ``log_to_driver`` shows the tasks' output here.
    Without Ray: ``DependencyNotInstalled``; an address that does not answer: ``ValueError``; one
    that answers but is no Ray cluster: ``ConnectionError``."""
    try:
        import ray
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('--ray needs Ray: pip install -e ".[ray]" in the crobot-gym folder') from exc
    started = False
    if not ray.is_initialized():
        check_ray_address(address)
        try:
            if address == "local":
                ray.init(num_cpus=max(workers, 1), include_dashboard=False, log_to_driver=log_to_driver)
            else:
                ray.init(address=address, log_to_driver=log_to_driver)
        except (ConnectionError, RuntimeError) as exc:  # an address that answers but is no Ray cluster
            raise ConnectionError(f"cannot connect to a Ray cluster at {address[:60]} ({str(exc).splitlines()[0][:120]}); "
                                  "check the address, or use --ray local.") from None  # fmt: skip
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
