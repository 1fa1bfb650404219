"""MuJoCo backend: the same arm in a physics engine, held by an equality or pressed on a drum.

The MJCF model is generated from the same :class:`ArmParams` and :class:`Circle` as the analytic
backend (:func:`build_mjcf`), so a parameter change reaches both. Two surface models:

- ``"bilateral"``: the paper's holonomic constraint, as a MuJoCo tendon equality that holds the
  length of a spatial tendon from the circle's centre to the end-effector at ``r``
  (``|p - c| = r`` is ``psi(q) = 0``). MuJoCo's constraints are soft; ``solref``/``solimp``
  default to the stiffest the time step allows, so trajectories match the analytic backend.
- ``"contact"``: the end-effector, a small sphere, presses on a rigid drum (a cylinder along z)
  centred on the circle's centre, through MuJoCo's soft contact. The drum's radius is
  ``r - ee_radius``, so the end-effector's centre is on the circle at zero penetration, on the
  outside, where a positive lambda (a push out of the circle) holds it. Frictionless by default.
  The arm can lift off: ``in_contact`` is then ``False`` and the sensor reads lambda = 0.

lambda is read from the solver: the generalised constraint force ``qfrc_constraint`` equals
``J^T lambda`` for the paper's ``J``, so ``lambda = J qfrc / (J J^T)`` [N/m], with the same sign
and unit as the analytic backend (the normal force in newtons is ``lambda |grad phi| = 2 r lambda``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from crobot_gym.model.constrained import ConstrainedModel
from crobot_gym.model.params import check_start
from crobot_gym.model.surfaces import Circle, Wall

SURFACE_MODELS = ("bilateral", "contact")


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'The MuJoCo backend needs the mujoco package: pip install -e ".[mujoco]" in the crobot-gym folder '
            '(the analytic backend, backend="analytic", works without it).'
        ) from exc
    if mujoco.get_mju_user_warning() is None:
        # MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory;
        # route its warnings to Gymnasium's logger instead (the env also ends the episode on them).
        mujoco.set_mju_user_warning(lambda msg: gym.logger.warn(f"MuJoCo: {msg}"))
    return mujoco


#: Most MuJoCo steps per control period (the default is 8; 1e-9 s steps made a period 2e6 of them).
MAX_MUJOCO_SUBSTEPS = 1000
#: MuJoCo's data warnings that end an episode (the simulation is no longer the arm's).
_FATAL_WARNINGS = ("mjWARN_BADCTRL", "mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL")


@dataclass(frozen=True)
class MujocoParams:
    """Engine settings of the MuJoCo backend.

    Attributes:
        timestep: physics step [s]; the control period must be a whole number of them.
        integrator: MuJoCo integrator (``"RK4"``, ``"implicitfast"``, ``"Euler"``).
        equality_solref: ``(timeconst [s], dampratio)`` of the bilateral constraint; MuJoCo
            keeps ``timeconst >= 2 timestep``, the default is that bound for 0.25 ms.
        equality_solimp: impedance of the bilateral constraint (close to 1: nearly hard).
        contact_stiffness: drum contact stiffness ``k`` of MuJoCo's direct ``solref = (-k, -b)``:
            the contact's reference acceleration is ``-b v - k depth``, so ``k`` is in 1/s^2
            (per unit effective mass; times the end-effector's effective radial mass, about
            1 kg here, it is N/m). Default 2e5: about 0.1 mm of penetration at lambda = 10.
        contact_damping: ``b`` of the same law [1/s].
        contact_solimp: impedance of the contact.
        friction: sliding friction coefficient; 0 is frictionless (``condim=1``).
        ee_radius: radius of the end-effector sphere [m].
        slider_mass: mass [kg] of the slider that holds the end-effector on a wall (bilateral
            wall only): it moves with the end-effector along the wall, so its inertia is an
            error of the model (1e-3 kg against the arm's 0.5 kg masses: lighter ones make the
            constraint ill-conditioned, 1e-5 kg moves lambda by 5 N at the first step).
    """

    timestep: float = 0.00025
    integrator: str = "RK4"
    equality_solref: tuple[float, float] = (0.0005, 1.0)
    equality_solimp: tuple[float, float, float] = (0.9999, 0.9999, 0.001)
    contact_stiffness: float = 2.0e5
    contact_damping: float = 2.0e3
    contact_solimp: tuple[float, float, float] = (0.99, 0.99, 0.001)
    friction: float = 0.0
    ee_radius: float = 0.02
    slider_mass: float = 1e-3

    def __post_init__(self) -> None:
        from crobot_gym.model.params import is_real, quote

        def number(name, value, low, low_ok, high=math.inf):
            ok = is_real(value) and math.isfinite(value) and (value >= low if low_ok else value > low) and value <= high
            if not ok:
                bound = f"{'>=' if low_ok else '>'} {low:g}" + ("" if high == math.inf else f" and <= {high:g}")
                raise ValueError(f"MujocoParams.{name} must be a finite number {bound}, got {quote(value)}.")

        number("timestep", self.timestep, 0.0, False)
        if self.integrator not in ("RK4", "implicitfast", "implicit", "Euler"):
            raise ValueError(f"MujocoParams.integrator must be RK4, implicitfast, implicit or Euler, got {quote(self.integrator)}.")
        for name, length in (("equality_solref", 2), ("equality_solimp", 3), ("contact_solimp", 3)):
            value = getattr(self, name)
            if not isinstance(value, tuple | list) or len(value) != length:
                raise ValueError(f"MujocoParams.{name} must be {length} numbers, got {quote(value)}.")
            for i, v in enumerate(value):
                if name == "equality_solref":
                    number(f"{name}[{i}]", v, 0.0, False)
                else:  # MuJoCo's impedance: dmin, dmax in (0, 1), width > 0
                    number(f"{name}[{i}]", v, 0.0, False, 1.0 if i < 2 else math.inf)
        number("contact_stiffness", self.contact_stiffness, 0.0, False)
        number("contact_damping", self.contact_damping, 0.0, True)
        number("friction", self.friction, 0.0, True)
        number("ee_radius", self.ee_radius, 0.0, False)
        number("slider_mass", self.slider_mass, 0.0, False)


#: The MJCF defaults and the start of the world body, shared by the two-link and the n-link models.
_DEFAULTS = """  <default>
    <joint type="hinge" axis="0 0 1" damping="0" limited="false"/>
    <geom contype="0" conaffinity="0"/>
    <default class="link"><geom type="capsule" size="0.035" mass="0" rgba="0.2 0.35 0.8 1"/></default>
  </default>
  <worldbody>
    <light pos="0 0 -4" dir="0 0 1"/>
"""


def _circle_tendon_mjcf(s: Circle, reach: float, mj: MujocoParams) -> str:
    """The circle's bilateral constraint: a tendon equality holding ``|p - c|`` at ``r``
    (``reach``: the arm's length, where the end-effector is at qpos0 = 0)."""
    cx, cy = s.centre
    length0 = math.hypot(reach - cx, -cy)  # spatial tendon length at qpos0 = (0, ..., 0)
    return f"""
  <tendon>
    <!-- |p - c|: the paper's psi(q) = |p - c|^2 - r^2 = 0 holds it at r -->
    <spatial name="radius"><site site="centre"/><site site="ee"/></spatial>
  </tendon>
  <equality>
    <!-- polycoef[0] is relative to the tendon length at qpos0 ({length0:.6g} m) -->
    <tendon name="circle" tendon1="radius" polycoef="{s.radius - length0:.12g} 0 0 0 0"
            solref="{mj.equality_solref[0]:g} {mj.equality_solref[1]:g}"
            solimp="{' '.join(f'{v:g}' for v in mj.equality_solimp)}"/>
  </equality>"""


def _drum_mjcf(s: Circle, mj: MujocoParams) -> str:
    condim = 1 if mj.friction == 0 else 3
    return f"""
    <!-- the rigid drum: radius r - ee_radius so the end-effector's centre touches at |p - c| = r -->
    <geom name="drum" type="cylinder" pos="{s.centre[0]:g} {s.centre[1]:g} 0" size="{s.radius - mj.ee_radius:.12g} 0.05"
          contype="1" conaffinity="1"
          condim="{condim}" friction="{mj.friction:g} 0 0" rgba="0.6 0.6 0.6 0.35"
          solref="{-mj.contact_stiffness:g} {-mj.contact_damping:g}"
          solimp="{' '.join(f'{v:g}' for v in mj.contact_solimp)}"/>"""


def _ee_geom(mj: MujocoParams) -> str:
    condim = 1 if mj.friction == 0 else 3
    return f"""
          <geom name="ee" type="sphere" size="{mj.ee_radius:g}" mass="0" contype="1" conaffinity="1"
                condim="{condim}" friction="{mj.friction:g} 0 0" rgba="0.9 0.3 0.2 1"/>"""


def _wall_mjcf(w: Wall, surface_model: str, mj: MujocoParams, tiny: float) -> tuple[str, str, str, str]:
    """``(equality, world geom, end-effector geom, slider body)`` of a wall ``n . p = offset``.

    Bilateral: a slider body on a slide joint along the wall's tangent, of mass
    ``mj.slider_mass``, whose site the end-effector's site is connected to (a ``connect``
    equality between the two sites: they coincide, whatever the configuration at qpos0).
    Contact: a box of material on the far side of the line, its face ``ee_radius`` short of it."""
    (nx, ny), (px, py) = w.normal, w.focus
    tx, ty = -ny, nx
    if surface_model == "bilateral":
        slider = f"""
    <!-- the wall's bilateral constraint: a light slider on the line n . p = {w.offset:g}, the end-effector's site held on its site -->
    <body name="slider" pos="{px:.12g} {py:.12g} 0">
      <joint name="slide" type="slide" axis="{tx:.12g} {ty:.12g} 0"/>
      <inertial pos="0 0 0" mass="{mj.slider_mass:g}" diaginertia="{tiny:g} {tiny:g} {tiny:g}"/>
      <site name="wall" size="0.01"/>
    </body>"""
        equality = f"""
  <equality>
    <connect name="wall" site1="ee" site2="wall"
             solref="{mj.equality_solref[0]:g} {mj.equality_solref[1]:g}"
             solimp="{' '.join(f'{v:g}' for v in mj.equality_solimp)}"/>
  </equality>"""
        return equality, "", "", slider
    condim = 1 if mj.friction == 0 else 3
    h = 0.05  # half thickness of the table top
    c = w.offset - mj.ee_radius - h  # the box's centre along n: its face at offset - ee_radius
    drum = f"""
    <!-- the table: a box on the material side of n . p = {w.offset:g}, its face ee_radius short of the line -->
    <geom name="drum" type="box" pos="{nx * c:.12g} {ny * c:.12g} 0" size="3 {h:g} 0.05"
          xyaxes="{tx:.12g} {ty:.12g} 0 {nx:.12g} {ny:.12g} 0" contype="1" conaffinity="1"
          condim="{condim}" friction="{mj.friction:g} 0 0" rgba="0.6 0.6 0.6 0.35"
          solref="{-mj.contact_stiffness:g} {-mj.contact_damping:g}"
          solimp="{' '.join(f'{v:g}' for v in mj.contact_solimp)}"/>"""
    return "", drum, _ee_geom(mj), ""


def build_mjcf(model: ConstrainedModel, surface_model: str, mj: MujocoParams, torque_limit: float) -> str:
    """The MJCF text of the arm and surface, every number from the parameter dataclasses.
    Circles (a tendon equality, or a drum) and walls (a slider, or a box); other surfaces raise."""
    if surface_model not in SURFACE_MODELS:
        raise ValueError(f"surface_model must be one of {SURFACE_MODELS}, got {surface_model!r}.")
    p, s = model.params, model.surface
    if not isinstance(s, (Circle, Wall)):
        raise ValueError(f"The MuJoCo backend models circles and walls; {s!r} runs on the analytic backend only.")
    j1, j2 = p.rotor_inertia
    tiny = 1e-9  # point masses (the paper's model): negligible rotational inertia about the mass
    cx, cy = s.focus
    slider = ""
    if isinstance(s, Wall):
        surface, drum, ee_geom, slider = _wall_mjcf(s, surface_model, mj, tiny)
    elif surface_model == "bilateral":
        surface = _circle_tendon_mjcf(s, p.l1 + p.l2, mj)
        drum = ""
        ee_geom = ""
    else:
        surface = ""
        drum = _drum_mjcf(s, mj)
        ee_geom = _ee_geom(mj)
    return f"""<mujoco model="constrained_two_link_arm">
  <!-- Generated by crobot_gym.envs.mujoco_backend.build_mjcf from ArmParams / Circle:
       Su & Stepanenko, Sec. 4 (l1 = {p.l1:g} m, l2 = {p.l2:g} m, m1 = {p.m1:g} kg, m2 = {p.m2:g} kg). -->
  <compiler angle="radian"/>
  <!-- gravity along +y of the model frame, as the paper's G(q) is printed; g = {p.g:g} m/s^2 -->
  <option timestep="{mj.timestep:g}" gravity="0 {p.g:g} 0" integrator="{mj.integrator}"/>
{_DEFAULTS}    <site name="centre" pos="{cx:g} {cy:g} 0" size="0.01"/>{drum}
    <body name="link1">
      <!-- rotor inertia J1 on the diagonal of D: MuJoCo's armature -->
      <joint name="joint1" armature="{j1:g}"/>
      <!-- point mass m1 at the tip of link 1 (the elbow) -->
      <inertial pos="{p.l1:g} 0 0" mass="{p.m1:g}" diaginertia="{tiny:g} {tiny:g} {tiny:g}"/>
      <geom name="link1" class="link" fromto="0 0 0 {p.l1:g} 0 0"/>
      <body name="link2" pos="{p.l1:g} 0 0">
        <joint name="joint2" armature="{j2:g}"/>
        <!-- point mass m2 at the tip of link 2 (the end-effector) -->
        <inertial pos="{p.l2:g} 0 0" mass="{p.m2:g}" diaginertia="{tiny:g} {tiny:g} {tiny:g}"/>
        <geom name="link2" class="link" fromto="0 0 0 {p.l2:g} 0 0"/>
        <body name="end_effector" pos="{p.l2:g} 0 0">
          <site name="ee" size="0.01"/>{ee_geom}
        </body>
      </body>
    </body>{slider}
  </worldbody>{surface}
  <actuator>
    <motor name="joint1" joint="joint1" gear="1" ctrllimited="true" ctrlrange="{-torque_limit:g} {torque_limit:g}"/>
    <motor name="joint2" joint="joint2" gear="1" ctrllimited="true" ctrlrange="{-torque_limit:g} {torque_limit:g}"/>
  </actuator>
</mujoco>
"""


def build_planar_mjcf(model, surface_model: str, mj: MujocoParams, torque_limit: float) -> str:
    """The MJCF text of an ``n``-link arm (:class:`~crobot_gym.model.planar.PlanarConstrainedModel`)
    on a circle or a wall, generated like :func:`build_mjcf`: nested link bodies with a point
    mass at each tip, a hinge and a motor per joint, and the same surface models (a tendon
    equality or a drum for a circle, a slider with a ``connect`` equality or a box for a wall)."""
    if surface_model not in SURFACE_MODELS:
        raise ValueError(f"surface_model must be one of {SURFACE_MODELS}, got {surface_model!r}.")
    p, s = model.params, model.surface
    if not isinstance(s, (Circle, Wall)):
        raise ValueError(f"The MuJoCo backend models circles and walls; {s!r} runs on the analytic backend only.")
    tiny = 1e-9
    cx, cy = s.focus
    slider = surface = drum = ee_geom = ""
    if isinstance(s, Wall):
        surface, drum, ee_geom, slider = _wall_mjcf(s, surface_model, mj, tiny)
    elif surface_model == "bilateral":
        surface = _circle_tendon_mjcf(s, sum(p.lengths), mj)
    else:
        drum = _drum_mjcf(s, mj)
        ee_geom = _ee_geom(mj)
    n = p.n
    chain, indent = "", "    "
    for i in range(n):
        pos = "" if i == 0 else f' pos="{p.lengths[i - 1]:g} 0 0"'
        chain += f"""
{indent}<body name="link{i + 1}"{pos}>
{indent}  <joint name="joint{i + 1}" armature="{p.rotor_inertia[i]:g}"/>
{indent}  <inertial pos="{p.lengths[i]:g} 0 0" mass="{p.masses[i]:g}" diaginertia="{tiny:g} {tiny:g} {tiny:g}"/>
{indent}  <geom name="link{i + 1}" class="link" fromto="0 0 0 {p.lengths[i]:g} 0 0"/>"""
        indent += "  "
    chain += f"""
{indent}<body name="end_effector" pos="{p.lengths[-1]:g} 0 0">
{indent}  <site name="ee" size="0.01"/>{ee_geom}
{indent}</body>"""
    for i in range(n - 1, -1, -1):
        indent = indent[:-2]
        chain += f"\n{indent}</body>"
    motors = "".join(f"""
    <motor name="joint{i + 1}" joint="joint{i + 1}" gear="1" ctrllimited="true" ctrlrange="{-torque_limit:g} {torque_limit:g}"/>"""
                     for i in range(n))  # fmt: skip
    return f"""<mujoco model="constrained_{n}_link_arm">
  <!-- Generated by crobot_gym.envs.mujoco_backend.build_planar_mjcf from PlanarArmParams / {type(s).__name__}:
       lengths {', '.join(f'{v:g}' for v in p.lengths)} m, masses {', '.join(f'{v:g}' for v in p.masses)} kg. -->
  <compiler angle="radian"/>
  <option timestep="{mj.timestep:g}" gravity="0 {p.g:g} 0" integrator="{mj.integrator}"/>
{_DEFAULTS}    <site name="centre" pos="{cx:g} {cy:g} 0" size="0.01"/>{drum}{chain}{slider}
  </worldbody>{surface}
  <actuator>{motors}
  </actuator>
</mujoco>
"""


class MujocoBackend:
    """Steps a MuJoCo model of the arm over control periods (the backend interface of the env).

    Args:
        model: the plant (its parameters and surface generate the MJCF).
        control_period: torque hold time [s], a whole number of ``mj.timestep``.
        surface_model: ``"bilateral"`` or ``"contact"``.
        mj: engine settings.
        torque_limit: actuator limit [N m].
    """

    name = "mujoco"

    def __init__(self, model: ConstrainedModel, control_period: float, surface_model: str = "bilateral",
                 mj: MujocoParams | None = None, torque_limit: float = 150.0):  # fmt: skip
        mujoco = _import_mujoco()
        self._mujoco = mujoco
        self.model = model
        self.surface_model = surface_model
        self.mj = mj or MujocoParams()
        n = control_period / self.mj.timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(
                f"control_period ({control_period} s) must be a whole number of MuJoCo time steps "
                f"({self.mj.timestep} s); change one of them."
            )
        if round(n) > MAX_MUJOCO_SUBSTEPS:
            raise ValueError(f"control_period ({control_period} s) is {round(n)} MuJoCo time steps of {self.mj.timestep} s; at "
                             f"most {MAX_MUJOCO_SUBSTEPS} are run per period: raise MujocoParams.timestep.")  # fmt: skip
        self.n_substeps = int(round(n))
        self._dt = float(control_period)
        self._k = 0
        self.xml = build_mjcf(model, surface_model, self.mj, torque_limit)
        self.mjmodel = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.mjmodel)
        self._ee_site = mujoco.mj_name2id(self.mjmodel, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._drum = mujoco.mj_name2id(self.mjmodel, mujoco.mjtObj.mjOBJ_GEOM, "drum")
        self._force6 = np.zeros(6)
        self.lam = 0.0
        self.in_contact = surface_model == "bilateral"

    # --------------------------------------------------------------- interface
    def reset(self, q1: float, qd1: float) -> None:
        q2 = float(check_start(q1, self.model.sigma))
        qd2 = self.model.dependent_state(q1, qd1)[1]
        mujoco = self._mujoco
        mujoco.mj_resetData(self.mjmodel, self.data)
        self.data.qpos[:2] = (q1, q2)
        self.data.qvel[:2] = (qd1, qd2)
        if self.mjmodel.nq > 2:  # the wall's slider, at the end-effector
            self._place_slider()
        mujoco.mj_forward(self.mjmodel, self.data)
        self.lam = 0.0
        self._k = 0
        self.warning = None

    def step(self, u1: float, u2: float, torque_fn=None) -> float:
        """One control period; ``torque_fn(t, (q1, q2), (qd1, qd2))`` is applied every physics step.

        ``self.warning`` names the MuJoCo warning raised in the period (bad control, bad
        acceleration and the state reset MuJoCo then makes, bad position or velocity), or is None."""
        d = self.data
        before = [d.warning[int(getattr(self._mujoco.mjtWarning, w))].number for w in _FATAL_WARNINGS]
        d.ctrl[:] = (u1, u2)
        h = self.mj.timestep
        for j in range(self.n_substeps):
            if torque_fn is not None:  # held over the physics step, taken at its start
                qp, qv = d.qpos, d.qvel
                d.qfrc_applied[:2] = torque_fn(self._k * self._dt + j * h, (qp[0], qp[1]), (qv[0], qv[1]))
            self._mujoco.mj_step(self.mjmodel, d)
        self._k += 1
        after = [d.warning[int(getattr(self._mujoco.mjtWarning, w))].number for w in _FATAL_WARNINGS]
        self.warning = next((w for w, a, b in zip(_FATAL_WARNINGS, after, before) if a > b), None)
        # mj_step leaves qfrc_constraint of the state it started from: recompute at the end.
        self._mujoco.mj_forward(self.mjmodel, d)
        self.lam = self._read_lambda()
        return self.lam

    def get_state(self):
        """Everything the next step depends on: positions, velocities, time, the step count and
        the constraint solver's warm start (without it a replay differs in the last bits)."""
        d = self.data
        return d.qpos.copy(), d.qvel.copy(), float(d.time), d.qacc_warmstart.copy(), self._k

    def set_state(self, state) -> None:
        qpos, qvel, t, warm, self._k = state
        self.data.qpos[:], self.data.qvel[:], self.data.time = qpos, qvel, t
        self._mujoco.mj_forward(self.mjmodel, self.data)
        self.data.qacc_warmstart[:] = warm

    def joint_state(self) -> tuple[float, float, float, float]:
        """``(q1, q2, q1', q2')`` [rad, rad/s]."""
        p, v = self.data.qpos, self.data.qvel
        return float(p[0]), float(p[1]), float(v[0]), float(v[1])

    @property
    def q(self) -> tuple[float, float]:
        return float(self.data.qpos[0]), float(self.data.qpos[1])

    @property
    def qd(self) -> tuple[float, float]:
        return float(self.data.qvel[0]), float(self.data.qvel[1])

    def extra_info(self) -> dict:
        """``penetration`` [m] (depth inside the circle, 0 when outside), ``in_contact``."""
        x, y = self.data.site_xpos[self._ee_site][:2]
        depth = -float(self.model.surface.distance(float(x), float(y)))
        return {"penetration": max(depth, 0.0), "in_contact": self.in_contact}

    def _place_slider(self) -> None:
        """Put the wall's slider where the end-effector is, moving with it (qpos[2], qvel[2])."""
        s, arm = self.model.surface, self.model.arm
        q1, q2, qd1, qd2 = (float(v) for v in (*self.data.qpos[:2], *self.data.qvel[:2]))
        (nx, ny), (px, py) = s.normal, s.focus
        x, y = arm.forward_kinematics(q1, q2)
        x1, x2, y1, y2 = arm.ee_jacobian(q1, q2)
        self.data.qpos[2] = -ny * (x - px) + nx * (y - py)
        self.data.qvel[2] = -ny * (x1 * qd1 + x2 * qd2) + nx * (y1 * qd1 + y2 * qd2)

    # ---------------------------------------------------------------- helpers
    def _read_lambda(self) -> float:
        d = self.data
        if self.surface_model == "contact":
            # The drum's normal force from MuJoCo's contact force in the contact frame (normal
            # first), whatever the cone: with friction (condim 3) a pyramid of several efc rows
            # carries it, and its first row alone can be 0 while the arm presses.
            normal = 0.0
            for i in range(d.ncon):
                c = d.contact[i]
                if self._drum in (c.geom1, c.geom2):
                    self._mujoco.mj_contactForce(self.mjmodel, d, i, self._force6)
                    normal += self._force6[0]
            self.in_contact = bool(normal > 0.0)
            if not self.in_contact:
                return 0.0
            # lambda grad(phi) is the force on the end-effector: lambda = F_n / |grad phi| (the
            # joint-space projection of qfrc_constraint would mix in the friction's torque).
            gx, gy = self.model.surface.grad(*self.model.arm.forward_kinematics(*self.q))
            return float(normal / math.hypot(gx, gy))
        q1, q2 = self.q
        J1, J2 = self.model.jacobian(q1, q2)
        f = d.qfrc_constraint
        return float((J1 * f[0] + J2 * f[1]) / (J1 * J1 + J2 * J2))

    def render(self, width: int = 400, height: int = 400) -> np.ndarray:
        """An RGB frame from MuJoCo's renderer (needs an OpenGL context: MUJOCO_GL=egl or osmesa)."""
        mujoco = self._mujoco
        if getattr(self, "_renderer", None) is None:
            self._renderer = mujoco.Renderer(self.mjmodel, height, width)
            cam = mujoco.MjvCamera()
            cam.lookat[:] = (*self.model.surface.focus, 0.0)
            cam.distance = 2.6 * (self.model.params.l1 + self.model.params.l2)
            cam.elevation, cam.azimuth = 90.0, 90.0  # from -z: +y (gravity) points down, as in the 2-D drawing
            self._camera = cam
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def __deepcopy__(self, memo):
        """A copy in the same state, with its own MjModel and MjData (the module is shared and
        the renderer, which holds a GL context, is not copied: the copy makes its own)."""
        import copy

        new = type(self).__new__(type(self))
        memo[id(self)] = new
        for k, v in self.__dict__.items():
            if k == "_mujoco":
                new._mujoco = v
            elif k in ("_renderer", "_camera"):
                setattr(new, k, None)
            else:
                setattr(new, k, copy.deepcopy(v, memo))
        return new

    def close(self) -> None:
        r = getattr(self, "_renderer", None)
        if r is not None:
            r.close()
            self._renderer = None


def main(argv: list[str] | None = None) -> None:
    """Print the MJCF of the paper's arm, to load in MuJoCo's viewer or inspect.

    ``python -m crobot_gym.envs.mujoco_backend --surface-model contact > arm.xml``, then
    ``python -m mujoco.viewer --mjcf arm.xml``.
    """
    import argparse

    from crobot_gym.episodes import get_scenario

    p = argparse.ArgumentParser(prog="python -m crobot_gym.envs.mujoco_backend", description=main.__doc__)
    p.add_argument("--scenario", default="paper", help="scenario whose plant parameters and surface to use")
    p.add_argument("--surface-model", default="bilateral", choices=SURFACE_MODELS)
    args = p.parse_args(argv)
    sc = get_scenario(args.scenario)
    print(build_mjcf(ConstrainedModel(sc.plant, sc.surface), args.surface_model, MujocoParams(), sc.torque_limit))


if __name__ == "__main__":  # pragma: no cover
    main()
