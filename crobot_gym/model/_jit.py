"""What makes the model's one source run compiled: numba's ``register_jitable`` and overloads.

The model's formulas are written once, as plain Python functions of floats (or of NumPy arrays,
entry by entry). Python runs them as they are: on floats (one arm, the single env's fast path)
and on arrays (a batch, or any surface, the user's included). The batched kernels
(:func:`kernel`) compile the *same* functions with numba and loop over the arms, one call for a
whole batch instead of one NumPy call per term and stage (NumPy's cost per call on small arrays
was most of a batched step: docs/speed.md).

- :data:`jitable` (numba's ``register_jitable``) marks a formula that a kernel may call: called
  from Python it is the plain function;
- :func:`compiled_as` gives a Python function that cannot compile as it stands (it branches on
  the type of its argument, or calls a method) the body a kernel runs instead, written with the
  same formulas: :mod:`crobot_gym.model._scalar`'s functions become :mod:`math`'s, a surface's
  ``grad`` a switch over the built-in surfaces' formula functions;
- :func:`kernel` compiles a batched loop (cached on disk, so a process after the first loads it).

**The same bits as NumPy.** A kernel does the arithmetic of the NumPy code it replaces, operation
by operation: numba's default (no ``fastmath``) neither reassociates nor fuses a multiply and an
add, ``math.cos`` and ``math.sin`` are the C library's, as NumPy's are (``tests/test_model.py``),
and division by zero gives ``inf`` or NaN as in NumPy (``error_model="numpy"``).
``tests/test_jit.py`` checks every kernel against its Python run bit for bit, and the two-link
pinned tables (``tests/test_published*.py``) did not move when the kernels came in (the
``n``-joint model's sums run in another order than its NumPy form's did: the three-link tables
were re-measured, docs/tasks.md).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import signal
import threading
from pathlib import Path

import numpy as np
from numba import njit
from numba.extending import overload, register_jitable

from crobot_gym.model import _scalar

try:  # the C functions under the signal module's: its wrappers convert to enums, 4-6 us a call against 0.1-0.2
    from _signal import getsignal as _getsignal
    from _signal import signal as _setsignal
except ImportError:  # pragma: no cover - another Python implementation
    _getsignal, _setsignal = signal.getsignal, signal.signal

#: A formula a kernel may call; called from Python it is the plain function.
jitable = register_jitable


def _sources_stamp() -> str:
    """A digest of every source file of :mod:`crobot_gym.model` and :mod:`crobot_gym.perturbations`
    (whose kernels compile the plant torques' formulas with the model's): a kernel compiles the
    formulas of several of them, and numba's own cache stamp is the kernel's file alone (its
    index key, the kernel's own bytecode: a change in a function it calls, in its file or another,
    would load the stale version)."""
    digest = hashlib.sha256()
    package = Path(__file__).parent.parent
    for path in sorted([*(package / "model").glob("*.py"), *(package / "perturbations").glob("*.py")]):
        digest.update(path.parent.name.encode() + b"/" + path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


_STAMP = _sources_stamp()


def kernel(fn, **options):
    """``fn`` compiled as a batched kernel: nopython, NumPy's division rules, cached on disk (a
    process after the first loads it) under a stamp of every file of the model, so that an edit
    of a formula in another file than the kernel's recompiles it (numba's own stamp is the
    modification time of the kernel's file; where its cache has not the expected layout, the
    kernel is compiled in every process instead: slower to start, never stale). ``options``:
    more of numba's ``njit`` options (:func:`inlined`). Its compiling or loading, at its first call,
    runs with the signal handlers deferred (:func:`_loaded_unsignalled`)."""
    dispatcher = njit(cache=True, error_model="numpy", **options)(fn)
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        cache_file._source_stamp = _STAMP
    else:  # pragma: no cover - another numba's cache layout
        dispatcher = njit(cache=False, error_model="numpy", **options)(fn)
    return _loaded_unsignalled(dispatcher)


def _loaded_unsignalled(dispatcher):
    """``dispatcher`` with its compiling or loading in :func:`unsignalled`: a signal that comes
    while numba compiles the kernel or loads it from the disk cache (LLVM's calls, a few ms a
    kernel, 10-20 of them in the first 0.1 s of a run) is handled as the load ends, before the
    kernel runs. Before, a Ctrl-C there raised inside llvmlite and left numba's state broken: a
    signalled ``crobot-eval`` died of a segmentation fault (test_fuzz's SIGINT 10 ms after
    ``--out`` appeared, once in a clean clone's CI). numba's dispatcher calls its
    ``_compile_for_args`` only when no compiled version fits the arguments, so a call of a loaded
    kernel is unchanged."""
    compile_for_args = dispatcher._compile_for_args

    def compile_unsignalled(*args, **kws):
        return unsignalled(lambda: compile_for_args(*args, **kws))

    dispatcher._compile_for_args = compile_unsignalled
    return dispatcher


def inlined(fn):
    """``fn`` compiled as :func:`kernel` compiles it, and inlined into every kernel that calls it
    (numba's ``inline="always"``, on its intermediate representation: the same operations in the
    same order, so the same bits, ``tests/test_jit.py``). For the small functions of one arm that
    the ``n``-joint kernels call at every stage: a call from one compiled function to another
    passes each array with its reference count, and those calls took about a quarter of the
    ``n``-joint forward dynamics' time (docs/speed.md)."""
    return kernel(fn, inline="always")


def uncounted(fn):
    """``fn`` compiled as :func:`kernel` compiles it, without numba's reference counts of arrays
    (its ``_nrt=False``): for the loops over a batch's arms that a kernel calls once, which make
    no array (theirs are views of the outputs and the workspace they are given) and return none.
    In a counted function every array passed on, every view and every tuple of arrays unpacked
    costs an atomic increment and decrement of a count (``perf`` showed a third of the ``n``-joint
    period's time in the two functions that do it, docs/speed.md); without the counts a view is an
    index computation. An ``uncounted`` function that made an array would leak it, and one that
    returned a view would free its base too early: do neither."""
    return kernel(fn, _nrt=False)


def compiled_as(py_fn):
    """Register the decorated function as what kernels run for ``py_fn`` (an ``overload`` whose
    implementation does not depend on the argument types)."""

    def register(impl):
        def typer(*args, **kwargs):
            return impl

        typer.__signature__ = inspect.signature(impl)  # numba matches the two signatures
        overload(py_fn, jit_options={"error_model": "numpy"})(typer)
        return impl

    return register


def is_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is an interrupt (Ctrl-C, or a SIGTERM handler's ``KeyboardInterrupt``): the
    ``KeyboardInterrupt`` itself, or the ``SystemError`` numba raises in its place when the signal
    handler ran while a compiled kernel was calling back into Python (the interrupt is in the
    error's chain of causes). A run that saves what finished on an interrupt tests with this."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        if not isinstance(exc, SystemError):
            return False
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


@kernel
def _start_kernel(n):
    """The smallest kernel that allocates (so numba's runtime is loaded with it): :func:`start`."""
    return np.zeros(n)


def start() -> None:
    """Start numba in this process: load one kernel, and with it numba's own start-up (its runtime,
    compiled by LLVM, 0.3-0.5 s). A signal's handler that ran inside it broke the start-up off,
    the kernel not loaded, or, inside one of LLVM's callbacks into Python, was printed and lost
    (the run went on to its end after a Ctrl-C): the kernel loads in :func:`unsignalled`, so a
    signal's handler runs as the start-up ends.
    ``crobot-eval`` calls this before it creates its folder and takes Ctrl-C and SIGTERM, so that
    numba starts outside the run."""
    unsignalled(_start_kernel, 1)


#: The signals whose Python handlers wait while a kernel runs in :func:`unsignalled` (those a run
#: or a user may handle in Python: Ctrl-C, a job's SIGTERM, a timer).
_DEFERRED = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGALRM", "SIGUSR1", "SIGUSR2")
                  if hasattr(signal, name))  # fmt: skip


def unsignalled(kernel, *args):
    """``kernel(*args)`` with the Python signal handlers deferred until it returns (in the main
    thread, where Python runs them). A pending handler runs wherever Python code runs during the
    call: in numba's reading of the arguments (a typed List's type is found by Python code), where
    its ``KeyboardInterrupt`` comes out as a ``SystemError`` ("returned a result with an exception
    set"), in the ``objmode`` call of ``np.tanh`` where NumPy's loop is not had
    (:func:`crobot_gym.perturbations.compiled.tanh_loop`), where it came out as a ``TypeError``
    ("add_friction expected 1 argument, got 0": a signalled ``crobot-eval`` printed a traceback
    instead of saving what was done), and in LLVM's callbacks while numba starts (:func:`start`),
    where it was printed and lost. So each handler is swapped for one that notes the signal, and
    the noted signals go to the real handlers as the kernel returns: a period is interrupted
    before it changed the env. (Holding the signals with ``pthread_sigmask`` is not enough: the
    OS delivers a process's signal to a thread that does not hold it, numba's or BLAS's, and
    Python still runs the handler in the main thread.)"""
    if threading.current_thread() is not threading.main_thread():
        return kernel(*args)
    noted: list = []
    swapped = []
    for sig in _DEFERRED:
        handler = _getsignal(sig)
        if callable(handler):
            _setsignal(sig, lambda s, frame: noted.append((s, frame)))
            swapped.append((sig, handler))
    try:
        return kernel(*args)
    finally:
        for sig, handler in swapped:
            _setsignal(sig, handler)
        handlers = dict(swapped)
        for s, frame in noted:  # the first one that raises (a KeyboardInterrupt) ends the step
            handlers[s](s, frame)


def kernel_array(x):
    """``x`` as a kernel takes it: a C-contiguous, writable float64 array. numba compiles a kernel
    for each layout and for read-only arrays apart (a ``np.broadcast_to`` view is one): passing one
    kind keeps each kernel at one compiled version, the one :func:`crobot_gym.model.compile_kernels`
    compiles."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    return x if x.flags.writeable else x.copy()


@compiled_as(_scalar.cos)
def _cos(x):
    return math.cos(x)


@compiled_as(_scalar.sin)
def _sin(x):
    return math.sin(x)


@compiled_as(_scalar.sqrt)
def _sqrt(x):
    return math.sqrt(x)


@compiled_as(_scalar.arccos_or_nan)
def _arccos_or_nan(c):
    return math.acos(c) if -1.0 <= c <= 1.0 else math.nan


@compiled_as(_scalar.arctan2)
def _arctan2(y, x):
    return math.atan2(y, x)
