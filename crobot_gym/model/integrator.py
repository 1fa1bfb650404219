"""The one integrator of the analytic plants: classical RK4 over a control period, on the manifold.

Both constrained models (:class:`~crobot_gym.model.constrained.ConstrainedModel`, two links, on
floats or arrays, and :class:`~crobot_gym.model.planar.PlanarConstrainedModel`, ``n`` links)
are integrated by :func:`rk4_period` in their free coordinates under a torque held over the
period; each gives its own ``stage`` function (the reduced forward dynamics). The stage-time
rule lives here only:

- stage times come from ``t0`` and counters (``t0 + j h``), never from a running sum, so they
  do not drift over an episode;
- the last stage of a substep is evaluated at the *left limit* of its end (``- 1e-9 h``), so a
  torque that switches exactly there (a step disturbance, a pulse) acts from the next substep;
- both midpoint stages get one time object, so a perturbation that depends on time only computes
  its torque once for both (it caches on that object);
- the stage's cache (what the model computed at a state) is passed back only where the state is
  the one it was computed at: the first stage of a period, from the previous period's end.

It is a plain function (:data:`~crobot_gym.model._jit.jitable`): Python runs it with a Python
``stage`` (any model, any torque), and the two-link model's period kernel compiles it with a
compiled stage (:func:`crobot_gym.model.constrained.manifold_stage`), so the RK4 is written once.
- the force sensor reads lambda at the end of the period, under the torques of the period it ends
  (sampled data: docs/reproducing-the-paper.md, "Every interpretation").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from crobot_gym.model._jit import jitable

#: A stage of the reduced dynamics: ``stage(data, t, q, v, cache, cached) -> (q'', lambda, cache)``.
#: ``data`` is what the stage needs besides the state (the model, the torque); ``cache`` is what
#: the model computed at ``(q, v)``, to be used only if ``cached`` (it saves the evaluation), and
#: the returned one is the model's at ``(q, v)``.
Stage = Callable


@jitable
def rk4_period(stage: Stage, data, q, v, dt: float, n_substeps: int, t0, cache, cached: bool):
    """One control period by ``n_substeps`` classical RK4 steps of ``stage``.

    Args:
        stage: the reduced forward dynamics (:data:`Stage`), called as ``stage(data, ...)``.
        data: what ``stage`` takes besides the state.
        q, v: the free coordinates and their velocities at the start (floats or arrays).
        dt: the control period [s].
        n_substeps: RK4 steps per period.
        t0: the period's start time [s] (a float, or one per arm).
        cache, cached: the stage's cache at ``(q, v)`` from the previous period's end, and
            whether there is one (``cache`` is then ignored: pass None, or any value of its type
            in a kernel).

    Returns:
        ``(q, v, lambda, cache)`` at the end of the period: lambda is the sensor's reading, and
        ``cache`` the stage's at the new state (pass it back as ``cache`` next period).
    """
    h = dt / n_substeps
    for j in range(n_substeps):
        t = t0 + j * h
        t_end = t0 + (j + 1) * h - 1e-9 * h
        t_mid = t + 0.5 * h  # one object for both midpoint stages (time-only torques are computed once)
        a1 = stage(data, t, q, v, cache, cached and j == 0)[0]
        a2 = stage(data, t_mid, q + 0.5 * h * v, v + 0.5 * h * a1, cache, False)[0]
        v2 = v + 0.5 * h * a2
        a3 = stage(data, t_mid, q + 0.5 * h * (v + 0.5 * h * a1), v2, cache, False)[0]
        v3 = v + h * a3
        a4 = stage(data, t_end, q + h * v2, v3, cache, False)[0]
        q, v = q + h * (v + h * (a1 + a2 + a3) / 6.0), v + h * (a1 + 2 * a2 + 2 * a3 + a4) / 6.0
    _, lam, cache = stage(data, t0 + dt - 1e-9 * h, q, v, cache, False)
    return q, v, lam, cache


class PeriodEnd(NamedTuple):
    """What a model's ``advance`` gives at the end of a control period, one row per arm (both
    models: :func:`crobot_gym.model.planar.advance_reduced`, ``ConstrainedModel.advance``)."""

    q1: object  #: the free joints ``(..., k)`` [rad]
    qd1: object  #: their velocities [rad/s]
    lam: object  #: the multiplier ``(...)``, read at the period's end (the sampled force sensor)
    q: object  #: every joint ``(..., n)``: ``q1`` and ``sigma(q1)``
    qd: object  #: every joint's velocity, ``L q1'``
    psi: object  #: the constraint residual at ``q``
    scale: object  #: ``|grad phi|`` at ``q``: the normal force per unit multiplier
