"""Perturbations: small composable pieces that make the plant differ from what controllers know.

Each perturbation is a frozen dataclass (its parameters, with units) and acts through one or
more of four hooks, all no-ops by default:

- ``plant(params)`` / ``surface(circle)`` / ``mujoco(mj)``: change the *plant* at construction
  (never the nominal model the controllers are given);
- ``runtime(n, dt, duration, joints=2)`` returns the per-episode state of ``n`` arms of
  ``joints`` joints (``None`` for a perturbation that only changes the plant).
  ``runtime.reset(i, rng)`` starts arm ``i``'s episode (its random draws come from ``rng``, a
  generator derived from the episode seed); then
  - ``actuate(idx, k, u)`` maps the commanded torque to the applied one (once per control period),
  - ``torque(idx, t, q, qd)`` adds a torque on the plant, evaluated inside the integrator (every
    RK4 stage on the analytic backend, every physics step on MuJoCo): ``q`` and ``qd`` are
    sequences of one value per joint, the result a tuple of one torque per joint,
  - ``sense(idx, k, m)`` maps the true measurement ``m = [q, q', lambda]`` (``[q1, q2, q1', q2',
    lambda]`` on the two-link arm) to what the sensors report.

``idx`` is one arm's index (an ``int``: values are scalars, ``u`` is ``(joints,)``, ``m`` is
``(2 joints + 1,)``) or an index array (values batched along the first axis): the single env and
the batched env run the same code. ``k`` is the arm's step count (0 at reset), ``t`` its time.

**Per-joint values on longer arms.** Values given per joint (friction, disturbance torques,
rotor inertias, mass and length scales) are written for the paper's two joints; on an arm with
more joints the last value holds for every further joint (``(5.0, 1.0)`` is ``(5.0, 1.0, 1.0)``
on three links), and a single number holds for all of them. On a
:class:`~crobot_gym.model.planar.PlanarArmParams` arm, :class:`MassMismatch`'s ``m2_scale`` (and
:class:`LengthMismatch`'s ``l2_scale``) scales every link after the first, and the
:class:`Payload` adds to the last tip's mass, the end-effector's.

The env composes them in the order given. Metrics and rewards use the true signals.

The package is split by layer: :mod:`~crobot_gym.perturbations.specs` (the dataclasses),
:mod:`~crobot_gym.perturbations.runtime` (their per-episode state) and
:mod:`~crobot_gym.perturbations.batching` (a batch of arms from several members at once) and
:mod:`~crobot_gym.perturbations.compiled` (the built-in plant torques in one compiled period).
"""

from crobot_gym.perturbations import specs
from crobot_gym.perturbations.batching import stacked_torque_fn
from crobot_gym.perturbations.runtime import EpisodePerturbations, NormalStream, Runtime
from crobot_gym.perturbations.specs import *  # noqa: F403 - every spec, as specs.__all__ lists them

__all__ = [*specs.__all__, "EpisodePerturbations", "NormalStream", "Runtime", "compile_kernels", "stacked_torque_fn"]


def compile_kernels() -> None:
    """Compile the plant torques' kernels (or load them from numba's disk cache) for the one set of
    argument types each is called with, as :func:`crobot_gym.model.compile_kernels` does for the
    model's: a period of two arms under every built-in kind of plant torque
    (:func:`~crobot_gym.perturbations.compiled.torque_period`, the stacked forms' loops), the
    noise's filter and the sensors' (a member's chain in one call) and the actuator lag's loops on
    a batch."""
    import numpy as np

    from crobot_gym.model import ArmParams, ConstrainedModel, Wall

    kinds = [specs.JointFriction(), specs.StepDisturbance(), specs.ImpulseDisturbance(), specs.NoiseDisturbance()]
    perts = EpisodePerturbations(kinds, 2)
    for i in range(2):
        perts.reset(i, np.random.default_rng(i))
    arms, x = np.arange(2), np.full(2, 0.9)
    fn = stacked_torque_fn([(perts, arms, arms)], 2)
    model = ConstrainedModel(ArmParams(), Wall())
    _, terms = fn.period(model, x, x, x, x, 0.002, 2, x, None)
    fn.period(model, x, x, x, x, 0.002, 2, x, terms)
    fn(x, (x, x), (x, x))  # the stacked forms' own loops, as the Python integration calls them
    from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel

    three = EpisodePerturbations(kinds, 2, joints=3)
    for i in range(2):
        three.reset(i, np.random.default_rng(i))
    q1 = np.array([[0.96, -0.52], [1.0, -0.4]])
    planar = PlanarConstrainedModel(PlanarArmParams.three_link(), Wall.table(1.5))
    stacked_torque_fn([(three, arms, arms)], 2).planar_period(planar, q1, q1, np.zeros((2, 3)), 0.002, 2, x)
    sensors = EpisodePerturbations([specs.ForceSensor(noise_std=0.1), specs.EncoderNoise(), specs.Delay()], 2)
    for i in range(2):
        sensors.reset(i, np.random.default_rng(i))
    sensors.sense(arms, np.zeros(2, dtype=np.int64), np.zeros((2, 5)))  # the chain (one sensor's own is one too)
    lag = EpisodePerturbations([specs.ActuatorLag()], 2)
    lag.actuate(arms, np.zeros(2, dtype=np.int64), np.zeros((2, 2)))

