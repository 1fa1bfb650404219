"""The BLAS kernels every published number was measured with, set before NumPy loads OpenBLAS.

OpenBLAS picks its kernels by the CPU when it is loaded: SkylakeX's on a machine with AVX-512,
Haswell's on the others (AMD's Zen uses those too). They round the n-link controllers' small matrix
products and solves differently, and a switching controller's episode on the three-link arm
amplifies that into its cost (``fixed_vsc`` on ``wall3:test_nominal``: 233 001 ± 23 177 against
233 065 ± 24 123 over 10 seeds). ``OPENBLAS_CORETYPE=Haswell`` asks for the Haswell kernels
everywhere; OpenBLAS reads it once, when NumPy loads it, so it is set here, by the package's
first import, unless NumPy is loaded already or the variable is set. :func:`blas_kernels` tells
which kernels the process got.
"""

from __future__ import annotations

import os
import sys

#: The OpenBLAS kernels of every published table.
CORETYPE = "Haswell"

if "numpy" not in sys.modules:
    os.environ.setdefault("OPENBLAS_CORETYPE", CORETYPE)


def blas_kernels() -> str | None:
    """The kernels of the process's OpenBLAS (``"Haswell"``, ``"SkylakeX"``...), None without one."""
    from threadpoolctl import threadpool_info

    return next((i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"), None)
