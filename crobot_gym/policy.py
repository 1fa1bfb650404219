"""The one interface every controller and policy implements, and what it may be told.

A policy maps an observation of ``ConstrainedArm-v1`` to a torque and can be reset between
episodes; scripted controllers (``baselines``) and trained agents (``agents``) both implement
it, so one evaluation path scores them all. A policy may expose ``signals``: a dict of its
internal signals after the last call (for logging and figures).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from crobot_gym.model.constrained import ConstrainedModel

#: Names of the observation entries, in order (see ``ConstrainedArmEnv``'s docstring).
OBS_NAMES = ("q1", "q2", "qd1", "qd2", "lambda", "q1d", "qd1d", "qdd1d", "lambda_d")


class Observation(NamedTuple):
    """An observation split into named parts, as arrays shaped for the reduced model."""

    q: np.ndarray  #: (n,) joint angles [rad]
    qd: np.ndarray  #: (n,) joint velocities [rad/s]
    lam: np.ndarray  #: (m,) measured multiplier [N/m]
    q1d: np.ndarray  #: (k,) desired free joint angle [rad]
    qd1d: np.ndarray  #: (k,) [rad/s]
    qdd1d: np.ndarray  #: (k,) [rad/s^2]
    lam_d: np.ndarray  #: (m,) desired multiplier [N/m]


def observation_size(n: int = 2, m: int = 1) -> int:
    """Length of the observation of an arm of ``n`` joints and ``m`` constraints (``k = n - m``
    free joints): ``q, q'`` (``2n``), ``lambda`` (``m``), ``q1d, q1d', q1d''`` (``3k``), ``lambda_d``
    (``m``). 9 for the paper's arm."""
    return 2 * n + 2 * m + 3 * (n - m)


def split_observation(obs: np.ndarray, n: int = 2, m: int = 1) -> Observation:
    """Split an observation, ``(size,)`` or a batch ``(..., size)`` (``size`` =
    :func:`observation_size`, 9 for the paper's arm), into its named parts (each of shape
    ``(..., part)``), in the order of :class:`Observation`."""
    o = np.asarray(obs, dtype=float)
    return Observation(*(o[..., s] for s in _parts(n, m)))


@functools.lru_cache(maxsize=None)
def _parts(n: int, m: int) -> tuple[slice, ...]:
    """The slices of :class:`Observation`'s parts (computed once per arm shape: a controller
    splits an observation at every call)."""
    k = n - m
    ends = np.cumsum([0, n, n, m, k, k, k, m]).tolist()
    return tuple(slice(a, b) for a, b in zip(ends[:-1], ends[1:]))


@dataclass(frozen=True)
class ControlContext:
    """What a scenario tells a controller: never the plant's true parameters.

    Attributes:
        nominal: the nominal constrained model (nominal parameters and surface).
        control_period: the sampling period [s].
        torque_limit: the actuator limit per joint [N m].
    """

    nominal: ConstrainedModel
    control_period: float
    torque_limit: float


@runtime_checkable
class Policy(Protocol):
    """``policy(obs) -> torque [N m]``: shape ``(9,) -> (2,)`` for one arm; a policy that also
    takes a batch maps ``(N, 9) -> (N, 2)``. ``policy.reset()`` before each episode."""

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...

    def reset(self) -> None: ...
