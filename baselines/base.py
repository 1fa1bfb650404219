"""What every scripted controller shares: built from a control context, maps obs to torque."""

from __future__ import annotations

import numpy as np

from crobot_gym.policy import ControlContext, Observation, split_observation


def as_matrix(value, size: int, name: str) -> np.ndarray:
    """A gain given as a scalar ``g`` (meaning ``g I``), a diagonal, or a full matrix."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        return float(a) * np.eye(size)
    if a.shape == (size,):
        return np.diag(a)
    if a.shape == (size, size):
        return a
    raise ValueError(f"gain {name} must be a scalar, a length-{size} diagonal or a {size}x{size} matrix; got shape {a.shape}.")


class Controller:
    """Base class of the scripted controllers.

    A controller is built from the nominal model, the control period and its gains (a
    ControlContext and a frozen dataclass); it never builds an env and never reads the plant's
    true parameters. ``controller(obs)`` returns the joint torques [N m], ``reset()`` clears its
    state, ``signals`` holds its internal signals after the last call.
    """

    name = "controller"

    def __init__(self, context: ControlContext, gains):
        self.context = context
        self.model = context.nominal
        self.dt = context.control_period
        self.gains = gains
        self.signals: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        self.signals = {}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.control(split_observation(obs))

    def control(self, o: Observation) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def force_command(self, o: Observation, K_lambda: np.ndarray) -> np.ndarray:
        """``lambda_c = lambda_d - K_lambda (lambda - lambda_d)`` (13)."""
        return o.lam_d - K_lambda @ (o.lam - o.lam_d)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"
