"""Elementary functions for code that runs on one arm (floats) and on batches (arrays).

For a Python float they call :mod:`math`, which returns a float: the arithmetic that follows
stays on Python floats, several times faster than on NumPy scalars. Anything else (arrays,
NumPy scalars) goes to NumPy. The values agree to the last bit or two.
"""

from __future__ import annotations

import math

import numpy as np


def cos(x):
    return math.cos(x) if type(x) is float else np.cos(x)


def sin(x):
    return math.sin(x) if type(x) is float else np.sin(x)


def sqrt(x):
    return math.sqrt(x) if type(x) is float else np.sqrt(x)


def arctan2(y, x):
    return math.atan2(y, x) if type(y) is float and type(x) is float else np.arctan2(y, x)
