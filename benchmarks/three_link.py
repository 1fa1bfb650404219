"""Every baseline, in the general form the paper states, on the three-link arm pressing on a table
(``ConstrainedArm3Wall-v1``: n = 3, two free joints), the paper scenario for 2 s, each controller
given the exact nominal model. Prints tracking (the norm of the two free joints' errors) and force
error RMS from 0.5 s on, and the largest torque.

    python benchmarks/three_link.py
    python benchmarks/three_link.py --margin   # test_medium's force loop, one perturbation removed at a time (batched)
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

import crobot_gym  # noqa: F401  (registers the ids)

SETTLE = 0.5  #: [s] start of the error window


def closed_loop(name: str, scenario: str = "paper", duration: float = 2.0, seed: int = 0):
    """``(tracking RMS [deg], force RMS [N], max |torque| [N m])`` of baseline ``name`` on the
    three-link table, errors from :data:`SETTLE` on."""
    from baselines import CONTROLLERS

    env = gym.make("ConstrainedArm3Wall-v1", scenario=scenario, duration=duration)
    ctrl = CONTROLLERS[name](env.unwrapped.control_context)
    obs, _ = env.reset(seed=seed)
    ctrl.reset()
    errs, ferr, umax = [], [], 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(ctrl(obs))
        umax = max(umax, float(np.abs(info["torque"]).max()))
        if info["t"] > SETTLE + 1e-9:
            errs.append(info["tracking_error"])
            ferr.append(info["force_error"])
        if terminated or truncated:
            break
    return math.degrees(float(np.sqrt(np.mean(np.square(errs))))), float(np.sqrt(np.mean(np.square(ferr)))), umax


def force_margin(controller: str = "regressor_adaptive", seed: int = 1) -> None:
    """``test_medium``'s perturbations on the three-link table (its random reference, episode
    seed ``seed``), all of them and each one removed: how long the episode lives, why it ends, the
    force error RMS over the episode. The variants run as one batch (the evaluation's batched
    engine, each variant an arm: the single env's episodes to 1e-9)."""
    from crobot_gym.episodes import on_task
    from crobot_gym.evaluation import evaluate
    from crobot_gym.scenarios import TASK_RANDOM, Scenario
    from crobot_gym.suite import LEVELS, TEST_SEEDS

    perts = LEVELS["medium"]
    labels = ["all", *(f"all but {p.kind}" for p in perts)]
    variants = [on_task(Scenario(f"margin_{i}", reference=TASK_RANDOM, episode_seeds=TEST_SEEDS,
                                 perturbations=tuple(p for p in perts if p.kind != drop)), "wall3")
                for i, drop in enumerate((None, *(p.kind for p in perts)))]  # fmt: skip
    result = evaluate([controller], variants, [seed], keep_rollouts=True)
    print(f"| test_medium, seed {seed}, {controller} | lives [s] | termination | force RMS [N] |\n|---|---|---|---|")
    for label, sc in zip(labels, variants):
        r = result.rollouts[(controller, sc.name, seed, "analytic")]
        print(f"| {label} | {r.t[-1]:.3f} | {r.termination} | {np.sqrt(np.mean(np.square(r.force_error))):.3g} |")


def main() -> None:
    import sys

    from baselines import CONTROLLERS

    if "--margin" in sys.argv[1:]:
        force_margin()
        return
    print("| controller | tracking RMS [deg] | force RMS [N] | max torque [N m] |\n|---|---|---|---|")
    for name in CONTROLLERS:
        track, force, umax = closed_loop(name)
        print(f"| {name} | {track:.3g} | {force:.3g} | {umax:.4g} |")


if __name__ == "__main__":
    main()
