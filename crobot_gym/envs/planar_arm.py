"""Constrained planar arms of ``n`` joints: the three-link arm on a table, its ids' env classes.

The paper's model for ``n`` joints and one constraint (:mod:`crobot_gym.model.planar`): the
first ``k = n - 1`` joints are free, the last one is ``q_n = sigma(q_1..q_k)``. The state is the
free joints' ``(q1, q1')`` (``(k,)`` each), integrated on the manifold by RK4 under held torques
with the analytic backend's rule (:func:`~crobot_gym.model.planar.advance_reduced`).

One single env and one batched env run every arm:
:class:`~crobot_gym.envs.constrained_arm.ConstrainedArmEnv` (:data:`PlanarArmEnv` is another name
for it) and :class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv` (:data:`PlanarArmVectorEnv`).
For ``n > 2`` the single env's backend (:class:`~crobot_gym.envs.analytic.PlanarBackend`)
advances one row of the batched env's arrays by the same calls, the model's one-period kernel
among them, so ``SyncVectorEnv`` of single envs and the batched env give the same bits (a test
checks it to 1e-9 on the suite's scenarios and families). This module holds the registered
three-link task's classes.

What is not there (yet) for ``n > 2``: the MuJoCo backend (the three-link MJCF exists,
:func:`crobot_gym.envs.mujoco_backend.build_planar_mjcf`, checked against this model), rendering,
and ``initial_q1`` (an episode starts at rest on its reference).
"""

from __future__ import annotations

from crobot_gym.envs.constrained_arm import ConstrainedArmEnv
from crobot_gym.envs.vector import ConstrainedArmVectorEnv

#: N arms of ``n`` joints in arrays: :class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv`, the one
#: batched env, which runs every arm (its ``n``-joint physics for more than two links).
PlanarArmVectorEnv = ConstrainedArmVectorEnv


#: One arm of ``n`` joints: :class:`~crobot_gym.envs.constrained_arm.ConstrainedArmEnv`, which runs
#: every arm (``task="wall3"`` or ``params`` a :class:`~crobot_gym.model.planar.PlanarArmParams`: the
#: analytic backend, no rendering); see :class:`ConstrainedArm3WallEnv` for the registered task.
PlanarArmEnv = ConstrainedArmEnv


class ConstrainedArm3WallEnv(ConstrainedArmEnv):
    """``ConstrainedArm3Wall-v1``: a three-link arm pressing on a table while its two free joints
    track a trajectory (the ``wall3`` task of :mod:`crobot_gym.tasks`).

    The arm is :meth:`PlanarArmParams.three_link <crobot_gym.model.planar.PlanarArmParams.three_link>`:
    links of 1.0, 0.8 and 0.6 m with point masses of 0.5, 0.5 and 0.3 kg at their tips, gravity
    along +y. The table is the line ``y = 1.5 m`` below joint 1 (``Wall.table(1.5)``, ``phi = n . p -
    offset``, ``n = (0, -1)``). Joints 1 and 2 are free; joint 3 is ``q3 = sigma(q1, q2)``, the
    angle that puts the end-effector on the table with the last link ahead of joint 3 (``elbow=+1``).
    ``lambda`` is the normal force [N] (``|grad phi| = 1``), ``lambda > 0`` pressing.

    ## Action Space
    ``Box(-torque_limit, torque_limit, (3,), float32)``: the joint torques ``(u1, u2, u3)`` [N m],
    held over one control period; clipped to the box (``info["saturated"]``); another shape or a
    non-finite value raises ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (14,), float64)``: ``q1, q2, q3`` [rad], ``qd1, qd2, qd3`` [rad/s],
    ``lambda`` [N] (0 at reset), ``q1d, q2d`` [rad], ``qd1d, qd2d`` [rad/s], ``qdd1d, qdd2d``
    [rad/s^2], ``lambda_d`` [N]: the layout of :func:`crobot_gym.policy.split_observation` with
    ``n = 3``, ``m = 1`` (``q, q', lambda``, then the free joints' references and ``lambda_d``).

    ## Rewards
    ``ConstrainedArm-v1``'s, with the tracking error the norm of the two free joints' errors
    (``e_m = |q_free - q_free,d|`` in degrees) and ``|u|^2`` over three joints; a terminated
    episode pays for its remaining steps at the termination bound (``3 w_torque tau_max^2`` in the
    rate). Each term is in ``info``.

    ## Starting State
    At rest on the reference: ``(q1, q2) = (q1d(0), q2d(0))``, ``q3 = sigma``; for the ``paper``
    scenario ``q = (55, -30, 59.1) deg``.

    ## Episode End
    ``ConstrainedArm-v1``'s rules: truncation at the end of the reference (5 s), termination when
    the error norm exceeds ``max_tracking_error`` (45 deg), a joint speed exceeds
    ``max_joint_speed``, or the state stops being finite (an arm driven to where link 3 stands
    normal to the table).

    ## Info
    ``ConstrainedArm-v1``'s keys, with ``tracking_error`` the error norm [rad] and
    ``tracking_errors`` the free joints' errors ``(2,)`` [rad]; ``torque``, ``torque_command``
    ``(3,)``.

    ## Arguments
    ``ConstrainedArm-v1``'s keyword arguments except the MuJoCo ones, ``n_substeps`` included:
    ``scenario`` (every scenario and family of the suite runs on the three-link table:
    ``"test"``, ``"test_hard"``), ``params`` (a ``PlanarArmParams``), ``nominal_params``,
    ``surface``, ``reference`` (a :class:`~crobot_gym.references.JointReference`), ``duration``,
    ``control_period``, ``torque_limit``, ``reward_weights``, ``max_tracking_error``,
    ``max_joint_speed``, ``charge_termination``. The analytic backend only; no rendering.
    ``gym.make_vec("ConstrainedArm3Wall-v1", num_envs=N)`` gives the batched env.

    ## References
    ``paper``: ``q1d = 55 + 12.5 (1 - cos 1.26 t)`` deg (55 -> 80), ``q2d = -30 + 5 (1 - cos 1.26 t)``
    deg (-30 -> -20), held from 2.49 s; ``lambda_d = 20 N``. The ``train``/``test`` families draw
    ``q1d`` in ``[55, 85]`` deg, ``q2d`` in ``[-35, -10]`` deg and forces in ``[10, 30]`` N.

    ## Version History
    * v1: no registered ``max_episode_steps`` (see :class:`ConstrainedArmEnv`, "Episode length").
    * v0 (deprecated, warns): initial version (analytic backend).
    """

    metadata = {"render_modes": [], "render_fps": 50}

    def __init__(self, scenario="paper", **kwargs):
        kwargs.setdefault("task", "wall3")
        super().__init__(scenario, **kwargs)


class ConstrainedArm3WallVectorEnv(ConstrainedArmVectorEnv):
    """The batched ``ConstrainedArm3Wall-v1`` (what ``gym.make_vec`` makes): the batched env on ``wall3``."""

    def __init__(self, num_envs: int, autoreset_mode: str = "next_step", **kwargs):
        kwargs.setdefault("task", "wall3")
        super().__init__(num_envs, autoreset_mode, **kwargs)

