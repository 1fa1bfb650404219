"""Run this project's programs in processes forked from one that has already loaded them.

A new process that runs ``crobot-eval`` spends 1.5-2 s before its first episode: Python, the
package's imports (NumPy, gymnasium, numba, SciPy, matplotlib: 1.3 s), numba's start-up and the
loads of its kernels from the disk cache; one that runs rl-zoo3 spends 3 s importing it.
``tests/test_docs.py`` runs some forty documented commands and ``tests/test_agents.py`` four
rl-zoo3 command lines, each in its own process.

The server is multiprocessing's ``forkserver``, started once by the first :func:`run` of a test
process. Before it forks any child it imports ``tests/preloaded.py``, which calls :func:`warm`: it
loads the package, the CLI, the report, pyplot, SB3 (and torch) and rl-zoo3's ``train``, and
every kernel, so that a command's process starts with all of that done. A child then runs the
command as its program would:

- ``python FILE ARGS``, ``python -m MODULE ARGS``, ``python -c CODE``: the file or code as the
  interpreter runs it, as ``__main__``, with its ``sys.argv`` and ``sys.path``;
- ``crobot-eval ARGS`` (any of :data:`PROGRAMS`): its console script, a Python file in the
  interpreter's ``bin``, run so;

in the command's folder, with its environment, its output in files, exiting with the program's
code (an uncaught exception prints its traceback and exits 1, as in a new process). One thing a
child does not do at its end: run ``atexit`` handlers (multiprocessing ends it with ``os._exit``,
after flushing stdout and stderr); the project registers none.

What the children share with the server, and a new process would not have: the modules it
imported, with their import-time state (the package's registries as importing it leaves them:
:func:`warm` registers no scenario, family or policy; gymnasium's registry with the envs those
imports register; the loaded kernels), and the environment of those imports (``MPLBACKEND=Agg``
and the ``OPENBLAS_CORETYPE`` that ``crobot_gym`` sets, as every documented command gets).
``CROBOT_DOCS_SUBPROCESS=1`` runs every command of ``tests/test_docs.py`` in a new process instead.
"""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
from pathlib import Path

#: The project's programs (pyproject.toml's ``[project.scripts]``) and the interpreter.
PROGRAMS = ("crobot-eval", "crobot-train", "crobot-export", "crobot-report", "python", "python3")


@functools.cache
def _fresh_sys_path() -> tuple[str, ...]:
    """``sys.path`` of a new interpreter, past its first entry (the script's folder)."""
    out = subprocess.run([sys.executable, "-c", "import json, sys; print(json.dumps(sys.path[1:]))"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    return tuple(json.loads(out.stdout))


def _script(program: str) -> Path:
    """The console script of ``program`` in this interpreter's ``bin`` (as the command's ``PATH`` finds it)."""
    return Path(sys.executable).parent / program


def _child(argv: list[str], cwd: str, env: dict[str, str], out: str, err: str, sys_path: tuple[str, ...]) -> None:
    """The command's process: its folder, environment, output files and arguments, then its program."""
    import runpy
    import types

    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    for fd, path in ((1, out), (2, err)):
        f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(f, fd)
        os.close(f)
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)  # noqa: SIM115 - the process's own stdout
    sys.stderr = open(2, "w", encoding="utf-8", closefd=False, buffering=1)  # noqa: SIM115
    sys.modules.pop("__mp_main__", None)  # multiprocessing's name for the server's main module
    main = types.ModuleType("__main__")
    sys.modules["__main__"] = main
    args = argv[1:]
    if argv[0] not in ("python", "python3"):  # a console script runs as the file it is: python bin/<program> ARGS
        args = [str(_script(argv[0])), *args]
    if args[0] == "-c":
        sys.argv, sys.path[:] = ["-c", *args[2:]], ["", *sys_path]
        exec(compile(args[1], "<string>", "exec"), main.__dict__)
    elif args[0] == "-m":
        sys.argv, sys.path[:] = [args[1], *args[2:]], [os.getcwd(), *sys_path]
        runpy.run_module(args[1], run_name="__main__", alter_sys=True)
    else:
        path = os.path.abspath(args[0])
        sys.argv, sys.path[:] = list(args), [os.path.dirname(path), *sys_path]
        main.__file__ = path
        exec(compile(Path(path).read_text(), path, "exec"), main.__dict__)
    sys.exit(0)


def runnable(argv: list[str]) -> bool:
    """Whether :func:`run` runs ``argv`` itself: a console script of :data:`PROGRAMS`, or the
    interpreter with a file, ``-m MODULE`` or ``-c CODE`` and no other option."""
    if not argv or argv[0] not in PROGRAMS:
        return False
    if argv[0] in ("python", "python3"):
        return len(argv) >= 2 and (not argv[1].startswith("-") or (argv[1] in ("-m", "-c") and len(argv) >= 3))
    return _script(argv[0]).is_file()


@functools.cache
def _server():
    """multiprocessing's forkserver context, its server started with ``tests/preloaded.py`` loaded.
    Python 3.11's server does not read the ``sys.path`` it is given, and leaves out a preloaded
    module it cannot import without a word: it starts with this folder on ``PYTHONPATH`` (its
    children set their own ``sys.path`` and environment), and ``tests/test_docs.py`` checks that a
    child has the kernels loaded."""
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["preloaded"])
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parent), *([before] if before else [])])
    try:
        forkserver.ensure_running()
    finally:
        if before is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = before
    return ctx


#: Whether this platform has multiprocessing's forkserver (POSIX); without it :func:`run` starts
#: a new process for each command.
AVAILABLE = "forkserver" in multiprocessing.get_all_start_methods()


def run(argv: list[str], cwd: Path, env: dict[str, str], timeout: float) -> subprocess.CompletedProcess:
    """``argv`` (:func:`runnable`) run in ``cwd`` with ``env`` by a child of the server (in a new
    process where there is no forkserver: :data:`AVAILABLE`)."""
    if not AVAILABLE:
        program = sys.executable if argv[0] in ("python", "python3") else argv[0]
        return subprocess.run([program, *argv[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    ctx = _server()
    with tempfile.TemporaryDirectory(prefix="preload-") as d:  # the output beside, not in, the command's folder
        out, err = Path(d) / "stdout", Path(d) / "stderr"
        p = ctx.Process(target=_child, args=(argv, str(cwd), env, str(out), str(err), _fresh_sys_path()))
        p.start()
        p.join(timeout)
        if p.exitcode is None:
            p.kill()
            p.join()
            raise subprocess.TimeoutExpired(argv, timeout)
        stdout, stderr = out.read_text(errors="replace"), err.read_text(errors="replace")
    return subprocess.CompletedProcess(argv, p.exitcode, stdout, stderr)


def warm() -> None:
    """What the server loads for its children (``tests/preloaded.py``, which it imports, calls it)."""
    os.environ.setdefault("MPLBACKEND", "Agg")  # as doc_commands.run gives every command
    import importlib

    for name in ("matplotlib.pyplot", "crobot_gym.cli", "crobot_gym.report", "crobot_gym.evaluation"):
        importlib.import_module(name)
    for name in ("stable_baselines3", "rl_zoo3.train"):  # and torch: importing them starts no thread pool,
        try:  # so the children fork safely
            importlib.import_module(name)
        except ImportError:  # an install without the training extras: its commands import them themselves
            pass
    from crobot_gym import model, perturbations

    model.compile_kernels()  # loads them from numba's disk cache (tests/conftest.py filled it)
    perturbations.compile_kernels()
    import gc

    gc.freeze()
