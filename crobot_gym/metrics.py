"""Metrics: pure functions over a recorded :class:`~crobot_gym.rollout.Rollout`.

Every comparison in the project (CLI tables, docs, RL evaluation callbacks) uses these, so the
same numbers come out for every policy. Units are in the names or below; the force errors are
in the unit of ``lambda`` on the surface (N/m on a circle, N on a wall: ``Surface.force_unit``),
``normal_force_rms_N`` in newtons on every surface.

| name                      | meaning                                                    | unit    |
|---------------------------|------------------------------------------------------------|---------|
| `tracking_rms_deg`        | RMS of ``e_m = q1 - q1d`` over the episode                 | deg     |
| `tracking_max_deg`        | max ``|e_m|``                                              | deg     |
| `tracking_final_deg`      | ``|e_m|`` at the last step                                 | deg     |
| `force_rms`               | RMS of ``lambda - lambda_d`` after ``FORCE_SETTLE_TIME``   | N/m     |
| `force_max`               | max ``|lambda - lambda_d|`` after ``FORCE_SETTLE_TIME``    | N/m     |
| `force_max_all`           | max ``|lambda - lambda_d|`` over the whole episode         | N/m     |
| `normal_force_rms_N`      | RMS of the normal-force error after ``FORCE_SETTLE_TIME``  | N       |
| `torque_rms`              | ``sqrt(mean |u|^2)`` (applied torque, both joints)         | N m     |
| `torque_max`              | max ``|u_i|``                                              | N m     |
| `chattering`              | total variation of the torque per second, summed on joints | N m/s   |
| `constraint_residual_max` | max ``|psi(q)|``                                           | m^2     |
| `cost`                    | episode cost: minus the sum of rewards (lower is better)   | -       |

The first ``FORCE_SETTLE_TIME`` seconds are left out of the force figures because the measured
lambda starts at 0 (the paper's assumption) and the sampled force loop needs a few periods to
converge (``(-K_lambda)^k``); ``force_max_all`` keeps them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crobot_gym.rollout import Rollout

FORCE_SETTLE_TIME = 0.1  #: [s] start of the force window


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def _settled(r: Rollout) -> np.ndarray:
    return r.t > FORCE_SETTLE_TIME + 1e-12


def tracking_rms_deg(r: Rollout) -> float:
    return _rms(np.degrees(r.tracking_error))


def tracking_max_deg(r: Rollout) -> float:
    return _max_abs(np.degrees(r.tracking_error))


def tracking_final_deg(r: Rollout) -> float:
    return float(abs(np.degrees(r.tracking_error[-1])))


def force_rms(r: Rollout) -> float:
    return _rms(r.force_error[_settled(r)])


def force_max(r: Rollout) -> float:
    return _max_abs(r.force_error[_settled(r)])


def force_max_all(r: Rollout) -> float:
    return _max_abs(r.force_error)


def normal_force_rms_N(r: Rollout) -> float:
    return _rms((r.normal_force - r.normal_force_d)[_settled(r)])


def torque_rms(r: Rollout) -> float:
    return float(np.sqrt(np.mean(np.sum(np.square(r.u), axis=-1))))


def torque_max(r: Rollout) -> float:
    return _max_abs(r.u)


def chattering(r: Rollout) -> float:
    if len(r.u) < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(r.u, axis=0))) / (r.t[-1] - r.t[0]))


def constraint_residual_max(r: Rollout) -> float:
    return _max_abs(r.constraint_residual)


def episode_cost(r: Rollout) -> float:
    """The episode cost, ``-sum(reward)`` (>= 0 with the default reward): one name and one sign for
    it in every record, table, file and page (RL's return is its negative)."""
    return float(-np.sum(r.reward))


#: Every metric, by name, in table order.
METRICS: dict[str, Callable[[Rollout], float]] = {
    "tracking_rms_deg": tracking_rms_deg,
    "tracking_max_deg": tracking_max_deg,
    "tracking_final_deg": tracking_final_deg,
    "force_rms": force_rms,
    "force_max": force_max,
    "force_max_all": force_max_all,
    "normal_force_rms_N": normal_force_rms_N,
    "torque_rms": torque_rms,
    "torque_max": torque_max,
    "chattering": chattering,
    "constraint_residual_max": constraint_residual_max,
    "cost": episode_cost,
}


def compute_metrics(r: Rollout) -> dict[str, float]:
    """All of :data:`METRICS` for one rollout."""
    if len(r.t) == 0:
        raise ValueError("The rollout has no steps; run at least one step before computing metrics.")
    return {name: fn(r) for name, fn in METRICS.items()}
