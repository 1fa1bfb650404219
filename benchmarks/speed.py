"""Speed, measured side by side in one run: single envs, batched vs SyncVectorEnv, baselines.

    python benchmarks/speed.py [--quick]

Prints medians over interleaved repeats and ratios; asserts nothing (shared, noisy machines:
read the ratios). Sections:
1. single-env steps/s: Pendulum-v1, ConstrainedArm-v0 analytic and MuJoCo (bilateral, contact);
2. vector env steps/s at N = 1, 64, 1024, 8192: the batched env (gym.make_vec's default) against
   gym.make_vec(..., vectorization_mode="sync") of the single env;
3. per baseline on the paper scenario: wall time of one episode, controller time per call
   (compute_us_per_step) and the number of adapted parameters.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import crobot_gym  # noqa: F401


def single_rate(env_id: str, steps: int, action, **kw) -> float:
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_rate(n: int, mode: str | None, min_env_steps: int) -> float:
    kw = {} if mode is None else {"vectorization_mode": mode}
    env = gym.make_vec("ConstrainedArm-v0", num_envs=n, **kw)
    env.reset(seed=0)
    a = np.zeros((n, 2))
    env.step(a)  # warm-up
    steps = max(3, min_env_steps // n)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    rate = n * steps / (time.perf_counter() - t0)
    env.close()
    return rate


def median_of(fn, repeats):
    return statistics.median(fn() for _ in range(repeats))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke run)")
    args = p.parse_args()
    steps, repeats = (2000, 1) if args.quick else (10000, 5)
    print(f"machine: {platform.machine()}, Python {platform.python_version()}, NumPy {np.__version__}; "
          f"medians of {repeats} repeat(s)\n")  # fmt: skip

    print("1. single env, steps/s (gym.make, constant action)")
    cases = {
        "Pendulum-v1": ("Pendulum-v1", np.zeros(1, np.float32), {}),
        "ConstrainedArm-v0 analytic": ("ConstrainedArm-v0", np.zeros(2), {}),
    }
    try:
        import mujoco  # noqa: F401

        cases["ConstrainedArm-v0 mujoco bilateral"] = ("ConstrainedArm-v0", np.zeros(2), {"backend": "mujoco"})
        cases["ConstrainedArm-v0 mujoco contact"] = ("ConstrainedArm-v0", np.zeros(2), {"backend": "mujoco", "surface_model": "contact"})
    except ImportError:
        print("   (mujoco not installed: MuJoCo rows skipped)")
    rates = {k: [] for k in cases}
    for _ in range(repeats):  # interleaved
        for name, (env_id, a, kw) in cases.items():
            rates[name].append(single_rate(env_id, steps, a, **kw))
    pend = statistics.median(rates["Pendulum-v1"])
    for name, r in rates.items():
        m = statistics.median(r)
        print(f"   {name:38s} {m:10.0f}   ratio to Pendulum-v1 {m / pend:6.3f}")

    print("\n2. vector env, env-steps/s (paper scenario, zero torque)")
    print(f"   {'N':>6s} {'batched':>12s} {'SyncVectorEnv':>14s} {'ratio':>8s}")
    for n in (1, 64, 1024, 8192):
        budget = steps * (4 if n >= 1024 else 1)
        b = median_of(lambda: vector_rate(n, None, budget), repeats)
        s = median_of(lambda: vector_rate(n, "sync", max(budget // 4, 3 * n) if n < 8192 else 3 * n), 1 if n >= 1024 else repeats)
        print(f"   {n:6d} {b:12.0f} {s:14.0f} {b / s:8.1f}")

    print("\n3. baselines on the paper scenario (one 5 s episode, 2500 steps each)")
    from crobot_gym.evaluation import get_policy_factory
    from crobot_gym.rollout import run_episode

    env = gym.make("ConstrainedArm-v0")
    ctx = env.unwrapped.control_context
    names = ("adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity")
    walls = {n: [] for n in names}
    calls = {n: [] for n in names}
    observations = {}
    for _ in range(repeats):
        for name in names:  # interleaved: episode wall time, then the controller alone
            ctrl = get_policy_factory(name)(ctx)
            t0 = time.perf_counter()
            r = run_episode(env, ctrl, seed=0)
            walls[name].append(time.perf_counter() - t0)
            observations[name] = np.vstack([r.obs0[None], r.obs[:-1]])  # what the controller saw
            ctrl.reset()
            obs = observations[name]
            t0 = time.perf_counter()
            for o in obs:
                ctrl(o)
            calls[name].append(1e6 * (time.perf_counter() - t0) / len(obs))
    n_adapted = {"adaptive_vsc": 3, "regressor_adaptive": get_policy_factory("regressor_adaptive")(ctx).n_adapted}
    ref = statistics.median(calls["adaptive_vsc"])
    print("   controller time per call: the controller alone, replaying the observations of its own episode")
    print(f"   {'controller':20s} {'episode [s]':>12s} {'us/call':>9s} {'vs adaptive_vsc':>16s} {'adapted params':>15s}")
    for name in names:
        us = statistics.median(calls[name])
        print(f"   {name:20s} {statistics.median(walls[name]):12.2f} {us:9.1f} {us / ref:16.2f} {n_adapted.get(name, 0):15d}")


if __name__ == "__main__":
    main()
