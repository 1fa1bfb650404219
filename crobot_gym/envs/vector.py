"""The batched env of every arm: N arms stepped at once in arrays, no Python loop over envs.

``gym.make_vec("ConstrainedArm-v1", num_envs=1024)`` returns :class:`ConstrainedArmVectorEnv`
(the env's ``vector_entry_point``). It takes the single env's keyword arguments and gives the
same observations, rewards, terminations, truncations, infos and resets as ``SyncVectorEnv`` of
N single envs (sub-env ``i`` seeded ``seed + i``; Gymnasium's next-step autoreset by default,
or same-step), to floating-point rounding (a test checks every scenario and family of the
suite). The same code computes both: the model's entry-wise formulas, the RK4 integrator, the
perturbation runtimes (:mod:`crobot_gym.perturbations`) and the reward, termination and
observation of :mod:`crobot_gym.envs.task` run on ``(N,)`` arrays here and on floats in the
single env. An arm of more than two links (``ConstrainedArm3Wall-v1``) runs in the same class, on
the ``n``-joint model (see :class:`ConstrainedArmVectorEnv`).

Every scenario runs batched: plant, actuator, torque and sensor perturbations, and families
(each arm draws its own member at every reset, from its own ``np_random``, and its own episode
seed). Only the analytic backend is batched; MuJoCo runs in ``vectorization_mode="sync"``.

Memory: a random reference is tabulated per arm on the control grid at reset
(``8 (n_steps + 1) 4`` bytes, 80 kB for 5 s at 2 ms); a deterministic one (the paper's) once,
shared. A :class:`~crobot_gym.perturbations.NoiseDisturbance` holds its sequence per arm (40 kB).

Importing this module imports neither torch nor Stable-Baselines3; the SB3 adapter lives in
:mod:`agents.vec_env`.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from crobot_gym.envs.analytic import MAX_SUBSTEPS
from crobot_gym.envs.task import (
    TERMINATIONS,
    check_seed,
    clip_batch,
    make_task,
    observation,
    info_of,
    reference_rows,
    step_outcome,
    termination_charge,
    true_rows,
)
from crobot_gym.model.constrained import StackedModel
from crobot_gym.model.planar import StackedPlanarModel
from crobot_gym.model.params import check_start
from crobot_gym.perturbations import EpisodePerturbations, stacked_torque_fn

_TERMINATION_NAMES = np.array(TERMINATIONS, dtype=object)


def _any(mask: np.ndarray) -> bool:
    """``mask.any()`` for a step's few arms: ``np.count_nonzero`` costs a third of it (0.5 against
    1.7 us on one arm), and a step asks this of its masks several times."""
    return np.count_nonzero(mask) > 0


def _all(mask: np.ndarray) -> bool:
    """``mask.all()``, as :func:`_any`."""
    return np.count_nonzero(mask) == mask.size


_ALL = slice(None)
#: Largest per-arm reference table the batched env allocates [bytes] (8 bytes x 4 references x steps x arms).
MAX_TABLE_BYTES = 2**30


class ArmStep(NamedTuple):
    """What a batched env's physics gives the step's rules: one row per live arm, in their order."""

    q1: np.ndarray  #: the free joints' angles [rad], ``(N,)`` (one free joint) or ``(N, k)``
    lam: np.ndarray  #: the multiplier at the period's end
    finite: np.ndarray  #: bool: the step stayed within the state bound (else it was rolled back)
    speed: np.ndarray  #: the largest joint speed ``max_i |q_i'|`` [rad/s]
    psi: np.ndarray  #: the constraint residual
    scale: np.ndarray  #: the normal force per unit multiplier


def _put(infos: dict, key: str, values, mask: np.ndarray) -> None:
    """Add ``values`` (one per arm) for the arms in ``mask`` the way ``SyncVectorEnv`` batches
    the sub-envs' info dicts: the array under ``key``, the bool mask under ``_key``."""
    values = np.asarray(values) if not isinstance(values, np.ndarray) else values
    if key not in infos and mask.all():  # every arm has the key: the values as they are (fresh arrays)
        infos[key], infos[f"_{key}"] = values, mask.copy()
        return
    if key in infos:
        infos[key][mask] = values[mask]
        infos[f"_{key}"] = infos[f"_{key}"] | mask
        return
    arr = np.zeros_like(values) if values.dtype != object else np.full(values.shape, None, dtype=object)
    arr[mask] = values[mask]
    infos[key], infos[f"_{key}"] = arr, mask.copy()


class ConstrainedArmVectorEnv(gym.vector.VectorEnv):
    """N arms in arrays, of any number of joints: the batched
    :class:`~crobot_gym.envs.ConstrainedArmEnv`, with its arguments, seeding, member draws,
    reference tables, torque handling, reward, termination, infos and autoreset, the way
    ``SyncVectorEnv`` gives them.

    Every arm steps through its model's one period call (``model.advance``): the paper's two
    links keep the free joint's ``q1, q1'`` as ``(N,)`` arrays on the entry-wise model, which
    carries its last terms into the next period (a family whose plants stack in one call:
    :class:`~crobot_gym.model.constrained.StackedModel`, the family of each built-in two-link task); an arm of ``n`` joints
    (``task="wall3"``, or ``params`` a :class:`~crobot_gym.model.planar.PlanarArmParams`) keeps its
    ``k = n - 1`` free joints as ``(N, k)`` arrays on the ``n``-joint model's one-period kernel
    (:func:`~crobot_gym.model.planar.advance_reduced`; a family in
    :class:`~crobot_gym.model.planar.StackedPlanarModel`). Observations are ``(N, 2n + 2 + 3k)``,
    actions ``(N, n)``.

    Args:
        num_envs: number of arms N.
        autoreset_mode: ``"next_step"`` (Gymnasium's default: the step after an episode ends
            resets that sub-env) or ``"same_step"`` (reset at once, the final observation and
            info in ``info["final_obs"]`` and ``info["final_info"]``; what SB3 expects).
        n_substeps: RK4 steps per control period, as in the single env.
        arm_members: for a family (or a list of scenarios), the member each arm runs, fixed
            (indices into the members, one per arm), instead of a draw at every reset: arm
            ``i`` then equals the single env of that member scenario (the evaluation runs
            every member and seed of a family in one batch this way).
        **kwargs: the single env's other arguments (``scenario``, ``params``, ``duration``...).
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, autoreset_mode: str = "next_step", *, n_substeps: int = 2,
                 backend: str = "analytic", render_mode: str | None = None, surface_model: str = "bilateral",
                 mujoco_params=None, arm_members=None, max_episode_steps: int | None = None, **kwargs):  # fmt: skip
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}.")
        if backend != "analytic" or surface_model != "bilateral" or mujoco_params is not None:
            raise ValueError(
                "The batched env runs the analytic backend only; for MuJoCo use "
                "gym.make_vec(..., vectorization_mode='sync')."
            )
        if render_mode is not None:
            raise ValueError("The batched env does not render; render one ConstrainedArmEnv instead.")
        if autoreset_mode not in ("next_step", "same_step"):
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step', got {autoreset_mode!r}.")
        if not (isinstance(n_substeps, int) and not isinstance(n_substeps, bool) and 1 <= n_substeps <= MAX_SUBSTEPS):
            raise ValueError(f"n_substeps must be an integer from 1 to {MAX_SUBSTEPS}, got {n_substeps!r}.")
        self.task = task = make_task(**kwargs)
        n = self.num_envs = int(num_envs)
        self.autoreset_mode = autoreset_mode
        mode = gym.vector.AutoresetMode
        self.metadata = {"autoreset_mode": mode.NEXT_STEP if autoreset_mode == "next_step" else mode.SAME_STEP}
        self.single_observation_space = task.observation_space
        self.single_action_space = task.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.control_context = task.control_context
        self.members, self.plants = task.members, task.plants
        self.plant = self.plants[0]
        self.n_joints = task.n_joints
        self.dt, self.n_steps, self.n_substeps = task.dt, task.n_steps, n_substeps
        # A caller's max_episode_steps (gym.make_vec passes it; -v0's spec did, 2500): each arm is
        # truncated there as Gymnasium's TimeLimit truncates each env of SyncVectorEnv (-1 or None: no
        # limit but the env's own, the end of its reference).
        if max_episode_steps is not None and not (isinstance(max_episode_steps, (int, np.integer))
                                                  and not isinstance(max_episode_steps, bool)):
            raise ValueError(f"max_episode_steps must be an integer (or -1 or None for no limit), got {max_episode_steps!r}.")
        self.max_episode_steps = None if max_episode_steps is None or max_episode_steps < 0 else int(max_episode_steps)
        if arm_members is not None:
            arm_members = np.asarray(arm_members)
            if arm_members.shape != (n,) or arm_members.dtype.kind not in "iu" or not (
                    0 <= arm_members.min() and arm_members.max() < len(self.members)):  # fmt: skip
                raise ValueError(f"arm_members must be {n} member indices in [0, {len(self.members)}), got {arm_members!r}.")
        self.arm_members = arm_members
        self._perts = [EpisodePerturbations(sc.perturbations, n, sc.control_period, sc.duration, self.n_joints)
                       for sc in self.members]  # fmt: skip
        self._grid = np.arange(self.n_steps + 1) * self.dt
        self._width = self.single_observation_space.shape[0] - 2 * self.n_joints - 1  # reference entries
        self.lam = np.zeros(n)
        self.meas = np.zeros((n, 2 * self.n_joints + 1))
        self.k = np.zeros(n, dtype=np.int64)
        self.member = np.zeros(n, dtype=np.int64)
        self.episode_seed = np.full(n, None, dtype=object)
        self._np_randoms: list = [None] * n
        self._shared: dict = {}  # member -> (reference, row) of its shared table row
        self._refs = np.zeros((0, self.n_steps + 1, self._width))
        self._ref_index = np.zeros(n, dtype=np.int64)  # which table row each arm reads
        self._own_offset: int | None = None  # first row of the per-arm block
        self._autoreset = np.zeros(n, dtype=bool)
        self._needs_reset = True
        self._all_arms = np.arange(n)  # ``live`` when every arm steps (read only)
        self._all_arms.flags.writeable = False
        self._mask_keys: dict = {}  # the infos' keys -> their masks' keys ("_t" for "t"...) and all-True masks to copy
        self._trues = np.ones(n, dtype=bool)  # copied where an info is True for every arm (a copy is cheaper than np.ones)
        self._episodes = 0  # episodes started (by any arm): what the step's kept draws depend on
        self._groups_kept = None  # (episodes, the members' groups of all arms): see _live_groups
        self._stacked = None  # the last live arms' stacked plants (self._stack)
        self._stacked_at = -1  # the episodes started when they were checked for every arm (-1: not)
        self._torques_kept: tuple | None = None  # (episodes, live arms, their stacked plant torques)
        # The arm's state and physics, chosen by the arm as in the single env: the paper's two links
        # on (N,) arrays and the entry-wise model, or n joints on (N, k) arrays and the n-joint model.
        self._joints = self.n_joints > 2
        self._stack = StackedPlanarModel if self._joints else StackedModel  # a family's plants for one call
        self._stackable = len(self.plants) > 1 and self._stack.stackable(self.plants)
        if self._joints:
            k = self.n_joints - 1
            self.q1, self.qd1 = np.zeros((n, k)), np.zeros((n, k))
            self._terms = None  # the n-joint model carries nothing from one period to the next
        else:
            self.q1, self.qd1 = np.zeros(n), np.zeros(n)
            self._terms = np.zeros((7, n))  # ConstrainedModel.reduced_terms at (q1, qd1)
            self._terms_ok = np.zeros(n, dtype=bool)

    # ------------------------------------------------------------------ resets
    def _table_row(self, i: int, m: int, ref) -> int:
        """The table row of arm ``i``'s reference. The first reference of each member gets a
        shared row, which every arm whose reference equals it reads (a deterministic reference,
        such as the paper's, samples equal every time: one table for all arms). A reference that
        differs (a random one) gets arm ``i``'s own row."""
        shared = self._shared.get(m)
        if shared is not None and (shared[0] is ref or shared[0] == ref):
            return shared[1]
        if shared is None:
            row = len(self._refs)
            self._refs = np.concatenate([self._refs, np.zeros((1, self.n_steps + 1, self._width))])
            self._shared[m] = (ref, row)
        else:
            if self._own_offset is None:
                size = self.num_envs * (self.n_steps + 1) * self._width * 8
                if size > MAX_TABLE_BYTES:
                    raise ValueError(
                        f"{self.num_envs} arms with random references need {size / 2**30:.1f} GiB of reference tables "
                        f"(one per arm, {self.n_steps + 1} steps); the limit is {MAX_TABLE_BYTES / 2**30:.0f} GiB. "
                        "Use fewer arms or shorter episodes."
                    )
                self._own_offset = len(self._refs)
                self._refs = np.concatenate([self._refs, np.zeros((self.num_envs, self.n_steps + 1, self._width))])
            row = self._own_offset + i
        self._refs[row] = reference_rows(ref, self._grid, self.n_joints, self.members[m].name)
        return row

    def _reset_arm(self, i: int, seed: int | None) -> None:
        """The single env's ``reset`` for arm ``i``, line for line, up to the batched sensing."""
        self._episodes += 1
        if seed is not None:
            self._np_randoms[i], _ = seeding.np_random(seed)
        elif self._np_randoms[i] is None:
            self._np_randoms[i], _ = seeding.np_random()
        np_random = self._np_randoms[i]
        if self.arm_members is not None:
            m = int(self.arm_members[i])
        else:
            m = int(np_random.integers(len(self.members))) if len(self.members) > 1 else 0
        sc = self.members[m]
        self.member[i] = m
        rng, self.episode_seed[i] = sc.episode_rng(seed, np_random)
        ref = sc.reference.sample(rng, sc.duration)
        self._perts[m].reset(i, rng)
        row = self._table_row(i, m, ref)
        self._ref_index[i] = row
        self._start_arm(i, sc, m, self._refs[row, 0])
        self.lam[i], self.k[i] = 0.0, 0

    def _reset_arms(self, ids: np.ndarray, seeds) -> None:
        for i, s in zip(ids, seeds):
            self._reset_arm(int(i), s)
        for m, idx in self._groups(ids):
            self.meas[idx] = self._perts[m].sense(idx, self.k[idx], self._true(idx, m))

    def _reset_infos(self, infos: dict, mask: np.ndarray) -> None:
        _put(infos, "t", np.zeros(self.num_envs), mask)
        _put(infos, "scenario", np.array([sc.name for sc in self.members], dtype=object)[self.member], mask)
        # As SyncVectorEnv: the dtype of the first reset arm's value (int64 for a scenario with
        # episode seeds, object for None); a mix of both (a user's family) stays object.
        es = self.episode_seed
        shown = es[mask]
        ints = len(shown) and all(x is not None for x in shown)
        _put(infos, "episode_seed", np.where(mask, es, 0).astype(np.int64) if ints else es, mask)

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, list | tuple | np.ndarray):
            seeds = [check_seed(s, "reset") for s in seed]
        else:
            seeds = [check_seed(seed, "reset") + i for i in range(self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ValueError(
                f"If seeds are passed as a list the length must match num_envs={self.num_envs} but got length={len(seeds)}."
            )
        mask = np.ones(self.num_envs, dtype=bool)
        if options is not None and "reset_mask" in options:
            options = dict(options)
            mask = options.pop("reset_mask")
            if not (isinstance(mask, np.ndarray) and mask.shape == (self.num_envs,) and mask.dtype == np.bool_ and mask.any()):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) with a True value.")
        ids = np.flatnonzero(mask)
        self._reset_arms(ids, [seeds[i] for i in ids])
        self._autoreset[mask] = False
        self._needs_reset = False
        infos: dict = {}
        self._reset_infos(infos, mask)
        return self._observe(), infos

    # -------------------------------------------------------------------- step
    def _groups(self, ids: np.ndarray):
        """``(member, arm indices)`` for the members present among ``ids``."""
        if len(self.members) == 1:
            yield 0, ids
            return
        mem = self.member[ids]
        for m in range(len(self.members)):
            sel = ids[mem == m]
            if len(sel):
                yield m, sel

    def _live_groups(self, live: np.ndarray) -> list:
        """``list(self._groups(live))``, kept while every arm is live and no episode has started
        (an arm's member is drawn when its episode starts)."""
        if live is not self._all_arms:
            return list(self._groups(live))
        kept = self._groups_kept
        if kept is None or kept[0] != self._episodes:
            kept = self._groups_kept = (self._episodes, list(self._groups(live)))
        return kept[1]

    def _rows(self, live: np.ndarray):
        """What indexes the live arms' rows: a slice of all of them when every arm is live (a view,
        not a copy: most steps), else ``live``."""
        return _ALL if live is self._all_arms else live

    def _observe(self) -> np.ndarray:
        return observation(self.meas, self._refs[self._ref_index, self.k])

    def step(self, actions):
        if self._needs_reset:
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        u = self._checked_actions(actions)
        resetting = self._autoreset.copy() if self.autoreset_mode == "next_step" else np.zeros(self.num_envs, bool)
        live = self._all_arms if not _any(resetting) else np.flatnonzero(~resetting)
        command, saturated, all_finite = clip_batch(u, self.task.torque_limit)
        if not all_finite:  # an arm that resets this step may send anything
            finite = np.isfinite(u[live]).all(axis=1)
            if not finite.all():
                raise ValueError(f"actions must be finite joint torques [N m]; sub-envs {live[~finite].tolist()} are not.")
        applied = command.copy()
        groups = self._live_groups(live)
        for m, idx in groups:
            if self._perts[m].actuators:
                applied[idx] = np.asarray(self._perts[m].actuate(idx, self.k[idx], command[idx]), dtype=np.float64)
        ph = self._physics(live, groups, applied)  # advances self.k and self.meas of the live arms
        rewards, terminated, truncated, info, ref = self._outcome(live, ph, applied, command, saturated)
        obs = observation(self.meas, ref) if len(live) == self.num_envs else self._observe()  # every arm's references
        return self._finish(obs, live, resetting, rewards, terminated, truncated, info)

    def _checked_actions(self, actions) -> np.ndarray:
        """The actions as float64 ``(num_envs, n_joints)``, or the ``ValueError`` saying what they are."""
        n, nj = self.num_envs, self.n_joints
        if isinstance(actions, np.ma.MaskedArray):
            raise ValueError(f"actions must be a plain array of joint torques [N m] of shape ({n}, {nj}), not a masked array.")
        u = np.asarray(actions)
        if u.shape != (n, nj) or u.dtype.kind not in "fiu":  # real floats or integers
            raise ValueError(f"actions must be real joint torques [N m] of shape ({n}, {nj}), got {u.dtype} of shape {u.shape}.")
        return u.astype(np.float64)

    def _outcome(self, live, ph, applied, command, saturated):
        """The live arms' reward (its terms and the termination's charge), termination, truncation
        and step info (:func:`~crobot_gym.envs.task.info_of`), from the physics' results ``ph``:
        the rules and what the infos compute from them in one compiled call
        (:func:`~crobot_gym.envs.task.step_outcome`); and the live arms' reference rows at their
        new step (the observation's, when every arm is live)."""
        n, task, sel = self.num_envs, self.task, self._rows(live)
        k = self.k[sel]
        ref = self._refs[self._ref_index[sel], k]
        e_m, extra = self._tracking_error(ph, ref)
        lam = ph.lam
        out = step_outcome(task, e_m, lam, ref[:, -1], ph.scale, applied[sel], ph.finite, ph.speed, k,
                           self.max_episode_steps)  # fmt: skip
        rows, code, terminated_live, truncated_live = out
        t, e_m, e_deg, e_lam, lam_d, normal, normal_d, r_track, r_force, r_torque, r_term, rewards_live = rows
        if task.charge_termination and _any(code):  # few arms end at once: the rest of each one's reference table
            for j in np.flatnonzero(terminated_live & (k < self.n_steps)):
                i = live[j]
                lam_d_rest = self._refs[self._ref_index[i], self.k[i] + 1:, -1]  # lambda_d: the last reference value
                r_term[j] = termination_charge(task, int(self.k[i]), float(lam_d_rest @ lam_d_rest))
                rewards_live[j] = r_track[j] + r_force[j] + r_torque[j] + r_term[j]
        if len(live) == n:
            rewards, terminated, truncated = rewards_live, terminated_live, truncated_live
        else:
            rewards, terminated, truncated = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
            rewards[live], terminated[live], truncated[live] = rewards_live, terminated_live, truncated_live
        contact = {"penetration": np.zeros(len(live)), "in_contact": self._trues[: len(live)].copy(), **extra}
        info = info_of(t, e_m, e_deg, e_lam, lam, lam_d, normal, normal_d, applied[sel], command[sel], saturated[sel],
                       ph.psi, contact, (r_track, r_force, r_torque, r_term), _TERMINATION_NAMES[code])  # fmt: skip
        return rewards, terminated, truncated, info, ref

    def _finish(self, obs, live, resetting, rewards, terminated, truncated, info):
        """The step's observations (``obs``, each arm's at its new step) and infos in
        ``SyncVectorEnv``'s layout, and the autoreset of the arms whose episode ended
        (``next_step``: at the next call; ``same_step``: now, with their final observation and info)."""
        n = self.num_envs
        infos: dict = {}
        step_mask = ~resetting
        step_infos = info if len(live) == n else {key: self._scatter(live, x) for key, x in info.items()}
        done = terminated | truncated
        if self.autoreset_mode == "same_step" and _any(done):
            infos["final_obs"] = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                infos["final_obs"][i] = obs[i].copy()
            infos["_final_obs"] = done.copy()
            infos["final_info"] = {}
            for key, val in step_infos.items():
                _put(infos["final_info"], key, val, done)
            infos["_final_info"] = done.copy()
            step_mask = ~done
            resetting = done
        if _all(step_mask) and not infos:  # every arm stepped (the usual step): _put's first case, key by key
            keys = tuple(step_infos)
            kept = self._mask_keys.get(keys)
            if kept is None:
                kept = self._mask_keys[keys] = (tuple(f"_{key}" for key in keys), np.ones((len(keys), n), dtype=bool))
            infos.update(step_infos)
            infos.update(zip(kept[0], kept[1].copy()))  # one mask each, as SyncVectorEnv gives (fresh arrays)
        elif _any(step_mask):
            for key, val in step_infos.items():
                _put(infos, key, val, step_mask)
        if _any(resetting):
            ids = np.flatnonzero(resetting)
            self._reset_arms(ids, [None] * len(ids))
            self._reset_infos(infos, resetting)
            obs[resetting] = self._observe()[resetting]
            if self.autoreset_mode == "next_step":
                rewards[resetting], terminated[resetting], truncated[resetting] = 0.0, False, False
        self._autoreset = terminated | truncated if self.autoreset_mode == "next_step" else np.zeros(n, bool)
        return obs, rewards, terminated, truncated, infos

    def _scatter(self, live: np.ndarray, x) -> np.ndarray:
        """The live arms' values ``x`` (one row each) at their places among all arms: zeros (None
        for objects) at the others, whose values the step's info masks out."""
        x = np.asarray(x)
        if len(live) == self.num_envs:
            return x
        out = np.full((self.num_envs,) + x.shape[1:], None, dtype=object) if x.dtype == object else np.zeros((self.num_envs,) + x.shape[1:], x.dtype)
        out[live] = x
        return out

    def close_extras(self, **kwargs):
        pass

    def _stacked_model(self, live: np.ndarray):
        """The family's plants stacked for the live arms (``self._stack``, kept while their members
        stay: checked arm by arm, or known where every arm is live and no episode has started since
        the last check, an arm's member being drawn as its episode starts)."""
        cached = self._stacked
        if cached is not None and live is self._all_arms and self._stacked_at == self._episodes:
            return cached
        member = self.member[live]
        if cached is None or not np.array_equal(cached.index, member):
            cached = self._stacked = self._stack(self.plants, member)
        self._stacked_at = self._episodes if live is self._all_arms else -1
        return cached

    def _stacked_torques(self, live: np.ndarray, groups: list):
        """The plant torques of the live arms of several members as one function
        (:func:`~crobot_gym.perturbations.stacked_torque_fn`), kept while the same arms run the
        same episodes: it holds the arms' draws of their episodes (pulse times, noise sequences),
        so a reset of any arm builds it anew."""
        kept = self._torques_kept
        if kept is None or kept[0] != self._episodes or not (live is kept[1] or np.array_equal(kept[1], live)):
            pos = np.empty(self.num_envs, dtype=np.int64)
            pos[live] = np.arange(len(live))
            fn = stacked_torque_fn([(self._perts[m], pos[idx], idx) for m, idx in groups], len(live))
            kept = self._torques_kept = (self._episodes, live if live is self._all_arms else live.copy(), fn)
        return kept[2]

    def _sense_stacked(self, live: np.ndarray, groups: list, pos: np.ndarray, k: np.ndarray, true: np.ndarray) -> None:
        """The measurements of the live arms stepped in one call (a family stacked): their true
        state rows ``true``, each member with sensors on its own arms (``pos``: where each arm sits
        among the live ones; ``k`` their new step counts)."""
        self.meas[self._rows(live)] = true
        for m, idx in groups:
            if self._perts[m].sensors:
                j = pos[idx]
                self.meas[idx] = self._perts[m].sense(idx, k[j], true[j])

    # ------------------------------------------------------- the arm's physics
    def _start_arm(self, i: int, sc, m: int, ref0: np.ndarray) -> None:
        """Put arm ``i`` (member ``m``, scenario ``sc``) at its initial state; ``ref0`` is its
        reference at ``t = 0``."""
        if self._joints:
            return self._start_joints(i, sc, m, ref0)
        q1 = sc.initial_q1 if sc.initial_q1 is not None else ref0[0]
        check_start(float(q1), self.plants[m].sigma)
        self.q1[i], self.qd1[i] = q1, sc.initial_qd1
        self._terms_ok[i] = False

    def _true(self, idx: np.ndarray, m: int) -> np.ndarray:
        """The true measurement ``[q, q', lambda]`` of arms ``idx`` (member ``m``), ``(len(idx), 2 n + 1)``."""
        q, qd, _, _ = self.plants[m].state_at(self.q1[idx], self.qd1[idx])
        return np.column_stack([q, qd, self.lam[idx]])

    def _physics(self, live: np.ndarray, groups: list, applied: np.ndarray) -> ArmStep:
        """One control period of the live arms under the applied torques: updates their state,
        ``self.k`` and ``self.meas``; returns the :class:`ArmStep` of the live arms. A member's arms,
        or a family whose plants stack, step in one call of the model (the last period's carry
        passed on: the two-link model's terms); otherwise member by member."""
        with np.errstate(all="ignore"):  # a diverging arm overflows: it is rolled back (_advance)
            if len(groups) == 1:  # one member: its arms are the live ones, in their order
                m, idx = groups[0]
                sel = self._rows(idx)
                torque_fn = self._stacked_torques(live, groups) if self._perts[m].torques else None  # its own sums
                ph, true, k = self._advance(self.plants[m], torque_fn, idx, applied[sel], True)
                self.meas[sel] = self._perts[m].sense(idx, k, true)
                return ph
            if live is self._all_arms:  # each arm's place among the live ones
                pos = self._all_arms
            else:
                pos = np.empty(self.num_envs, dtype=np.int64)
                pos[live] = np.arange(len(live))
            if self._stackable:  # one call for all members' arms, each member's sensors on its own
                sel = self._rows(live)
                model, torque_fn = self._stacked_model(live), self._stacked_torques(live, groups)
                ph, true, k = self._advance(model, torque_fn, live, applied[sel], True)
                self._sense_stacked(live, groups, pos, k, true)
                return ph
            if self._terms is not None:
                self._terms_ok[:] = False  # member by member: no carry
            out = ArmStep(q1=np.zeros((len(live),) + self.q1.shape[1:]), lam=np.zeros(len(live)),
                          finite=np.ones(len(live), bool), speed=np.zeros(len(live)), psi=np.zeros(len(live)),
                          scale=np.zeros(len(live)))  # fmt: skip
            for m, idx in groups:
                j = pos[idx]
                ph, true, k = self._advance(self.plants[m], self._perts[m].torque_fn(idx), idx, applied[idx], False)
                self.meas[idx] = self._perts[m].sense(idx, k, true)
                for field, x in zip(out, ph):
                    field[j] = x
            return out

    def _advance(self, model, torque_fn, idx, applied, carry: bool) -> tuple[ArmStep, np.ndarray, np.ndarray]:
        """Arms ``idx`` one control period on, on ``model`` (a member's plant or the members'
        stacked) under ``torque_fn`` (``model.advance``: either model's period, the same call):
        their :class:`ArmStep`, true measurement rows ``[q, q', lambda]`` and new step counts. With
        ``carry`` the two-link model's terms of the last period start this one, for arms whose
        state has not changed since. A non-finite step is rolled back to the last finite state, as
        the single env does."""
        sel = self._rows(idx)
        k = self.k[sel]
        t0, k = k * self.dt, k + 1  # the new step counts, a new array (written below)
        kept = self._terms is not None and carry
        terms0 = self._terms[:, sel] if kept and _all(self._terms_ok[sel]) else None
        end, terms = model.advance(self.q1[sel], self.qd1[sel], applied, self.dt, self.n_substeps, torque_fn, t0, terms0)
        if kept:
            self._terms[:, sel] = terms
            self._terms_ok[sel] = True
        q1, v1, lm, q, qd, psi, scale = end
        true, ok, speed = true_rows(q, qd, lm)
        if not _all(ok):  # a non-finite step is rolled back to the last finite state
            if self._terms is not None:
                self._terms_ok[idx[~ok]] = False
            rows_ok = ok if q1.ndim == 1 else ok[:, None]
            q1, v1 = np.where(rows_ok, q1, self.q1[sel]), np.where(rows_ok, v1, self.qd1[sel])
            lm = np.where(ok, lm, self.lam[sel])
            q, qd, psi, scale = model.state_at(q1, v1)
            true, _, speed = true_rows(q, qd, lm)
        self.q1[sel], self.qd1[sel], self.lam[sel], self.k[sel] = q1, v1, lm, k
        return ArmStep(q1, lm, ok, speed, psi, scale), true, k

    def _tracking_error(self, ph: ArmStep, ref: np.ndarray):
        """``(e_m, extra infos)``: the tracking error of the live arms against their reference rows
        (signed for one free joint; the norm of the free joints' errors, and each, for more)."""
        if self._joints:
            e = ph.q1 - ref[:, : self.n_joints - 1]
            return np.sqrt((e * e).sum(-1)), {"tracking_errors": e}
        return ph.q1 - ref[:, 0], {}

    def _start_joints(self, i, sc, m, ref0):
        """:meth:`_start_arm` for ``n`` joints: at rest on the reference."""
        k = self.n_joints - 1
        if sc.initial_q1 is not None or sc.initial_qd1 != 0.0:
            raise ValueError(
                f"Scenario {sc.name!r} sets initial_q1/initial_qd1, the paper's one free joint; an arm of {k} free "
                "joints starts at rest on its reference (leave them at None and 0)."
            )
        q1 = ref0[:k]
        check_start(q1, self.plants[m].sigma)
        self.q1[i], self.qd1[i] = q1, 0.0
