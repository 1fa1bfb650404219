"""Every baseline, in the general form the paper states, on a three-link arm pressing on a table
(n = 3, two free joints): the reduced model integrated under held torques
(:func:`crobot_gym.model.planar.integrate_reduced`), the controllers given the exact nominal
model, 2 s of the two-joint reference below. Prints tracking and force error RMS from 0.5 s on.

    python benchmarks/three_link.py

The three-link arm is not yet an env (docs/tasks.md, "What is not there yet"): this loop is the
analytic backend's rule (RK4, the sensor read at the end of each 2 ms period) without the env's
perturbations and bookkeeping.
"""

from __future__ import annotations

import math

import numpy as np

from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel, integrate_reduced
from crobot_gym.model.surfaces import Wall

THREE = PlanarArmParams.three_link()
TABLE = Wall.table(1.5)  # 1.5 m below joint 1: the three links reach 2.4 m


def reference(t: float):
    """``(q1d, q1d', q1d'', lambda_d)`` for the two free joints: q1d from 55 to 80 deg and q2d from
    -30 to -20 deg along the paper's cosine (held after pi/omega), lambda_d = 20 N."""
    w = 1.26
    moving = t < math.pi / w
    tt = min(t, math.pi / w)
    amp, start = np.radians([12.5, 5.0]), np.radians([55.0, -30.0])
    return (start + amp * (1 - math.cos(w * tt)), amp * w * math.sin(w * tt) * moving,
            amp * w * w * math.cos(w * tt) * moving, 20.0)  # fmt: skip


def simulate(model, policy, ref, duration: float = 2.0, dt: float = 0.002, torque_limit: float = 150.0):
    """Closed loop: returns the free joints' tracking errors [rad], the force errors [N] and the
    torques [N m], one row per control period."""
    q1, qd1 = np.array(ref(0.0)[0]), np.zeros(model.k)
    lam, errs, ferr, torques = 0.0, [], [], []
    for k in range(int(round(duration / dt))):
        qd, qdot1, qddot1, lam_d = ref(k * dt)
        q = model.full(q1)
        _, L = model.constraint_matrices(q)
        obs = np.concatenate([q, L @ qd1, [lam], qd, qdot1, qddot1, [lam_d]])
        u = np.clip(policy(obs), -torque_limit, torque_limit)
        q1, qd1, lam = integrate_reduced(model, q1, qd1, u, dt)
        nxt = ref((k + 1) * dt)
        errs.append(q1 - np.asarray(nxt[0]))
        ferr.append(float(lam) - nxt[3])
        torques.append(u)
    return np.array(errs), np.array(ferr), np.array(torques)


def main() -> None:
    from baselines import CONTROLLERS
    from crobot_gym.policy import ControlContext

    model = PlanarConstrainedModel(THREE, TABLE)
    print("| controller | tracking RMS [deg] | force RMS [N] | max torque [N m] |\n|---|---|---|---|")
    for name, factory in CONTROLLERS.items():
        ctrl = factory(ControlContext(nominal=model, control_period=0.002, torque_limit=150.0))
        errs, ferr, torques = simulate(model, ctrl, reference)
        track, force = math.degrees(np.sqrt(np.mean(errs[250:] ** 2))), float(np.sqrt(np.mean(ferr[250:] ** 2)))
        print(f"| {name} | {track:.3g} | {force:.3g} | {np.abs(torques).max():.4g} |")


if __name__ == "__main__":
    main()
