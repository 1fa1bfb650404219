"""The scenario suite: graded presets, single-factor scenarios and the train/test families.

Every scenario keeps the paper's arm and nominal model (what controllers are told); only the
plant, the actuators, the sensors and the reference change. The tables in ``docs/scenarios.md``
are generated from :data:`LEVELS` and :data:`SINGLE_FACTOR` by
``python -c "from crobot_gym.suite import markdown_tables; print(markdown_tables())"``.
"""

from __future__ import annotations

from crobot_gym.perturbations import (
    ActuatorLag,
    ContactProperties,
    Delay,
    EncoderNoise,
    ForceSensor,
    ImpulseDisturbance,
    JointFriction,
    MassMismatch,
    NoiseDisturbance,
    Payload,
    RadiusError,
    Saturation,
    StepDisturbance,
)  # fmt: skip
from crobot_gym.scenarios import TASK_RANDOM, Scenario, register_family, register_scenario

#: Graded presets, in the spirit of realworldrl-suite's difficulty levels.
LEVELS: dict[str, tuple] = {
    "nominal": (),
    "easy": (
        Payload(0.1),
        JointFriction(viscous=0.05, coulomb=0.1),
        NoiseDisturbance(std=(0.2, 0.0), bandwidth=5.0),
        ForceSensor(noise_std=0.2),
        EncoderNoise(angle_std=1e-4, velocity_std=1e-3),
    ),
    "medium": (
        Payload(0.25),
        MassMismatch(m1_scale=1.2),
        JointFriction(viscous=0.2, coulomb=0.5),
        StepDisturbance(torque=(2.0, 0.0), t_start=1.5),
        NoiseDisturbance(std=(0.5, 0.0), bandwidth=5.0),
        ActuatorLag(time_constant=0.005),
        ForceSensor(noise_std=0.5, bias=0.2, time_constant=0.005),
        EncoderNoise(angle_std=2e-4, velocity_std=2e-3),
        Delay(1),
    ),
    "hard": (
        Payload(0.5),
        MassMismatch(m1_scale=1.5),
        RadiusError(0.005),
        JointFriction(viscous=0.5, coulomb=1.0),
        StepDisturbance(torque=(5.0, 1.0), t_start=1.5),
        ImpulseDisturbance(torque=(10.0, 0.0), width=0.02, count=2),
        NoiseDisturbance(std=(1.0, 0.0), bandwidth=5.0),
        ActuatorLag(time_constant=0.01),
        Saturation(40.0),
        ForceSensor(noise_std=1.0, bias=0.5, time_constant=0.01),
        EncoderNoise(angle_std=5e-4, velocity_std=5e-3),
        Delay(2),
    ),
}

#: One factor at a time, at the ``hard`` level's strength (or a stated one).
SINGLE_FACTOR: dict[str, tuple] = {
    "payload": (Payload(0.5),),
    "friction": (JointFriction(viscous=0.5, coulomb=1.0),),
    "disturbance": (
        StepDisturbance(torque=(5.0, 0.0), t_start=1.5),
        ImpulseDisturbance(torque=(10.0, 0.0), width=0.02, count=2),
        NoiseDisturbance(std=(1.0, 0.0), bandwidth=5.0),
    ),
    "sensor_noise": (ForceSensor(noise_std=1.0, bias=0.5), EncoderNoise(angle_std=5e-4, velocity_std=5e-3)),
    "delay": (Delay(2),),
    # Below the 15.8 N m joint 2 needs to hold lambda_d = 10 (|J2| lambda_d): the force target is out of reach.
    "saturation": (Saturation(15.0),),
    "radius_error": (RadiusError(0.01),),
    # Only the MuJoCo contact surface has a stiffness: elsewhere this is the nominal plant.
    "soft_contact": (ContactProperties(stiffness=2e3, damping=50.0),),
}

#: Episode-seed ranges of the families: disjoint by construction.
TRAIN_SEEDS = (0, 1_000_000)
TEST_SEEDS = (1_000_000, 2_000_000)


def _register() -> None:
    for name, perts in {**LEVELS, **SINGLE_FACTOR}.items():
        register_scenario(
            name,
            lambda name=name, perts=perts: Scenario(
                name=name, perturbations=perts,
                description=", ".join(p.describe() for p in perts) or "no perturbation",
            ),
        )  # fmt: skip
    for family, seeds in (("train", TRAIN_SEEDS), ("test", TEST_SEEDS)):
        members = []
        for level, perts in LEVELS.items():
            name = f"{family}_{level}"
            register_scenario(
                name,
                lambda name=name, perts=perts, seeds=seeds: Scenario(
                    name=name, reference=TASK_RANDOM, perturbations=perts, episode_seeds=seeds,
                    description=f"random reference, {name.split('_')[1]} perturbations, episode seeds {seeds}",
                ),
            )  # fmt: skip
            members.append(name)
        register_family(family, tuple(members))
    register_family("all", ("paper", *LEVELS, *SINGLE_FACTOR))


_register()


def markdown_tables() -> str:
    """The scenario tables of docs/scenarios.md."""
    lines = ["| scenario | perturbations (plant ≠ nominal; sensors; actuators) |", "|---|---|"]
    for name, perts in {**LEVELS, **SINGLE_FACTOR}.items():
        lines.append(f"| `{name}` | " + ("; ".join(f"`{p.describe()}`" for p in perts) or "none") + " |")
    return "\n".join(lines)

