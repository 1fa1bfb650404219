"""``ConstrainedArm-v0``: a two-link arm pressing on a circle while tracking a trajectory."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from crobot_gym.envs.analytic import AnalyticBackend
from crobot_gym.model.constrained import ConstrainedModel
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import Circle
from crobot_gym.policy import OBS_NAMES, ControlContext
from crobot_gym.references import as_reference_spec
from crobot_gym.perturbations import EpisodePerturbations
from crobot_gym.scenarios import Scenario, resolve_members


BACKENDS = ("analytic", "mujoco")


def make_backend(name: str, plant: ConstrainedModel, control_period: float, *, n_substeps: int = 2,
                 surface_model: str = "bilateral", mujoco_params=None, torque_limit: float = 150.0):  # fmt: skip
    """The simulation backend ``name`` for ``plant``: ``"analytic"`` or ``"mujoco"``."""
    if name == "analytic":
        if surface_model != "bilateral":
            raise ValueError(
                f"surface_model={surface_model!r} needs backend='mujoco': the analytic backend is "
                "the exact bilateral constraint."
            )
        return AnalyticBackend(plant, control_period, n_substeps)
    if name == "mujoco":
        from crobot_gym.envs.mujoco_backend import MujocoBackend

        return MujocoBackend(plant, control_period, surface_model, mujoco_params, torque_limit)
    raise ValueError(f"Unknown backend {name!r}; known backends: {', '.join(BACKENDS)}.")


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
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"RewardWeights.{k} must be a finite number >= 0, got {v!r}.")


class ConstrainedArmEnv(gym.Env, EzPickle):
    """A planar two-link arm whose end-effector is held on a circle (Su & Stepanenko, Sec. 4).

    The end-effector must follow a desired joint trajectory ``q1d(t)`` along the circle while
    pressing on it with the desired multiplier ``lambda_d(t)``. The constraint is exact (the
    analytic backend integrates the reduced-order model (6) on the manifold); the contact force
    is the multiplier ``lambda`` [N/m] of ``psi(q) = |p|^2 - r^2``, i.e. a normal force of
    ``2 r lambda`` newtons pushing the end-effector out of the circle when ``lambda > 0``.
    Gravity acts along +y of the model frame, as in the paper.

    ## Action Space
    ``Box(-torque_limit, torque_limit, (2,), float32)``: the joint torques ``(u1, u2)`` [N m],
    held over one control period. Actions outside the box are clipped to it (the actuators
    saturate; ``info["saturated"]`` says so). A non-finite action raises ``ValueError``.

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
    ``reward = reward_tracking + reward_force + reward_torque`` with
    ``reward_tracking = -dt w_tracking e_m^2`` (``e_m`` in degrees),
    ``reward_force = -dt w_force (lambda - lambda_d)^2`` and ``reward_torque = -dt w_torque |u|^2``
    (``u`` the applied torque), all evaluated at the end of the step; the return is the negative
    time integral of the weighted cost. Each term is in ``info``.

    ## Starting State
    ``q1 = q1d(0)`` (or the scenario's ``initial_q1``), ``q1' = 0``, ``q2 = sigma(q1)``; for the
    paper scenario ``q = (-90, 80) deg``. Random references are drawn from ``np_random``.

    ## Episode End
    Truncation when the reference ends (``duration`` seconds, the env is the only owner of the
    time limit). Termination, with ``info["termination"]`` saying why, when the tracking error
    exceeds ``max_tracking_error`` (``"tracking_error"``), a joint speed exceeds
    ``max_joint_speed`` (``"joint_speed"``), or the state stops being finite
    (``"non_finite"``: the last finite observation is returned), or, with
    ``terminate_on_contact_loss=True`` on the ``contact`` surface, when the end-effector lifts
    off the drum (``"contact_lost"``). Otherwise ``info["termination"]`` is ``None``; by
    default a lift-off does not end the episode: the force sensor reads ``lambda = 0``,
    ``info["in_contact"]`` is ``False`` and the arm moves freely until it touches again.

    ## Info
    ``t`` [s], ``tracking_error`` [rad], ``tracking_error_deg``, ``force_error`` [N/m],
    ``lambda``, ``lambda_d`` [N/m], ``normal_force``, ``normal_force_d`` [N],
    ``torque`` (applied, after clipping) [N m], ``saturated``, ``constraint_residual`` [m^2],
    ``penetration`` [m] (depth of the end-effector inside the circle; 0 on the analytic
    backend), ``in_contact`` (always ``True`` for a bilateral constraint),
    ``reward_tracking``, ``reward_force``, ``reward_torque``, ``termination``.

    ## Arguments
    ``gym.make("ConstrainedArm-v0", scenario="paper", params=None, nominal_params=None,
    surface=None, reference=None, duration=None, control_period=None, torque_limit=None,
    reward_weights=None, n_substeps=2, backend="analytic", surface_model="bilateral",
    mujoco_params=None, max_tracking_error=math.radians(45), max_joint_speed=50,
    terminate_on_contact_loss=False, render_mode=None)``. ``scenario`` (a registered name or a
    :class:`~crobot_gym.scenarios.Scenario`) gives every default; the other keywords override
    its parts: ``params`` the plant's :class:`ArmParams`, ``nominal_params`` those given to
    controllers, ``surface`` a :class:`Circle`, ``reference`` a reference spec, a callable
    ``t -> (q1d, q1d', q1d'', lambda_d)`` or ``"paper"``/``"random"``, ``duration`` [s],
    ``control_period`` [s], ``torque_limit`` [N m], ``reward_weights`` a
    :class:`RewardWeights`; ``n_substeps`` RK4 steps per control period (analytic backend).
    ``backend="analytic"`` integrates the exact constrained model; ``backend="mujoco"`` simulates
    the same arm in MuJoCo (``pip install "crobot-gym[mujoco]"``) with
    ``surface_model="bilateral"`` (a MuJoCo equality holding the circle) or ``"contact"`` (the
    end-effector pressing on a rigid drum through MuJoCo's soft contact, which it can leave);
    ``mujoco_params`` a :class:`~crobot_gym.envs.mujoco_backend.MujocoParams` (time step,
    stiffness, damping, friction...).
    Render modes: ``"rgb_array"`` and ``"human"``: a 2-D drawing of the arm, circle and force,
    or MuJoCo's renderer on the MuJoCo backend where an OpenGL context exists (set
    ``MUJOCO_GL=egl`` or ``osmesa``; without one, a warning and the 2-D drawing).

    ## Version History
    * v0: initial version (analytic and MuJoCo backends).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        *,
        params: ArmParams | None = None,
        nominal_params: ArmParams | None = None,
        surface: Circle | None = None,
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
        render_mode: str | None = None,
    ):
        EzPickle.__init__(
            self, scenario, params=params, nominal_params=nominal_params, surface=surface,
            reference=reference, duration=duration, control_period=control_period,
            torque_limit=torque_limit, reward_weights=reward_weights, n_substeps=n_substeps,
            backend=backend, surface_model=surface_model, mujoco_params=mujoco_params,
            max_tracking_error=max_tracking_error, max_joint_speed=max_joint_speed,
            terminate_on_contact_loss=terminate_on_contact_loss, render_mode=render_mode,
        )  # fmt: skip
        members = resolve_members(scenario)
        overrides = {
            "plant": params, "nominal": nominal_params, "surface": surface,
            "reference": None if reference is None else as_reference_spec(reference),
            "duration": duration, "control_period": control_period, "torque_limit": torque_limit,
        }  # fmt: skip
        overrides = {k: v for k, v in overrides.items() if v is not None}
        members = [m.replace(**overrides) for m in members]
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}.")
        for key, v in (("max_tracking_error", max_tracking_error), ("max_joint_speed", max_joint_speed)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a positive finite number, got {v!r}.")
        first = members[0]
        for m in members[1:]:
            for key in ("nominal", "nominal_surface", "surface", "control_period", "torque_limit", "duration"):
                if getattr(m, key) != getattr(first, key):
                    raise ValueError(
                        f"Scenarios of one family must share {key} (what controllers are told and the "
                        f"timing); {m.name!r} differs from {first.name!r}."
                    )
        self.members = members
        self.scenario = first
        self.reward_weights = reward_weights or RewardWeights()
        self.max_tracking_error = float(max_tracking_error)
        self.max_joint_speed = float(max_joint_speed)
        self.terminate_on_contact_loss = bool(terminate_on_contact_loss)
        self.render_mode = render_mode
        self.backend_name = backend

        def world(sc: Scenario):
            plant = ConstrainedModel(sc.true_plant(), sc.true_surface())
            mj = mujoco_params
            if backend == "mujoco":
                for pert in sc.perturbations:
                    mj = pert.mujoco(mj)
            return plant, make_backend(backend, plant, sc.control_period, n_substeps=n_substeps,
                                       surface_model=surface_model, mujoco_params=mj,
                                       torque_limit=sc.torque_limit)  # fmt: skip

        self._worlds = [world(m) for m in members]
        self.plant, self.backend = self._worlds[0]
        self.dt = first.control_period
        self.n_steps = int(round(first.duration / self.dt))
        self.control_context = ControlContext(
            nominal=ConstrainedModel(first.nominal, first.nominal_surface or first.surface),
            control_period=self.dt,
            torque_limit=first.torque_limit,
        )
        tl = float(first.torque_limit)
        self.action_space = spaces.Box(-tl, tl, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBS_NAMES),), dtype=np.float64)

        self._ref = None
        self._k = 0
        self._meas = np.zeros(5)
        self._lam_true = 0.0
        self._obs = np.zeros(len(OBS_NAMES))
        self._pert = EpisodePerturbations()
        self._torque_fn = None
        self._renderer = None
        self._mujoco_render_failed = False
        self._last_info: dict = {}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        i = int(self.np_random.integers(len(self.members))) if len(self.members) > 1 else 0
        sc = self.scenario = self.members[i]
        self.plant, self.backend = self._worlds[i]
        rng, episode_seed = sc.episode_rng(seed, self.np_random)
        self._ref = sc.reference.sample(rng, sc.duration)
        self._pert = EpisodePerturbations.start(sc.perturbations, rng, self.dt, sc.duration)
        self._torque_fn = self._pert.torque_fn()
        q1 = sc.initial_q1 if sc.initial_q1 is not None else self._ref(0.0)[0]
        self.backend.reset(q1, sc.initial_qd1)
        self._k = 0
        self._lam_true = 0.0  # "the initial constraint force is assumed as f2 = 0"
        self._meas = self._pert.sense(0, self._true_measurement())
        self._obs = self._observe(0.0)
        self._last_info = {"t": 0.0, "termination": None}
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), {"t": 0.0, "scenario": sc.name, "episode_seed": episode_seed}

    def step(self, action):
        if self._ref is None:
            raise RuntimeError("Call reset() before step().")
        u = np.asarray(action, dtype=np.float64).reshape(-1)
        if u.shape != (2,):
            raise ValueError(f"action must be two joint torques [N m], got shape {np.shape(action)}.")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"action must be finite joint torques [N m], got {u.tolist()}.")
        tl = self.scenario.torque_limit
        command = np.clip(u, -tl, tl)
        saturated = bool(np.any(command != u))
        applied = np.asarray(self._pert.actuate(self._k, command), dtype=np.float64)
        u1, u2 = float(applied[0]), float(applied[1])

        prev, prev_lam = self.backend.get_state(), self._lam_true
        with np.errstate(all="ignore"):
            lam = self.backend.step(u1, u2, self._torque_fn)
        self._k += 1
        t = self._k * self.dt
        termination = None
        if not (math.isfinite(lam) and all(map(math.isfinite, (*self.backend.q, *self.backend.qd)))):
            termination = "non_finite"
            self.backend.set_state(prev)
            lam = prev_lam
        self._lam_true = lam
        true = self._true_measurement()
        self._meas = self._pert.sense(self._k, true)
        obs = self._observe(t)
        q1, q2, qd1, qd2 = true[0], true[1], true[2], true[3]
        q1d, lam_d = obs[5], obs[8]
        e_m = q1 - q1d
        e_lam = lam - lam_d
        w = self.reward_weights
        r_track = -self.dt * w.tracking * math.degrees(e_m) ** 2
        r_force = -self.dt * w.force * e_lam**2
        r_torque = -self.dt * w.torque * (u1 * u1 + u2 * u2)
        if termination is None:
            if abs(e_m) > self.max_tracking_error:
                termination = "tracking_error"
            elif max(abs(qd1), abs(qd2)) > self.max_joint_speed:
                termination = "joint_speed"
        extra = self.backend.extra_info()
        if termination is None and self.terminate_on_contact_loss and not extra["in_contact"]:
            termination = "contact_lost"
        truncated = termination is None and self._k >= self.n_steps
        scale = float(self.plant.normal_force(q1, q2, 1.0))
        info = {
            "t": t,
            "tracking_error": e_m,
            "tracking_error_deg": math.degrees(e_m),
            "force_error": e_lam,
            "lambda": lam,
            "lambda_d": float(lam_d),
            "normal_force": scale * lam,
            "normal_force_d": scale * float(lam_d),
            "torque": applied,
            "torque_command": command,
            "saturated": saturated,
            "constraint_residual": float(self.plant.psi(q1, q2)),
            **extra,
            "reward_tracking": r_track,
            "reward_force": r_force,
            "reward_torque": r_torque,
            "termination": termination,
        }
        self._obs = obs
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs.copy(), r_track + r_force + r_torque, termination is not None, truncated, info

    def _true_measurement(self) -> np.ndarray:
        q1, q2 = self.backend.q
        qd1, qd2 = self.backend.qd
        return np.array([q1, q2, qd1, qd2, self._lam_true])

    def _observe(self, t: float) -> np.ndarray:
        """The measured signals (after the sensor perturbations) and the references at ``t``."""
        q1d, qd1d, qdd1d, lam_d = self._ref(t)
        m = self._meas
        return np.array([m[0], m[1], m[2], m[3], m[4], q1d, qd1d, qdd1d, lam_d], dtype=np.float64)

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
