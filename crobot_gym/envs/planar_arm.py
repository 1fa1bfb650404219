"""Constrained planar arms of ``n`` joints: the three-link arm on a table, batched and single.

The paper's model for ``n`` joints and one constraint (:mod:`crobot_gym.model.planar`): the
first ``k = n - 1`` joints are free, the last one is ``q_n = sigma(q_1..q_k)``. The state is the
free joints' ``(q1, q1')`` (``(k,)`` each), integrated on the manifold by RK4 under held torques
with the analytic backend's rule (:func:`~crobot_gym.model.planar.advance_reduced`).

:class:`PlanarArmVectorEnv` steps N arms in arrays; it shares the arguments, seeding, member
draws, reference tables, reward, termination, infos and autoreset of
:class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv` (:class:`ArmVectorEnvBase`), and the
perturbation runtimes of the suite (:mod:`crobot_gym.perturbations`, per-joint values extended
to the further joints). The single env is :class:`~crobot_gym.envs.constrained_arm.ConstrainedArmEnv`,
which runs an arm of any number of joints (:class:`PlanarArmEnv` is another name for it): for
``n > 2`` its backend (:class:`~crobot_gym.envs.analytic.PlanarBackend`) advances one row of
these arrays by the same calls, the model's one-period kernel among them, so ``SyncVectorEnv`` of
single envs and the batched env give the same bits (a test checks it to 1e-9 on the suite's
scenarios and families).

What is not there (yet) for ``n > 2``: the MuJoCo backend (the three-link MJCF exists,
:func:`crobot_gym.envs.mujoco_backend.build_planar_mjcf`, checked against this model), rendering,
and ``initial_q1`` (an episode starts at rest on its reference).
"""

from __future__ import annotations

import numpy as np

from crobot_gym.envs.constrained_arm import ConstrainedArmEnv
from crobot_gym.envs.task import within_state_bound
from crobot_gym.envs.vector import ArmStep, ArmVectorEnvBase
from crobot_gym.model.params import check_start
from crobot_gym.model.planar import PlanarConstrainedModel, StackedPlanarModel, advance_reduced


class PlanarArmVectorEnv(ArmVectorEnvBase):
    """N planar arms of ``n`` joints on a surface, in arrays (see the module docstring).

    Takes :class:`~crobot_gym.envs.vector.ConstrainedArmVectorEnv`'s arguments; the task's arm
    must be a :class:`~crobot_gym.model.planar.PlanarArmParams` (``task="wall3"``). Observations
    are ``(N, 2n + 2 + 3k)``, actions ``(N, n)``.
    """

    env_name = "ConstrainedArm3Wall-v1"
    _stack = StackedPlanarModel

    def __init__(self, num_envs: int, autoreset_mode: str = "next_step", **kwargs):
        super().__init__(num_envs, autoreset_mode, **kwargs)
        if not all(isinstance(p, PlanarConstrainedModel) for p in self.plants):
            raise ValueError("PlanarArmVectorEnv runs arms given as PlanarArmParams (task='wall3'); the paper's "
                             "two-link arm runs in ConstrainedArmVectorEnv.")  # fmt: skip
        n, k = self.num_envs, self.n_joints - 1
        self.q1, self.qd1 = np.zeros((n, k)), np.zeros((n, k))
        self._stackable = len(self.plants) > 1 and StackedPlanarModel.stackable(self.plants)

    def _start_arm(self, i, sc, m, ref0):
        k = self.n_joints - 1
        if sc.initial_q1 is not None or sc.initial_qd1 != 0.0:
            raise ValueError(
                f"Scenario {sc.name!r} sets initial_q1/initial_qd1, the paper's one free joint; an arm of {k} free "
                "joints starts at rest on its reference (leave them at None and 0)."
            )
        q1 = ref0[:k]
        check_start(q1, self.plants[m].sigma)
        self.q1[i], self.qd1[i] = q1, 0.0

    def _true(self, idx, m):
        q, qd = self.plants[m].dependent_state(self.q1[idx], self.qd1[idx])
        return np.column_stack([q, qd, self.lam[idx]])

    def _physics(self, live, groups, applied):
        if len(groups) == 1:  # one member: its arms are the live ones, in their order
            m, idx = groups[0]
            sel = self._rows(idx)
            ph, true, k = self._advance(self.plants[m], self._perts[m].torque_fn(idx), idx, applied[sel])
            self.meas[sel] = self._perts[m].sense(idx, k, true)
            return ph
        pos = np.empty(self.num_envs, dtype=np.int64)
        pos[live] = np.arange(len(live))
        if self._stackable:  # one call for all members' arms, each member's sensors on its own
            sel = self._rows(live)
            ph, true, k = self._advance(self._stacked_model(live), self._stacked_torques(live, groups), live, applied[sel])
            self._sense_stacked(live, groups, pos, k, true)
            return ph
        nj = self.n_joints
        out = ArmStep(q1=np.zeros((len(live), nj - 1)), lam=np.zeros(len(live)), finite=np.ones(len(live), bool),
                      speed=np.zeros(len(live)), psi=np.zeros(len(live)), scale=np.zeros(len(live)))  # fmt: skip
        for m, idx in groups:
            j = pos[idx]
            ph, true, k = self._advance(self.plants[m], self._perts[m].torque_fn(idx), idx, applied[idx])
            self.meas[idx] = self._perts[m].sense(idx, k, true)
            for field, x in zip(out, ph):
                field[j] = x
        return out

    def _advance(self, model, torque_fn, idx, applied):
        """Arms ``idx`` one control period on, on ``model`` (a member's plant or the members'
        stacked) under ``torque_fn``: their :class:`ArmStep`, true measurement rows and new step
        counts; a non-finite step is rolled back to the last finite state."""
        sel = self._rows(idx)
        k = self.k[sel].copy()  # (a view when sel is a slice: the step count is written below)
        with np.errstate(all="ignore"):
            q1, v1, lm, q, qd, psi, scale = advance_reduced(model, self.q1[sel], self.qd1[sel], applied, self.dt,
                                                            self.n_substeps, torque_fn, k * self.dt)  # fmt: skip
            true = np.concatenate([q, qd, lm[:, None]], axis=1)
            ok = within_state_bound(true).all(-1)
            if not ok.all():  # a non-finite step is rolled back to the last finite state
                q1, v1 = np.where(ok[:, None], q1, self.q1[sel]), np.where(ok[:, None], v1, self.qd1[sel])
                lm = np.where(ok, lm, self.lam[sel])
                q, qd = model.dependent_state(q1, v1)
                true = np.concatenate([q, qd, lm[:, None]], axis=1)
                psi, scale = model.residual_and_force_scale(q)
        self.q1[sel], self.qd1[sel], self.lam[sel] = q1, v1, lm
        self.k[sel] = k + 1
        return ArmStep(q1, lm, ok, np.abs(qd).max(-1), psi, scale), true, k + 1

    def _tracking_error(self, ph, ref):
        e = ph.q1 - ref[:, : self.n_joints - 1]
        return np.sqrt((e * e).sum(-1)), {"tracking_errors": e}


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


class ConstrainedArm3WallVectorEnv(PlanarArmVectorEnv):
    """The batched ``ConstrainedArm3Wall-v1`` (what ``gym.make_vec`` makes): :class:`PlanarArmVectorEnv` on ``wall3``."""

    def __init__(self, num_envs: int, autoreset_mode: str = "next_step", **kwargs):
        kwargs.setdefault("task", "wall3")
        super().__init__(num_envs, autoreset_mode, **kwargs)

