"""What every scripted controller shares: built from a control context, maps obs to torque.

Every controller runs on one arm or on a batch with the same code: ``controller(obs)`` takes an
observation of shape ``(9,)`` and returns ``(2,)``, or takes ``(N, 9)`` (N arms, e.g. from the
batched env) and returns ``(N, 2)``, with its state (adapted gains, ...) kept per arm.

They are written for ``n`` joints and ``m`` constraints as the paper states them, in matrix form
on the nominal model's ``J``, ``L``, ``L'``, ``D``, ``B``, ``G``: the two-link arm (``n = 2``,
``k = m = 1``, observations of 9) is one instance; an arm of ``n`` joints
(:class:`~crobot_gym.model.planar.PlanarConstrainedModel`) takes observations of
:func:`~crobot_gym.policy.observation_size` ``(n, m)`` and returns ``n`` torques.
"""

from __future__ import annotations

import numpy as np

from crobot_gym.policy import ControlContext, Observation, observation_size, split_observation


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


def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Matrix times vector over batch dimensions: ``(..., i, j), (..., j) -> (..., i)``."""
    return (A @ x[..., None])[..., 0]


def mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Transposed matrix times vector: ``(..., j, i), (..., j) -> (..., i)``."""
    return (x[..., None, :] @ A)[..., 0, :]


class Controller:
    """Base class of the scripted controllers.

    A controller is built from the nominal model, the control period and its gains (a
    ControlContext and a frozen dataclass); it never builds an env and never reads the plant's
    true parameters. ``controller(obs)`` returns the joint torques [N m] (one arm or a batch,
    see the module docstring), ``reset()`` clears its state (``reset(indices)`` only that of
    those arms of a batch), ``signals`` holds its internal signals after the last call.

    Subclasses with state list its initial value per arm in :meth:`initial_state` and keep it
    in ``self.state`` (a dict of arrays with the batch shape first), created at the first call.
    """

    name = "controller"
    batched = True  #: takes ``(N, 9)`` batches (the evaluation's batched engine relies on it)

    def __init__(self, context: ControlContext, gains):
        self.context = context
        self.model = context.nominal
        self.dt = context.control_period
        self.gains = gains
        self.signals: dict[str, np.ndarray] = {}
        self.state: dict[str, np.ndarray] | None = None
        self._obs_size = observation_size(self.model.n, self.model.m)

    def initial_state(self) -> dict[str, np.ndarray]:
        """The state of one arm at reset (none by default)."""
        return {}

    def reset(self, indices=None) -> None:
        """Clear the state of every arm, or of the arms ``indices`` (a batch's rows)."""
        self.signals = {}
        if indices is None or self.state is None:
            self.state = None
            return
        for k, v in self.initial_state().items():
            self.state[k][indices] = v

    def __call__(self, obs: np.ndarray, indices=None) -> np.ndarray:
        """Torques for ``obs`` (``(9,)`` or ``(N, 9)``). ``indices``: the observations are those
        of these arms of the batch the controller holds (``obs`` of shape ``(len(indices), 9)``),
        and only their state advances."""
        obs = np.asarray(obs, dtype=float)
        size = self._obs_size
        if obs.shape[-1:] != (size,) or obs.ndim > 2:
            raise ValueError(f"{type(self).__name__} takes an observation of shape ({size},) or (N, {size}), got {obs.shape}.")
        if indices is not None:
            if self.state is None:
                raise ValueError(f"{type(self).__name__}: call it on the whole batch before calling it with indices.")
            whole = self.state
            self.state = {k: v[indices] for k, v in whole.items()}
            try:
                return self.control(split_observation(obs, self.model.n, self.model.m))
            finally:
                for k, v in self.state.items():
                    whole[k][indices] = v
                self.state = whole
        batch = obs.shape[:-1]
        if self.state is None:
            self.state = {k: np.broadcast_to(v, batch + np.shape(v)).copy() for k, v in self.initial_state().items()}
        elif any(v.shape[: len(batch)] != batch or v.ndim != len(batch) + 1 for v in self.state.values()):
            shape = next(iter(self.state.values())).shape[:-1]
            raise ValueError(f"{type(self).__name__} holds the state of arms of batch shape {shape}, called with {batch}; reset() first.")
        return self.control(split_observation(obs, self.model.n, self.model.m))

    def control(self, o: Observation) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def force_command(self, o: Observation, K_lambda: np.ndarray) -> np.ndarray:
        """``lambda_c = lambda_d - K_lambda (lambda - lambda_d)`` (13)."""
        return o.lam_d - (o.lam - o.lam_d) @ K_lambda.T

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.gains!r})"
