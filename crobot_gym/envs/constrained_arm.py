"""``ConstrainedArm-v1``: a two-link arm pressing on a circle while tracking a trajectory."""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from crobot_gym.envs.analytic import ONE_ARM, AnalyticBackend, PlanarBackend
from crobot_gym.envs.task import (
    TERMINATIONS,
    RewardWeights,
    check_seed,
    clip_command,
    make_task,
    observation,
    reference_rows,
    reward_terms,
    step_info,
    termination_charge,
    termination_code,
    within_state_bound,
)
from crobot_gym.model.constrained import ConstrainedModel
from crobot_gym.model.params import ArmParams
from crobot_gym.model.planar import PlanarConstrainedModel
from crobot_gym.model.surfaces import Surface
from crobot_gym.perturbations import EpisodePerturbations
from crobot_gym.policy import OBS_NAMES
from crobot_gym.references import reference_table
from crobot_gym.scenarios import Scenario

BACKENDS = ("analytic", "mujoco")
_COUNT = {2: "two"}  # the paper's arm's action in words


def make_backend(name: str, plant: ConstrainedModel, control_period: float, *, n_substeps: int = 2,
                 surface_model: str = "bilateral", mujoco_params=None, torque_limit: float = 150.0):  # fmt: skip
    """The simulation backend ``name`` for ``plant``: ``"analytic"`` or ``"mujoco"`` (an arm of
    more than two links, a :class:`PlanarConstrainedModel`: ``"analytic"`` only)."""
    if isinstance(plant, PlanarConstrainedModel) and name == "mujoco":
        raise ValueError("An arm of more than two links runs on the analytic backend only; its MuJoCo model "
                         "(crobot_gym.envs.mujoco_backend.build_planar_mjcf) has no env yet.")  # fmt: skip
    if name == "analytic":
        if surface_model != "bilateral":
            raise ValueError(
                f"surface_model={surface_model!r} needs backend='mujoco': the analytic backend is "
                "the exact bilateral constraint."
            )
        if isinstance(plant, PlanarConstrainedModel):
            return PlanarBackend(plant, control_period, n_substeps)
        return AnalyticBackend(plant, control_period, n_substeps)
    if name == "mujoco":
        from crobot_gym.envs.mujoco_backend import MujocoBackend

        return MujocoBackend(plant, control_period, surface_model, mujoco_params, torque_limit)
    raise ValueError(f"Unknown backend {name!r}; known backends: {', '.join(BACKENDS)}.")


def _worlds(task, backend: str, n_substeps: int, surface_model: str, mujoco_params) -> list:
    """Each member's ``(plant, backend, perturbations)`` of a task: the backend built on
    the member's plant, with its perturbations' MuJoCo changes (``mujoco_params`` a
    ``MujocoParams``, a mapping of its fields or None for the defaults)."""
    if backend == "mujoco":
        from crobot_gym.envs.mujoco_backend import MujocoParams
        from crobot_gym.envs.task import as_dataclass

        mujoco_params = MujocoParams() if mujoco_params is None else as_dataclass(MujocoParams, mujoco_params, "mujoco_params")

    def world(sc: Scenario, plant: ConstrainedModel):
        mj = mujoco_params
        if backend == "mujoco":
            for pert in sc.perturbations:
                mj = pert.mujoco(mj)
        be = make_backend(backend, plant, sc.control_period, n_substeps=n_substeps, surface_model=surface_model,
                          mujoco_params=mj, torque_limit=sc.torque_limit)  # fmt: skip
        return plant, be, EpisodePerturbations(sc.perturbations, 1, sc.control_period, sc.duration, task.n_joints)

    return [world(m, p) for m, p in zip(task.members, task.plants)]


class ConstrainedArmEnv(gym.Env, EzPickle):
    """A planar two-link arm whose end-effector is held on a circle (Su & Stepanenko, Sec. 4).

    The end-effector must follow a desired joint trajectory ``q1d(t)`` along the circle while
    pressing on it with the desired multiplier ``lambda_d(t)``. The constraint is exact (the
    analytic backend integrates the reduced-order model (6) on the manifold); the contact force
    is the multiplier ``lambda`` [N/m] of ``psi(q) = |p|^2 - r^2``, i.e. a normal force of
    ``2 r lambda`` newtons pushing the end-effector out of the circle when ``lambda > 0``.
    Gravity acts along +y of the model frame, as in the paper.

    The class runs every task's arm: given an arm of more links (``task="wall3"``, or ``params`` a
    ``PlanarArmParams``) it is that arm's env, with ``ConstrainedArm3Wall-v1``'s spaces and rules
    (:class:`~crobot_gym.envs.planar_arm.ConstrainedArm3WallEnv`, the analytic backend only, no
    rendering yet).

    ## Action Space
    ``Box(-torque_limit, torque_limit, (2,), float32)``: the joint torques ``(u1, u2)`` [N m],
    held over one control period, an array of shape ``(2,)``. Actions outside the box are
    clipped to it (the actuators saturate; ``info["saturated"]`` says so). Another shape, a
    non-real dtype or a non-finite value raises ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (9,), float64)``:

    | index | name       | meaning                                  | unit     | bounds      |
    |-------|------------|------------------------------------------|----------|-------------|
    | 0     | `q1`       | joint 1 angle (free coordinate)          | rad      | (-inf, inf) |
    | 1     | `q2`       | joint 2 angle (`sigma(q1)`)              | rad      | (-inf, inf) |
    | 2     | `qd1`      | joint 1 velocity                         | rad/s    | (-inf, inf) |
    | 3     | `qd2`      | joint 2 velocity                         | rad/s    | (-inf, inf) |
    | 4     | `lambda`   | measured multiplier (0 at reset)         | N/m      | (-inf, inf) |
    | 5     | `q1d`      | desired joint 1 angle                    | rad      | (-inf, inf) |
    | 6     | `qd1d`     | desired joint 1 velocity                 | rad/s    | (-inf, inf) |
    | 7     | `qdd1d`    | desired joint 1 acceleration             | rad/s^2  | (-inf, inf) |
    | 8     | `lambda_d` | desired multiplier                       | N/m      | (-inf, inf) |

    The references are those at the time of the observation; ``lambda`` is the force sensor's
    reading at the end of the last control period (``0`` at reset, as the paper assumes).

    ## Rewards
    ``reward = reward_tracking + reward_force + reward_torque + reward_termination`` with
    ``reward_tracking = -dt w_tracking e_m^2`` (``e_m`` in degrees),
    ``reward_force = -dt w_force (lambda - lambda_d)^2`` and ``reward_torque = -dt w_torque |u|^2``
    (``u`` the applied torque), all evaluated at the end of the step; the return is the negative
    time integral of the weighted cost. ``reward_termination`` is 0 except at a termination
    (``charge_termination=True``, the default): there the episode pays for every step it will not
    live at the cost rate of the termination bound, ``-dt sum_j (w_tracking (45 deg)^2 +
    w_force lambda_d(t_j)^2 + 2 w_torque tau_max^2)`` over the remaining steps ``j`` (see
    :func:`crobot_gym.envs.task.termination_charge`), so falling over never pays. Each term is in
    ``info``.

    ## Starting State
    ``q1 = q1d(0)`` (or the scenario's ``initial_q1``), ``q1' = 0``, ``q2 = sigma(q1)``; for the
    paper scenario ``q = (-90, 80) deg``. Random references are drawn from ``np_random``.

    ## Episode End
    Truncation when the reference ends (``duration`` seconds; see "Episode length"). Termination, with ``info["termination"]`` saying why, when the tracking error
    exceeds ``max_tracking_error`` (``"tracking_error"``), a joint speed exceeds
    ``max_joint_speed`` (``"joint_speed"``), or the state stops being finite
    (``"non_finite"``: the last finite observation is returned; also where the arithmetic
    overflows), MuJoCo raises a warning (bad control, bad acceleration and the state reset it
    then makes, bad state: ``"simulator_warning"``, named in ``info["simulator_warning"]``), or, with
    ``terminate_on_contact_loss=True`` on the ``contact`` surface, when the end-effector lifts
    off the drum (``"contact_lost"``). Otherwise ``info["termination"]`` is ``None``; by
    default a lift-off does not end the episode: the force sensor reads ``lambda = 0``,
    ``info["in_contact"]`` is ``False`` and the arm moves freely until it touches again.

    ## Info
    ``t`` [s], ``tracking_error`` [rad], ``tracking_error_deg``, ``force_error`` [N/m],
    ``lambda``, ``lambda_d`` [N/m], ``normal_force``, ``normal_force_d`` [N],
    ``torque`` (what reaches the joints: after clipping and any actuator perturbation, such as
    lag or a lower saturation) [N m], ``torque_command`` (the action clipped to the action
    space, before the actuator perturbations) [N m], ``saturated`` (the action was clipped),
    ``constraint_residual`` [m^2],
    ``penetration`` [m] (depth of the end-effector inside the circle; 0 on the analytic
    backend), ``in_contact`` (always ``True`` for a bilateral constraint),
    ``reward_tracking``, ``reward_force``, ``reward_torque``, ``reward_termination`` (the charge for
    the steps a terminated episode will not live, 0 otherwise), ``termination``.

    ## Arguments
    ``gym.make("ConstrainedArm-v1", scenario="paper", task=None, params=None, nominal_params=None,
    surface=None, reference=None, duration=None, control_period=None, torque_limit=None,
    reward_weights=None, n_substeps=2, backend="analytic", surface_model="bilateral",
    mujoco_params=None, max_tracking_error=math.radians(45), max_joint_speed=50,
    terminate_on_contact_loss=False, charge_termination=True, render_mode=None)``. ``scenario`` (a registered name or a
    :class:`~crobot_gym.scenarios.Scenario`) gives every default; ``task`` (a name of
    :mod:`crobot_gym.tasks`: ``"wall"``, ``"offset_circle"``; what the other ids set) puts it on
    another surface, as does the name ``"wall:paper"``; the other keywords override
    its parts: ``params`` the plant's :class:`ArmParams`, ``nominal_params`` those given to
    controllers, ``surface`` a :class:`~crobot_gym.model.surfaces.Surface` (``Circle``, ``Wall``,
    ``Ellipse``, ``UserSurface``), ``reference`` a reference spec, a callable
    ``t -> (q1d, q1d', q1d'', lambda_d)`` or ``"paper"``/``"random"``, ``duration`` [s],
    ``control_period`` [s], ``torque_limit`` [N m], ``reward_weights`` a
    :class:`RewardWeights`; ``n_substeps`` RK4 steps per control period (analytic backend).
    ``backend="analytic"`` integrates the exact constrained model; ``backend="mujoco"`` simulates
    the same arm in MuJoCo (``pip install -e ".[mujoco]" in the crobot-gym folder``) with
    ``surface_model="bilateral"`` (a MuJoCo equality holding the circle) or ``"contact"`` (the
    end-effector pressing on a rigid drum through MuJoCo's soft contact, which it can leave);
    ``mujoco_params`` a :class:`~crobot_gym.envs.mujoco_backend.MujocoParams` (time step,
    stiffness, damping, friction...).
    Render modes: ``"rgb_array"`` and ``"human"``: a 2-D drawing of the arm, circle and force,
    or MuJoCo's renderer on the MuJoCo backend where an OpenGL context exists (set
    ``MUJOCO_GL=egl`` or ``osmesa``; without one, a warning and the 2-D drawing).

    ## Episode length
    The env alone ends its episode: it truncates at the end of its reference (``duration /
    control_period`` steps, 2500 for the paper's 5 s at 2 ms), and ``-v1`` registers no
    ``max_episode_steps``, so ``gym.make`` adds no ``TimeLimit``
    (``gym.make("ConstrainedArm-v1", duration=10)`` runs 5000 steps). ``gym.make(...,
    max_episode_steps=k)`` still adds Gymnasium's ``TimeLimit`` for a caller who wants a shorter
    episode; ``env.unwrapped.n_steps`` is the episode's length.

    ## Version History
    * v1: the registered spec has no ``max_episode_steps``: the env's own truncation at the end of
      its reference is the only time limit. Everything else is v0's.
    * v0 (deprecated, warns; :mod:`crobot_gym.envs.legacy`): initial version (analytic and MuJoCo
      backends), registered with ``max_episode_steps = 2500`` as well.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        *,
        task: str | None = None,
        params: ArmParams | None = None,
        nominal_params: ArmParams | None = None,
        surface: Surface | None = None,
        reference=None,
        duration: float | None = None,
        control_period: float | None = None,
        torque_limit: float | None = None,
        reward_weights: RewardWeights | None = None,
        n_substeps: int = 2,
        backend: str = "analytic",
        surface_model: str = "bilateral",
        mujoco_params=None,
        max_tracking_error: float = math.radians(45.0),
        max_joint_speed: float = 50.0,
        terminate_on_contact_loss: bool = False,
        charge_termination: bool = True,
        render_mode: str | None = None,
    ):
        EzPickle.__init__(
            self, scenario, task=task, params=params, nominal_params=nominal_params, surface=surface,
            reference=reference, duration=duration, control_period=control_period,
            torque_limit=torque_limit, reward_weights=reward_weights, n_substeps=n_substeps,
            backend=backend, surface_model=surface_model, mujoco_params=mujoco_params,
            max_tracking_error=max_tracking_error, max_joint_speed=max_joint_speed,
            terminate_on_contact_loss=terminate_on_contact_loss, charge_termination=charge_termination,
            render_mode=render_mode,
        )  # fmt: skip
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}.")
        self.task_name = task
        self.task = task = make_task(
            scenario, task=task, params=params, nominal_params=nominal_params, surface=surface, reference=reference,
            duration=duration, control_period=control_period, torque_limit=torque_limit,
            reward_weights=reward_weights, max_tracking_error=max_tracking_error, max_joint_speed=max_joint_speed,
            terminate_on_contact_loss=terminate_on_contact_loss, charge_termination=charge_termination,
        )  # fmt: skip
        self.n_joints = task.n_joints
        self._planar = task.n_joints > 2  # an arm of n joints: PlanarBackend, a state of arrays
        if self._planar and render_mode is not None:
            raise ValueError(f"An arm of {task.n_joints} links does not render yet (render_mode must be None, got "
                             f"{render_mode!r}).")  # fmt: skip
        self.members = task.members
        self.scenario = task.members[0]
        self.reward_weights = task.reward_weights
        self.max_tracking_error = task.max_tracking_error
        self.max_joint_speed = task.max_joint_speed
        self.terminate_on_contact_loss = task.terminate_on_contact_loss
        self.render_mode = render_mode
        self.dt = task.dt
        self.n_steps = task.n_steps
        self.control_context = task.control_context
        self._worlds = _worlds(task, backend, n_substeps, surface_model, mujoco_params)
        self.plant, self.backend, self._pert = self._worlds[0]
        self.action_space = task.action_space
        self.observation_space = task.observation_space
        self._clear_episode()

    def _clear_episode(self) -> None:
        """The per-episode state before the first ``reset()``."""
        self._ref = None
        self._table = self._table_of = None  # an arm of n joints: its reference at every step (the batched
        # env's table) and the sampled reference it is of
        self._k = 0
        self._done = False
        self._meas = np.zeros(2 * self.n_joints + 1)
        self._lam_true = 0.0
        self._obs = np.zeros(len(OBS_NAMES))
        self._torque_fn = None
        self._renderer = None
        self._mujoco_render_failed = False
        self._last_info: dict = {}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=check_seed(seed))
        i = int(self.np_random.integers(len(self.members))) if len(self.members) > 1 else 0
        sc = self.scenario = self.members[i]
        self.plant, self.backend, self._pert = self._worlds[i]
        rng, episode_seed = sc.episode_rng(seed, self.np_random)
        self._ref = sc.reference.sample(rng, sc.duration)
        self._pert.reset(0, rng)
        self._k = 0
        self._done = False
        self._lam_true = 0.0  # "the initial constraint force is assumed as f2 = 0"
        if self._planar:
            self._reset_joints(sc)
        else:
            self._torque_fn = self._pert.torque_fn(0)
            q1 = sc.initial_q1 if sc.initial_q1 is not None else self._ref(0.0)[0]
            self.backend.reset(q1, sc.initial_qd1)
            self._meas = self._pert.sense(0, 0, self._true_measurement())
        self._obs = observation(self._meas, self._reference(0))
        self._last_info = {"t": 0.0, "termination": None}
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), {"t": 0.0, "scenario": sc.name, "episode_seed": episode_seed}

    def step(self, action):
        if self._ref is None:
            raise RuntimeError("Call reset() before step().")
        n = self.n_joints
        if isinstance(action, np.ma.MaskedArray):
            raise ValueError(f"action must be a plain array of {_COUNT.get(n, n)} joint torques [N m], not a masked array.")
        if self._done:
            gym.logger.warn("step() called after the episode ended (terminated or truncated); call reset() first.")
        u = np.asarray(action)
        if u.shape != (n,) or u.dtype.kind not in "fiu":
            raise ValueError(f"action must be {_COUNT.get(n, n)} real joint torques [N m] of shape ({n},), got {u.dtype} "
                             f"of shape {u.shape}.")  # fmt: skip
        values = u.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite joint torques [N m], got {[float(x) for x in values]}.")
        command, saturated = clip_command(u, self.task.torque_limit)
        if self._planar:
            applied, q, speed, lam, finite = self._advance_joints(command)
            ref = self._table[self._k]
            e = q[: n - 1] - ref[: n - 1]
            e_m, more = math.sqrt((e * e).sum()), {"tracking_errors": e}
            torques = applied.tolist()
            psi, scale = self.backend.residual_and_force_scale()
        else:
            applied, (q1, q2, qd1, qd2), lam, finite = self._advance(command)
            ref = self._ref(self._k * self.dt)
            e_m, speed, more = q1 - float(ref[0]), max(abs(qd1), abs(qd2)), None
            torques = (float(applied[0]), float(applied[1]))
            psi, scale = self.plant.residual_and_force_scale(q1, q2)
        t = self._k * self.dt
        obs = observation(self._meas, ref)
        lam_d = float(ref[-1])
        e_lam = lam - lam_d
        r_track, r_force, r_torque = reward_terms(self.task.reward_weights, self.dt, e_m, e_lam, *torques)
        extra = self.backend.extra_info() if more is None else {**self.backend.extra_info(), **more}
        code = termination_code(finite, e_m, speed, self.max_tracking_error, self.max_joint_speed,
                                extra["in_contact"], self.terminate_on_contact_loss)  # fmt: skip
        backend = self.backend
        if getattr(backend, "warning", None):  # MuJoCo zeroed the control or reset the state: the cause of any
            code = TERMINATIONS.index("simulator_warning")  # tracking or speed error that the reset then shows
        termination = TERMINATIONS[code]
        truncated = termination is None and self._k >= self.n_steps
        r_term = 0.0
        if termination is not None and self.task.charge_termination and self._k < self.n_steps:
            lam_d_rest = (self._table[self._k + 1:, -1] if self._planar else
                          reference_table(self._ref, np.arange(self._k + 1, self.n_steps + 1) * self.dt)[:, -1])  # fmt: skip
            r_term = termination_charge(self.task, self._k, float(lam_d_rest @ lam_d_rest))
        info = step_info(t, e_m, e_lam, lam, lam_d, scale, applied, command, saturated, psi, extra,
                         (r_track, r_force, r_torque, r_term), termination)  # fmt: skip
        if getattr(backend, "warning", None):
            info["simulator_warning"] = backend.warning
        self._obs = obs
        self._last_info = info
        self._done = termination is not None or truncated
        if self.render_mode == "human":
            self.render()
        return obs.copy(), r_track + r_force + r_torque + r_term, termination is not None, truncated, info

    def _advance(self, command):
        """The two-link arm one control period on under ``command``: ``(applied, (q1, q2, q1', q2'), lambda,
        finite)``, Python floats; a non-finite state is rolled back to the last finite one. Updates the
        step count and the measurement."""
        pert = self._pert
        applied = np.asarray(pert.actuate(0, self._k, command), dtype=np.float64) if pert.actuators else command
        u1, u2 = float(applied[0]), float(applied[1])
        backend = self.backend
        prev, prev_lam = backend.get_state(), self._lam_true
        try:
            with np.errstate(all="ignore"):
                lam = backend.step(u1, u2, self._torque_fn)
            q1, q2, qd1, qd2 = backend.joint_state()
            finite = (within_state_bound(lam) and within_state_bound(q1) and within_state_bound(q2)
                      and within_state_bound(qd1) and within_state_bound(qd2))  # fmt: skip
        except (ZeroDivisionError, OverflowError, ValueError):
            # Python floats raise where arrays give inf or nan (a division by zero, cos(inf)): the
            # arithmetic overflowed, which ends the episode as a non-finite state does.
            finite = False
        self._k += 1
        if not finite:
            backend.set_state(prev)
            lam = prev_lam
            q1, q2, qd1, qd2 = backend.joint_state()
        self._lam_true = lam
        true = np.array([q1, q2, qd1, qd2, lam])
        self._meas = pert.sense(0, self._k, true) if pert.sensors else true
        return applied, (q1, q2, qd1, qd2), lam, finite

    def _advance_joints(self, command):
        """:meth:`_advance` for an arm of ``n`` joints: ``(applied, q, largest joint speed, lambda, finite)``,
        ``q`` ``(n,)``, by the batched env's calls on one arm (:data:`~crobot_gym.envs.analytic.ONE_ARM`)."""
        pert, backend, k = self._pert, self.backend, self._k
        applied = (np.asarray(pert.actuate(ONE_ARM, np.array([k]), command[None]), dtype=np.float64)[0]
                   if pert.actuators else command)  # fmt: skip
        prev, prev_lam, torque_fn = backend.get_state(), self._lam_true, pert.torque_fn(ONE_ARM)
        if torque_fn is None:  # the period in one kernel call: no NumPy arithmetic that could warn
            lam = backend.step(applied)
        else:  # the RK4 in NumPy: a diverging arm overflows, and is rolled back below
            with np.errstate(all="ignore"):
                lam = backend.step(applied, torque_fn)
        q, qd = backend.joint_state()
        true = np.concatenate([q, qd, [lam]])
        values = true.tolist()
        finite = all(map(within_state_bound, values))
        if not finite:  # rolled back to the last finite state
            backend.set_state(prev)
            lam = prev_lam
            q, qd = backend.joint_state()
            true = np.concatenate([q, qd, [lam]])
            values = true.tolist()
        self._k = k + 1
        self._lam_true = lam
        self._meas = pert.sense(ONE_ARM, np.array([k + 1]), true[None])[0] if pert.sensors else true
        return applied, q, max(map(abs, values[self.n_joints : 2 * self.n_joints])), lam, finite

    def _reset_joints(self, sc) -> None:
        """:meth:`reset`'s start for an arm of ``n`` joints: the reference's table (as the batched
        env's, checked there), at rest on its reference, and the first measurement."""
        k = self.n_joints - 1
        if sc.initial_q1 is not None or sc.initial_qd1 != 0.0:
            raise ValueError(
                f"Scenario {sc.name!r} sets initial_q1/initial_qd1, the paper's one free joint; an arm of {k} free "
                "joints starts at rest on its reference (leave them at None and 0)."
            )
        if self._table is not None and (self._table_of is self._ref or self._table_of == self._ref):
            table = self._table  # a deterministic reference (the paper's) samples equal every episode
        else:
            table = reference_rows(self._ref, np.arange(self.n_steps + 1) * self.dt, self.n_joints, sc.name)
        self._table, self._table_of = table, self._ref
        self.backend.reset(table[0, :k], 0.0)
        q, qd = self.backend.joint_state()
        self._meas = self._pert.sense(ONE_ARM, np.zeros(1, dtype=np.int64), np.concatenate([q, qd, [0.0]])[None])[0]

    def _reference(self, k: int):
        """The reference at step ``k``: ``(q1d, q1d', q1d'', lambda_d)``, or an arm of ``n`` joints' ``3k + 1`` values."""
        return self._table[k] if self._planar else self._ref(k * self.dt)

    def __deepcopy__(self, memo):
        """A copy in the same state (EzPickle's pickling would rebuild it unreset)."""
        new = type(self).__new__(type(self))
        memo[id(self)] = new
        for k, v in self.__dict__.items():
            setattr(new, k, copy.deepcopy(v, memo))
        return new

    def _true_measurement(self) -> np.ndarray:
        """The two-link arm's ``[q1, q2, q1', q2', lambda]``."""
        return np.array([*self.backend.joint_state(), self._lam_true])

    # ---------------------------------------------------------------- rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode; pass render_mode="rgb_array" or "human" to gym.make.')
            return None
        frame = self._mujoco_frame() if hasattr(self.backend, "render") else None
        if frame is None:
            from crobot_gym.envs.rendering import draw_arm

            frame = draw_arm(self.plant, self._obs, self._last_info)
        if self.render_mode == "rgb_array":
            return frame
        if self._renderer is None:
            from crobot_gym.envs.rendering import HumanWindow

            self._renderer = HumanWindow()
        self._renderer.show(frame, 1.0 / self.metadata["render_fps"])
        return None

    def _mujoco_frame(self):
        """MuJoCo's renderer where an OpenGL context exists, else None (once warned)."""
        if self._mujoco_render_failed:
            return None
        try:
            return self.backend.render()
        except Exception as exc:  # no EGL/OSMesa/GLFW context: fall back to the 2-D drawing
            self._mujoco_render_failed = True
            gym.logger.warn(
                f"MuJoCo could not render ({type(exc).__name__}: {exc}); falling back to the 2-D "
                "drawing. Set MUJOCO_GL=egl (or osmesa) before importing mujoco for MuJoCo's renderer."
            )
            return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.backend.close()


class ConstrainedArmWallEnv(ConstrainedArmEnv):
    """``ConstrainedArmWall-v1``: the two-link arm pressing down on a table while sliding along it.

    ``ConstrainedArm-v1`` on the ``wall`` task of :mod:`crobot_gym.tasks` (``task="wall"``):
    the surface is the straight line ``y = 1.2 m`` below joint 1 (gravity acts along +y),
    :class:`~crobot_gym.model.surfaces.Wall` with ``phi = n . p - offset``, ``n = (0, -1)``. What
    differs from ``ConstrainedArm-v1``:

    - **The reduced model is general**: ``q2 = sigma(q1)`` varies along the table and
      ``L(q1) = [1, -J1/J2]^T`` with it (its lower entry from -2.12 to -0.78 over the reference;
      ``q2`` from -7.0 to -84.4 deg).
    - **Force in newtons**: ``|grad phi| = 1``, so ``lambda`` and ``lambda_d`` are the normal
      force [N] (observation entries 4 and 8, ``info["force_error"]``); ``lambda > 0`` presses.
    - **References**: ``q1d(t) = 45 + 27.5 (1 - cos 1.26 t)`` deg (45 -> 100 deg, held from
      2.49 s) and ``lambda_d = 20 N``; the ``train``/``test`` families draw trajectories in
      ``[50, 110]`` deg and forces in ``[10, 30]`` N. The reachable arc is ``(23.6, 156.4)`` deg:
      at its ends link 2 stands normal to the table and ``J2 = 0``; an arm driven past one
      terminates with ``"non_finite"``.
    - **Starting state**: ``q = (45, -7.0) deg`` (``elbow = +1``: link 2 points to the table
      ahead of the elbow).

    Action space, observation layout, reward, termination rules, infos and arguments are
    ``ConstrainedArm-v1``'s (see :class:`ConstrainedArmEnv`); ``scenario`` names a scenario of the
    suite, which runs on the table (``"test"``: the test family on it). MuJoCo: the table as a
    bilateral equality (``surface_model="bilateral"``) or a rigid box it presses on (``"contact"``).

    ## Version History
    * v1: no registered ``max_episode_steps`` (see :class:`ConstrainedArmEnv`, "Episode length").
    * v0 (deprecated, warns): initial version.
    """

    def __init__(self, scenario: str | Scenario = "paper", **kwargs):
        kwargs.setdefault("task", "wall")
        super().__init__(scenario, **kwargs)


class ConstrainedArmOffsetCircleEnv(ConstrainedArmEnv):
    """``ConstrainedArmOffsetCircle-v1``: the two-link arm on a circle that is not centred on joint 1.

    ``ConstrainedArm-v1`` on the ``offset_circle`` task of :mod:`crobot_gym.tasks`
    (``task="offset_circle"``): the circle of radius 0.9 m about ``(0.6, 0.3)`` m,
    ``phi = |p - c|^2 - r^2``. Joint 1 lies inside it, so every ``q1`` is reachable and the
    paper's references apply unchanged (``q1d`` of (34), ``lambda_d = 10 N/m``, normal force
    ``2 r lambda = 1.8 lambda`` N). What differs from the paper's task is the geometry: ``q2 =
    sigma(q1)`` goes from 120.4 to 58.9 deg over the reference and ``L(q1) = [1, l2]^T`` has
    ``l2`` from -0.86 to +1.01, so ``L'``, the Hessian term and the coupling of motion and force all
    act (on the paper's circle ``L = [1 0]^T`` and the reduced model is a pendulum). Starting
    state ``q = (-90, 120.4) deg``.

    Everything else is ``ConstrainedArm-v1``'s (see :class:`ConstrainedArmEnv`).

    ## Version History
    * v1: no registered ``max_episode_steps`` (see :class:`ConstrainedArmEnv`, "Episode length").
    * v0 (deprecated, warns): initial version.
    """

    def __init__(self, scenario: str | Scenario = "paper", **kwargs):
        kwargs.setdefault("task", "offset_circle")
        super().__init__(scenario, **kwargs)
