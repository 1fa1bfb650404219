"""Elementary functions for code that runs on one arm (floats) and on batches (arrays).

For a float (a Python float or a NumPy ``float64`` scalar, its subclass) they call :mod:`math`,
which returns a Python float: the arithmetic that follows stays on Python floats, several times
faster than on NumPy scalars. Arrays go to NumPy. The values agree to the last bit or two.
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


def arctan2(y, x):
    return math.atan2(y, x) if isinstance(y, float) and isinstance(x, float) else np.arctan2(y, x)
