"""Single-env steps per second of ConstrainedArm-v0 beside Pendulum-v1, in one run.

    python benchmarks/env_speed.py [--steps 20000] [--repeats 5]

The MuJoCo rows (8 RK4 steps of 0.25 ms per 2 ms control period) appear when mujoco is installed.

Both envs are made with gym.make (same wrappers) and stepped with a constant action; each is
timed ``--repeats`` times, interleaved, and the medians and their ratio are printed. Nothing
here is asserted: the machines are shared and noisy, read the ratio.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import crobot_gym  # noqa: F401


def steps_per_second(env_id: str, steps: int, action, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    cases = {
        "Pendulum-v1": ("Pendulum-v1", np.zeros(1, np.float32), {}),
        "ConstrainedArm-v0 (analytic, 2 RK4 substeps)": ("ConstrainedArm-v0", np.zeros(2), {}),
        "ConstrainedArm-v0 (analytic, 1 RK4 substep)": ("ConstrainedArm-v0", np.zeros(2), {"n_substeps": 1}),
    }
    try:
        import mujoco  # noqa: F401

        cases["ConstrainedArm-v0 (mujoco, bilateral)"] = ("ConstrainedArm-v0", np.zeros(2), {"backend": "mujoco"})
        cases["ConstrainedArm-v0 (mujoco, contact)"] = (
            "ConstrainedArm-v0", np.zeros(2), {"backend": "mujoco", "surface_model": "contact"})
    except ImportError:
        print("mujoco not installed: MuJoCo rows skipped")
    rates: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for name, (env_id, action, kw) in cases.items():
            rates[name].append(steps_per_second(env_id, args.steps, action, **kw))
    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"{args.repeats} repeats of {args.steps} steps, medians:")  # fmt: skip
    ref = statistics.median(rates["Pendulum-v1"])
    for name, r in rates.items():
        med = statistics.median(r)
        print(f"  {name:48s} {med:10.0f} steps/s   ratio to Pendulum-v1: {med / ref:.3f}")


if __name__ == "__main__":
    main()
