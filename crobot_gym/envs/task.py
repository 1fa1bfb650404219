"""What the single and the batched ``ConstrainedArm-v1`` share, written once.

- :func:`make_task`: the keyword arguments of the env resolved into a :class:`Task` (the
  scenario members, their plants, timing, spaces, what controllers are told);
- :func:`reward_terms`, :func:`termination_code` and :func:`observation`: the per-step
  reward, termination rule and observation. They run on floats (one arm) and on ``(N,)``
  arrays (a batch), so both envs compute them with the same code: the rules themselves
  (:func:`reward_of`, :func:`termination_of`) are plain functions of one arm's floats, which
  Python runs for the single env and numba compiles into one loop over a batch
  (:func:`step_outcome`, with the infos computed from them), instead of a NumPy call per
  operation on small arrays.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from gymnasium import spaces
from numba import njit

from crobot_gym.episodes import put_on_task, resolve_members
from crobot_gym.model import model_of
from crobot_gym.model._jit import jitable
from crobot_gym.model.params import ArmParams, is_real, quote
from crobot_gym.model.planar import PlanarArmParams
from crobot_gym.model.surfaces import SURFACES, Surface
from crobot_gym.policy import ControlContext, observation_size
from crobot_gym.references import as_reference_spec, reference_table
from crobot_gym.scenarios import Scenario
from crobot_gym.tasks import get_task

#: ``info["termination"]`` by code: 0 is a running episode.
TERMINATIONS = (None, "non_finite", "tracking_error", "joint_speed", "contact_lost", "simulator_warning")
_RAD2DEG = 180.0 / math.pi
#: Largest magnitude of a state value (angle, speed, multiplier) that a step keeps: a step past it
#: (or to inf or NaN) has diverged and is rolled back, ``termination="non_finite"``. Far beyond any
#: arm's motion, and low enough that the squared errors of the reward stay in float range (a state
#: of 1e207 was finite but its force error squared to -inf).
MAX_STATE = 1e100
#: Largest weight of a reward term (:class:`RewardWeights`), for the same float range.
MAX_REWARD_WEIGHT = 1e6
#: Largest ``max_tracking_error`` [rad]: the termination charge squares it.
MAX_TRACKING_BOUND = 1e6


def within_state_bound(x):
    """``|x| <= MAX_STATE`` (False for inf and NaN): a float gives a bool, an array its elements'."""
    return within_bound(x, MAX_STATE)


@jitable
def within_bound(x, bound):
    """``|x| <= bound``: :func:`within_state_bound` with the bound given (as a kernel takes it)."""
    return abs(x) <= bound


@njit(cache=True, error_model="numpy")
def _true_rows_kernel(q, qd, lam, bound):
    n, j = q.shape
    true, ok, speed = np.empty((n, 2 * j + 1)), np.empty(n, dtype=np.bool_), np.empty(n)
    for i in range(n):
        inside, top = within_bound(lam[i], bound), 0.0
        for a in range(j):
            true[i, a], true[i, j + a] = q[i, a], qd[i, a]
            inside = inside and within_bound(q[i, a], bound) and within_bound(qd[i, a], bound)
            w = abs(qd[i, a])
            if w > top or w != w:  # NaN wins, as in NumPy's max
                top = w
        true[i, 2 * j] = lam[i]
        ok[i], speed[i] = inside, top
    return true, ok, speed


def true_rows(q, qd, lam):
    """``(true, ok, speed)`` of a batch's state at a period's end, in one compiled loop: the true
    measurement rows ``[q, q', lambda]`` ``(N, 2 n + 1)``, whether each is within the state bound
    (:func:`within_state_bound`, every entry) and the largest joint speed ``max_i |q_i'|`` (NaN
    where a speed is NaN: the arm is then outside the bound)."""
    as_f = np.ascontiguousarray
    return _true_rows_kernel(as_f(q, dtype=np.float64), as_f(qd, dtype=np.float64), as_f(lam, dtype=np.float64),
                             float(MAX_STATE))  # fmt: skip


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the per-step cost; the reward is ``-dt * cost`` so the return is ``-integral``.

    The defaults weigh a 1 deg tracking error like a 1 N/m force error (the task is both), and
    the torque lightly (a regulariser: 20 N m costs like 0.2 deg).

    Attributes:
        tracking: weight of ``e_m^2`` [1/(deg^2 s)] (``e_m = q1 - q1d`` in degrees).
        force: weight of ``e_lambda^2`` [1/((N/m)^2 s)] (``e_lambda = lambda - lambda_d``).
        torque: weight of ``|u|^2`` [1/((N m)^2 s)].
    """

    tracking: float = 1.0
    force: float = 1.0
    torque: float = 1e-4

    def __post_init__(self) -> None:
        for k in ("tracking", "force", "torque"):
            v = getattr(self, k)
            if not (is_real(v) and math.isfinite(v) and 0 <= v <= MAX_REWARD_WEIGHT):
                raise ValueError(f"RewardWeights.{k} must be a number in [0, {MAX_REWARD_WEIGHT:g}], got {v!r}.")


def clip_command(u, limit: float):
    """``(command, saturated)``: the torques ``u`` clipped to ``[-limit, limit]``, and whether a
    joint was clipped (one bool for an arm's ``(n,)`` torques, one per arm for ``(N, n)``)."""
    u = np.asarray(u)
    if u.ndim == 1:  # one arm: Python floats take 4 us, np.clip and np.any on 2 values 6 to 15 us
        values = u.tolist()
        clipped = [min(max(x, -limit), limit) for x in values]
        return np.array(clipped, dtype=np.float64), clipped != values
    if u.ndim == 2 and u.dtype == np.float64:  # a batch's torques: one compiled loop
        return clip_batch(u, limit)[:2]
    command = np.minimum(np.maximum(u, -limit), limit)  # np.clip's values, at a third of its cost on a small batch
    return command, (command != u).any(axis=-1)


def clip_batch(u: np.ndarray, limit: float):
    """:func:`clip_command` of a batch's ``(N, n)`` float64 torques in one compiled loop, and whether
    every torque is finite: ``(command, saturated, finite)``."""
    return _clip_kernel(np.ascontiguousarray(u), float(limit))


@njit(cache=True, error_model="numpy")
def _clip_kernel(u, limit):
    """:func:`clip_command` of ``(N, n)`` torques, with ``np.minimum(np.maximum(u, -limit), limit)``'s
    values (NaN stays NaN, -0.0 stays -0.0) and ``(command != u).any(axis=-1)``, and whether every
    torque is finite."""
    n, j = u.shape
    command, saturated = np.empty((n, j)), np.zeros(n, dtype=np.bool_)
    finite = True
    for i in range(n):
        for a in range(j):
            x = u[i, a]
            c = x if x != x else (-limit if x < -limit else (limit if x > limit else x))
            command[i, a] = c
            if c != x:
                saturated[i] = True
            finite = finite and math.isfinite(x)
    return command, saturated, finite


def step_info(t, e_m, e_lam, lam, lam_d, scale, applied, command, saturated, psi, contact: dict,
              rewards: tuple, termination) -> dict:  # fmt: skip
    """The ``info`` of a step, the same keys and rules for one arm (floats) and a batch (arrays of
    the arms): ``e_m`` the tracking error [rad], ``e_lam`` the force error, ``lam``, ``lam_d`` the
    multiplier and its reference, ``scale`` the normal force per unit of it, ``applied`` and
    ``command`` the torques sent to the plant and asked for, ``psi`` the constraint residual,
    ``contact`` the backend's contact signals (``penetration``, ``in_contact``...), ``rewards``
    ``(tracking, force, torque, termination)``."""
    return info_of(t, e_m, e_m * _RAD2DEG, e_lam, lam, lam_d, scale * lam, scale * lam_d, applied, command, saturated,
                   psi, contact, rewards, termination)  # fmt: skip


def info_of(t, e_m, e_deg, e_lam, lam, lam_d, normal, normal_d, applied, command, saturated, psi, contact: dict,
            rewards: tuple, termination) -> dict:  # fmt: skip
    """:func:`step_info` with what it computes given (``e_deg`` the tracking error in degrees,
    ``normal`` and ``normal_d`` the normal force and its reference): the batched env has them from
    :func:`step_outcome`."""
    r_track, r_force, r_torque, r_term = rewards
    return {
        "t": t, "tracking_error": e_m, "tracking_error_deg": e_deg, "force_error": e_lam, "lambda": lam,
        "lambda_d": lam_d, "normal_force": normal, "normal_force_d": normal_d, "torque": applied,
        "torque_command": command, "saturated": saturated, "constraint_residual": psi, **contact,
        "reward_tracking": r_track, "reward_force": r_force, "reward_torque": r_torque, "reward_termination": r_term,
        "termination": termination,
    }  # fmt: skip


@jitable
def reward_of(w_tracking, w_force, w_torque, dt, e_m, e_lam, uu):
    """The rule of :func:`reward_terms` for one arm: ``uu`` the sum of the squared torques."""
    e_deg = e_m * _RAD2DEG
    return -dt * w_tracking * (e_deg * e_deg), -dt * w_force * (e_lam * e_lam), -dt * w_torque * uu


def reward_terms(w: RewardWeights, dt: float, e_m, e_lam, u1, u2, *more):
    """``(reward_tracking, reward_force, reward_torque)`` of one step: ``-dt`` times the weighted
    squares of the tracking error [deg] (with several free joints, the norm of their errors), the
    force error [N/m] and the applied torque [N m] (one value or array per joint: ``u1, u2`` and
    those of ``more`` joints)."""
    uu = u1 * u1 + u2 * u2
    for x in more:
        uu = uu + x * x
    return reward_of(w.tracking, w.force, w.torque, dt, e_m, e_lam, uu)


def termination_rate(task: "Task") -> float:
    """The cost rate [1/s] charged for every second an episode does not live (see
    :func:`termination_charge`), without its force part: the tracking error at its termination
    bound and every joint torque at the limit, ``w_t (max_tracking_error [deg])^2 + n w_u tau_max^2``
    (``n = 2`` joints on the paper's arm)."""
    w = task.reward_weights
    return w.tracking * (task.max_tracking_error * _RAD2DEG) ** 2 + float(task.n_joints) * w.torque * task.torque_limit**2


def termination_charge(task: "Task", k, lam_d_sq_tail):
    """The reward charged at a termination after step ``k``: an episode that ends early pays for
    the rest of its horizon, steps ``k+1 .. n_steps``, at the cost rate of sitting on the
    termination bound: the tracking error at ``max_tracking_error``, no contact force at all
    (``e_lambda = -lambda_d``, the reference's own ``lambda_d`` over those steps) and both torques
    at the limit. So ending an episode never costs less than living it out at the bound, and a
    policy that falls over ranks below any that stays up with errors inside the bounds.

    ``lam_d_sq_tail`` is the sum of ``lambda_d(t_j)^2`` over the remaining steps. Returns
    ``-dt (remaining rate + w_force lam_d_sq_tail)``, 0 when no step remains; floats or arrays."""
    remaining = np.maximum(task.n_steps - np.asarray(k), 0)
    charge = -task.dt * (remaining * termination_rate(task) + task.reward_weights.force * np.asarray(lam_d_sq_tail))
    return float(charge) if np.ndim(charge) == 0 else charge


def termination_code(finite, e_m, speed, max_tracking_error: float, max_joint_speed: float, in_contact=True,
                     terminate_on_contact_loss: bool = False):  # fmt: skip
    """Index into :data:`TERMINATIONS`: the first rule that fires, in its order (a non-finite
    state, the tracking error past its bound, a joint speed past its bound, a lift-off if asked),
    from the true signals. Floats give an ``int``, arrays an ``int`` array. ``speed`` is the
    largest joint speed ``max_i |q_i'|`` (finite wherever the state is)."""
    if isinstance(e_m, float) or np.ndim(e_m) == 0:
        return termination_of(finite, e_m, speed, max_tracking_error, max_joint_speed,
                              terminate_on_contact_loss and not in_contact)  # fmt: skip
    e_m = np.array(e_m, dtype=np.float64)
    lost = np.array(np.broadcast_to(~np.asarray(in_contact, dtype=bool) & terminate_on_contact_loss, e_m.shape))
    finite, speed = (np.array(np.broadcast_to(x, e_m.shape), dtype=t) for x, t in ((finite, bool), (speed, float)))
    return _termination_kernel(finite, e_m, speed, float(max_tracking_error), float(max_joint_speed), lost)


@jitable
def termination_of(finite, e_m, speed, max_tracking_error, max_joint_speed, lost):
    """The rule of :func:`termination_code` for one arm (``lost``: lift-off, and asked to end there)."""
    if not finite:
        return 1
    if abs(e_m) > max_tracking_error:
        return 2
    if speed > max_joint_speed:
        return 3
    return 4 if lost else 0


@njit(cache=True)
def _termination_kernel(finite, e_m, speed, max_tracking_error, max_joint_speed, lost):
    code = np.empty(e_m.shape[0], dtype=np.int64)
    for i in range(e_m.shape[0]):
        code[i] = termination_of(finite[i], e_m[i], speed[i], max_tracking_error, max_joint_speed, lost[i])
    return code


class StepOutcome(NamedTuple):
    """What :func:`step_outcome` gives for a batch of arms: ``rows`` ``(12, N)``, one row of each
    of :data:`OUTCOME_ROWS` (each row a fresh array of the step), the termination codes and the
    termination and truncation masks."""

    rows: np.ndarray
    code: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray


#: The rows of :attr:`StepOutcome.rows`, in order: the step's time, the tracking error [rad] and
#: [deg], the force error, ``lambda_d``, the normal force and its reference, the reward terms and
#: the reward (``reward_termination`` 0: an ending arm's charge is added after, as the reward is
#: summed: ``tracking + force + torque + termination``).
OUTCOME_ROWS = ("t", "tracking_error", "tracking_error_deg", "force_error", "lambda_d", "normal_force",
                "normal_force_d",
                "reward_tracking", "reward_force", "reward_torque", "reward_termination", "reward")  # fmt: skip


@njit(cache=True, error_model="numpy")
def _outcome_kernel(weights, dt, e_m, lam, lam_d, scale, u, finite, speed, k, max_tracking_error, max_joint_speed,
                    n_steps, max_steps):  # fmt: skip
    n = e_m.shape[0]
    rows, code = np.empty((12, n)), np.empty(n, dtype=np.int64)
    terminated, truncated = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
    for i in range(n):
        uu = u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1]
        for j in range(2, u.shape[1]):
            uu = uu + u[i, j] * u[i, j]
        e_lam = lam[i] - lam_d[i]
        r_track, r_force, r_torque = reward_of(weights[0], weights[1], weights[2], dt, e_m[i], e_lam, uu)
        c = termination_of(finite[i], e_m[i], speed[i], max_tracking_error, max_joint_speed, False)
        rows[0, i], rows[1, i], rows[2, i], rows[3, i] = k[i] * dt, e_m[i], e_m[i] * _RAD2DEG, e_lam
        rows[4, i], rows[5, i], rows[6, i] = lam_d[i], scale[i] * lam[i], scale[i] * lam_d[i]
        rows[7, i], rows[8, i], rows[9, i], rows[10, i] = r_track, r_force, r_torque, 0.0
        rows[11, i] = r_track + r_force + r_torque + 0.0  # + reward_termination: adding 0.0 makes -0.0 +0.0
        code[i] = c
        terminated[i] = c != 0
        truncated[i] = (c == 0 and k[i] >= n_steps) or (max_steps >= 0 and k[i] >= max_steps)
    return rows, code, terminated, truncated


@functools.lru_cache(maxsize=64)
def _weights(w: RewardWeights) -> np.ndarray:
    """A task's reward weights as the kernels take them, ``[tracking, force, torque]`` (read-only)."""
    out = np.array([w.tracking, w.force, w.torque])
    out.flags.writeable = False
    return out


def step_outcome(task: "Task", e_m, lam, lam_d, scale, u, finite, speed, k, max_episode_steps=None) -> StepOutcome:
    """A batch's step after its physics, in one compiled loop: the reward terms
    (:func:`reward_of`), the termination code (:func:`termination_of`), the truncation and the
    infos computed from them (:data:`OUTCOME_ROWS`), for the arms' ``(N,)`` tracking errors,
    multipliers and their references, force scales, torques ``u`` ``(N, n)``, finiteness,
    largest joint speeds and new step counts ``k``, always in contact (the analytic plant's
    constraint holds). An arm is truncated when it did not terminate and ``k`` reached the
    horizon, or (terminated or not, as ``TimeLimit``) ``k`` reached ``max_episode_steps``."""
    weights = _weights(task.reward_weights)
    as_f = np.ascontiguousarray
    out = _outcome_kernel(weights, float(task.dt), as_f(e_m, dtype=np.float64), as_f(lam, dtype=np.float64),
                          as_f(lam_d, dtype=np.float64), as_f(scale, dtype=np.float64), as_f(u, dtype=np.float64),
                          as_f(finite, dtype=bool), as_f(speed, dtype=np.float64), as_f(k, dtype=np.int64),
                          float(task.max_tracking_error), float(task.max_joint_speed), int(task.n_steps),
                          -1 if max_episode_steps is None else int(max_episode_steps))  # fmt: skip
    return StepOutcome(*out)


def reference_rows(ref, times: np.ndarray, n_joints: int, name: str) -> np.ndarray:
    """A sampled reference ``ref`` of scenario ``name`` at ``times``, as the envs' table ``(T, 3k + 1)``
    (:func:`~crobot_gym.references.reference_table`), or the ``ValueError`` that says it does not fit
    an arm of ``n_joints`` (``k = n_joints - 1`` free joints)."""
    table = reference_table(ref, times)
    k = n_joints - 1
    if table.shape[1] != 3 * k + 1:
        raise ValueError(
            f"The reference of {name!r} gives {table.shape[1]} values per time; this arm has {k} free joint(s) and "
            f"needs {3 * k + 1} (q1d, q1d', q1d'' per free joint and lambda_d): give a JointReference with one "
            "trajectory per free joint."
        )
    return table


def check_seed(seed, where: str = "reset"):
    """``seed`` as a Python int (a NumPy integer too) if it is a non-negative whole number, None if
    None, else ``ValueError``: ``True`` (a bool) or ``1.5`` seeded as 1 on one env and failed on
    another, and ``np.int64(3)`` failed on the single env alone."""
    if seed is None:
        return None
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_) and seed >= 0:
        return int(seed)
    from crobot_gym.model.params import quote

    raise ValueError(f"{where}: seed must be None or a non-negative integer, got {quote(seed)}.")


def observation(meas, ref) -> np.ndarray:
    """The observation: the measured ``q1, q2, q1', q2', lambda`` and the references
    ``q1d, q1d', q1d'', lambda_d``; shapes ``(5,), (4,) -> (9,)`` or ``(N, 5), (N, 4) -> (N, 9)``."""
    return np.concatenate([meas, ref], axis=-1).astype(np.float64, copy=False)


@dataclass
class Task:
    """A resolved ``ConstrainedArm-v1`` configuration (what both envs are built from).

    Attributes:
        members: the scenarios an episode is drawn from (one unless a family).
        plants: the true constrained model of each member.
        reward_weights, max_tracking_error, max_joint_speed, terminate_on_contact_loss,
            charge_termination: the episode rules (see :func:`termination_charge`).
        dt: control period [s]; n_steps: steps of an episode; torque_limit [N m].
        control_context: what controllers are told (shared by the members).
    """

    members: list
    plants: list
    reward_weights: RewardWeights
    max_tracking_error: float
    max_joint_speed: float
    terminate_on_contact_loss: bool
    charge_termination: bool
    dt: float
    n_steps: int
    torque_limit: float
    control_context: ControlContext

    @property
    def n_joints(self) -> int:
        """Joints of the arm (2: the paper's)."""
        return self.control_context.nominal.n

    @property
    def action_space(self) -> spaces.Box:
        tl = float(self.torque_limit)
        return spaces.Box(-tl, tl, shape=(self.n_joints,), dtype=np.float32)

    @property
    def observation_space(self) -> spaces.Box:
        nominal = self.control_context.nominal
        return spaces.Box(-np.inf, np.inf, shape=(observation_size(nominal.n, nominal.m),), dtype=np.float64)


def as_dataclass(cls, value, name: str):
    """``value`` as a ``cls`` (a ``cls``, a mapping of its fields, or None), else ``ValueError``."""
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        try:
            return cls(**value)
        except TypeError as exc:
            fields = ", ".join(f.name for f in dataclasses.fields(cls))
            raise ValueError(f"{name}: {exc}; {cls.__name__}'s fields are {fields}.") from exc
    raise ValueError(f"{name} must be a {cls.__name__} (or a mapping of its fields), got {type(value).__name__} {value!r}.")


def _arm(value, name: str):
    """An arm's parameters: :class:`ArmParams` (or a mapping of its fields), a
    :class:`PlanarArmParams`, or None."""
    return value if isinstance(value, PlanarArmParams) else as_dataclass(ArmParams, value, name)


def arm_joints(scenario="paper", task=None, params=None, **_) -> int:
    """The number of joints of the arm these env keyword arguments make (``params``, else the
    task's arm, else the scenario's)."""
    if params is None and task is not None:
        params = get_task(task).plant
    if params is None:
        params = resolve_members(scenario)[0].plant
    return params.n


def is_planar(**kwargs) -> bool:
    """Whether these env keyword arguments make an arm of more than two links (a
    :class:`PlanarArmParams` plant: the ``n``-joint model, the ``ConstrainedArm3Wall-v1`` id)."""
    return arm_joints(**kwargs) > 2


def as_surface(value, name: str = "surface"):
    """``value`` as a :class:`~crobot_gym.model.surfaces.Surface`: a surface, None, or a mapping of
    its fields with an optional ``kind`` (``circle`` by default, ``wall``, ``ellipse``)."""
    if value is None or isinstance(value, Surface):
        return value
    if isinstance(value, Mapping):
        fields = dict(value)
        kind = fields.pop("kind", "circle")
        if kind not in SURFACES:
            raise ValueError(f"{name}: unknown kind {kind!r}; known kinds: {', '.join(SURFACES)}.")
        return as_dataclass(SURFACES[kind], fields, name)
    raise ValueError(f"{name} must be a Surface (Circle, Wall, Ellipse, UserSurface) or a mapping of its fields, "
                     f"got {type(value).__name__} {value!r}.")  # fmt: skip


_SHARED = ("nominal", "nominal_surface", "surface", "control_period", "torque_limit", "duration")


def shared_settings(scenario: Scenario) -> tuple:
    """What the members of one env (a family, or the arms of one batched env) must share: what
    controllers are told (the nominal arm and surface) and the timing. Compare with ``==``."""
    return tuple(getattr(scenario, key) for key in _SHARED)


def _reference(reference):
    try:
        return as_reference_spec(reference)
    except TypeError as exc:  # one kind of error for every bad keyword
        raise ValueError(str(exc)) from None


def make_task(scenario: str | Scenario = "paper", *, task=None, params=None, nominal_params=None, surface=None, reference=None,
              duration=None, control_period=None, torque_limit=None, reward_weights=None,
              max_tracking_error: float = math.radians(45.0), max_joint_speed: float = 50.0,
              terminate_on_contact_loss: bool = False, charge_termination: bool = True) -> Task:  # fmt: skip
    """Resolve the env's keyword arguments (see :class:`~crobot_gym.envs.ConstrainedArmEnv`).

    ``params``, ``nominal_params``, ``surface`` and ``reward_weights`` take their dataclass or a
    mapping of its fields; anything else raises ``ValueError`` naming what is expected. ``task``
    (a name of :mod:`crobot_gym.tasks`) puts every member scenario on that task first."""
    for key, v in (("max_tracking_error", max_tracking_error), ("max_joint_speed", max_joint_speed)):
        if not (is_real(v) and math.isfinite(v) and v > 0):
            raise ValueError(f"{key} must be a positive finite number, got {quote(v)}.")
    if max_tracking_error > MAX_TRACKING_BOUND:  # the termination charge squares it: 1e300 overflowed
        raise ValueError(f"max_tracking_error must be at most {MAX_TRACKING_BOUND:g} rad (a bound that never fires is "
                         f"a large one, not an infinite one), got {quote(max_tracking_error)}.")  # fmt: skip
    for key, v in (("terminate_on_contact_loss", terminate_on_contact_loss), ("charge_termination", charge_termination)):
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{key} must be True or False, got {quote(v)}.")
    params, nominal_params = _arm(params, "params"), _arm(nominal_params, "nominal_params")
    surface, reward_weights = as_surface(surface, "surface"), as_dataclass(RewardWeights, reward_weights, "reward_weights")
    members = resolve_members(scenario)
    if task is not None:  # the task's arm, surface and references (crobot_gym.tasks)
        arm_task = get_task(task)
        members = [put_on_task(arm_task, m) for m in members]
    overrides = {
        "plant": params, "nominal": nominal_params, "surface": surface,
        "reference": None if reference is None else _reference(reference),
        "duration": duration, "control_period": control_period, "torque_limit": torque_limit,
    }  # fmt: skip
    overrides = {k: v for k, v in overrides.items() if v is not None}
    members = [m.replace(**overrides) for m in members]
    first = members[0]
    for m in members[1:]:
        for key, mine, theirs in zip(_SHARED, shared_settings(m), shared_settings(first)):
            if mine != theirs:
                raise ValueError(
                    f"Scenarios of one family must share {key} (what controllers are told and the "
                    f"timing); {m.name!r} differs from {first.name!r}."
                )
    dt = first.control_period
    return Task(
        members=members,
        plants=[model_of(m.true_plant(), m.true_surface()) for m in members],
        reward_weights=reward_weights or RewardWeights(),
        max_tracking_error=float(max_tracking_error),
        max_joint_speed=float(max_joint_speed),
        terminate_on_contact_loss=bool(terminate_on_contact_loss),
        charge_termination=bool(charge_termination),
        dt=dt,
        n_steps=int(round(first.duration / dt)),
        torque_limit=first.torque_limit,
        control_context=ControlContext(
            nominal=model_of(first.nominal, first.nominal_surface or first.surface),
            control_period=dt,
            torque_limit=first.torque_limit,
        ),
    )
