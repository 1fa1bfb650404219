"""Elementary functions for code that runs on one arm (floats) and on batches (arrays).

For a float (a Python float or a NumPy ``float64`` scalar, its subclass) they call :mod:`math`,
which returns a Python float: the arithmetic that follows stays on Python floats, several times
faster than on NumPy scalars. Arrays go to NumPy.

**The same bits on every CPU.** NumPy picks its loops by the CPU: on one with AVX-512 its
``arccos`` and ``arctan2`` of float64 are other implementations than the C library's, a few
units in the last place apart (on 2e5 random arguments, 18 938 of ``arccos`` and 10 207 of
``arctan2`` differed), and an episode of a switching controller amplifies that into its cost
(``fixed_vsc`` on the wall's ``test_nominal``, seed 3: 933.357 against 933.506). Without
AVX-512 NumPy calls the C library, as :mod:`math` does. So :func:`arccos` and :func:`arctan2`
check once, at import, whether NumPy's loop gives the C library's values on a probe of
arguments, and use it if so (the fast path, bit for bit what :mod:`math` gives); otherwise they
call :mod:`math` element by element (about 0.1 us an element, 0.08 ms for 1024). A batch then gets the same
bits on every machine, the single env's :mod:`math` ones, and the published tables reproduce on
every CPU. ``sin``, ``cos`` and ``sqrt`` agree with :mod:`math` on every CPU (``sqrt`` is exact;
NumPy's ``sin`` and ``cos`` are one implementation everywhere), as ``tests/test_model.py``
checks. (NumPy's ``tanh``, which the friction runtimes use on batches, is one implementation on
every CPU too, but not the C library's: 51 741 of 2e5 values differ from ``math.tanh``, so the
single env and a batch of arms with friction agree to rounding, not to the bit.)
"""

from __future__ import annotations

import math

import numpy as np


def cos(x):
    return math.cos(x) if isinstance(x, float) else np.cos(x)


def sin(x):
    return math.sin(x) if isinstance(x, float) else np.sin(x)


def sqrt(x):
    return math.sqrt(x) if isinstance(x, float) else np.sqrt(x)


def _acos_or_nan(c: float) -> float:
    return math.acos(c) if -1.0 <= c <= 1.0 else math.nan  # NaN (out of reach) outside [-1, 1], NaN for NaN


def _probe():
    """Arguments that cover the branches of an ``arccos`` and ``arctan2`` implementation."""
    rng = np.random.default_rng(20261219)
    c = np.concatenate([rng.uniform(-1.0, 1.0, 4000), np.linspace(-1.0, 1.0, 2001), rng.uniform(-1e-3, 1e-3, 500),
                        1.0 - rng.uniform(0.0, 1e-3, 500), -1.0 + rng.uniform(0.0, 1e-3, 500)])  # fmt: skip
    y, x = rng.normal(0.0, 3.0, 4000), rng.normal(0.0, 3.0, 4000)
    return c, y, x


def _numpy_is_libm() -> tuple[bool, bool]:
    """Whether NumPy's ``arccos`` and ``arctan2`` give :mod:`math`'s values on :func:`_probe`."""
    c, y, x = _probe()
    with np.errstate(invalid="ignore"):
        acos_ok = np.array_equal(np.arccos(c), [_acos_or_nan(v) for v in c.tolist()])
    atan2_ok = np.array_equal(np.arctan2(y, x), [math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())])
    return acos_ok, atan2_ok


NUMPY_ARCCOS_IS_LIBM, NUMPY_ARCTAN2_IS_LIBM = _numpy_is_libm()


def arccos_or_nan(c):
    """``arccos`` [rad], NaN outside ``[-1, 1]`` (no warning); :mod:`math`'s value on every CPU."""
    if isinstance(c, float):
        return _acos_or_nan(c)
    if NUMPY_ARCCOS_IS_LIBM:
        with np.errstate(invalid="ignore"):
            return np.arccos(c)
    a = np.asarray(c, dtype=float)
    flat = a.ravel()
    with np.errstate(invalid="ignore"):
        out = np.fromiter(map(math.acos, np.clip(flat, -1.0, 1.0).tolist()), float, flat.size)  # NaN stays NaN
        out[np.abs(flat) > 1.0] = math.nan
    return out.reshape(a.shape)


def arctan2(y, x):
    """``arctan2`` [rad]; :mod:`math`'s value on every CPU."""
    if isinstance(y, float) and isinstance(x, float):
        return math.atan2(y, x)
    if NUMPY_ARCTAN2_IS_LIBM:
        return np.arctan2(y, x)
    y, x = np.broadcast_arrays(np.asarray(y, dtype=float), np.asarray(x, dtype=float))
    return np.fromiter(map(math.atan2, y.ravel().tolist(), x.ravel().tolist()), float, y.size).reshape(y.shape)
