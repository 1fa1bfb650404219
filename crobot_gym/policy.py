"""The one interface every controller and policy implements, and what it may be told.

A policy maps an observation of ``ConstrainedArm-v0`` to a torque and can be reset between
episodes; scripted controllers (``baselines``) and trained agents (``agents``) both implement
it, so one evaluation path scores them all. A policy may expose ``signals``: a dict of its
internal signals after the last call (for logging and figures).
"""

from __future__ import annotations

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


def split_observation(obs: np.ndarray) -> Observation:
    """Split an observation, ``(9,)`` or a batch ``(..., 9)``, into its named parts (each of
    shape ``(..., size)``)."""
    o = np.asarray(obs, dtype=float)
    return Observation(o[..., 0:2], o[..., 2:4], o[..., 4:5], o[..., 5:6], o[..., 6:7], o[..., 7:8], o[..., 8:9])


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
