"""Speed, measured side by side in one run: single envs, batched vs SyncVectorEnv, baselines,
the evaluation engines and residual PPO training.

    python benchmarks/speed.py [--quick] [--sections 1,2,3,4,5,6] [--targets] [--model]

Prints medians over interleaved repeats and ratios; asserts nothing (shared, noisy machines:
read the ratios). Sections:
1. single-env steps/s: Pendulum-v1, ConstrainedArm-v1 analytic and MuJoCo (bilateral, contact);
2. vector env steps/s at N = 1, 64, 1024, 8192 on the paper scenario, and at N = 1024 on the
   test family: the batched env (gym.make_vec's default) against
   gym.make_vec(..., vectorization_mode="sync") of the single env; then us per arm-step of the
   three-link arm against the two-link arm, and of each two-link task's test family; the model
   alone, us per arm-period: the two-link arm's closed form, the n-joint model on the same two
   links, and the three-link arm;
3. per baseline on the paper scenario: wall time of one episode, controller time per call
   (compute_us_per_step) on one arm and on 16, and the number of adapted parameters; then each
   shipped residual policy's time per call against its base's, on one arm and per arm in a batch
   of 64;
4. the docs' test-family evaluation (every baseline and shipped policy, --scenario test
   --seeds 10): wall time of the batched engine against the serial one, one process each; then
   the same for the five baselines on 4 seeds (80 episodes);
5. residual PPO (base adaptive_vsc, train family): env steps/s while collecting rollouts and
   end to end (collection plus PPO's update), DummyVecEnv of 8 ResidualWrapper envs (the path
   before the batched one) against ResidualVecEnv of 64 and 256 arms; then (5b) the two PPO
   recipes as their files give them, with torch on one and two threads: collection, update and
   the update's share of the time;
6. the main job's first run after the install and its second: ``crobot-eval`` in a subprocess with
   an empty numba cache (every kernel compiled) and again (every kernel loaded from the cache);
   then the start-up of a process that runs no episode: ``import crobot_gym``, ``crobot-eval
   --help`` and ``--list`` (medians of 5).

``--targets`` prints issue 27's targets alone: sections 1 and 2 (4 000 and 2 000 steps, 3
repeats; section 2 ends with the model alone and the test family's plant torques per period) and
section 3's gate lines (docs/speed.md, "Issue 27's targets"); ``--model`` the model-alone lines
of section 2.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import crobot_gym  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]


def single_rate(env_id: str, steps: int, action, **kw) -> float:
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        *_, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_rate(n: int, mode: str | None, min_env_steps: int, scenario: str = "paper",
                env_id: str = "ConstrainedArm-v1") -> float:  # fmt: skip
    kw = {} if mode is None else {"vectorization_mode": mode}
    env = gym.make_vec(env_id, num_envs=n, scenario=scenario, **kw)
    env.reset(seed=0)
    a = np.zeros((n, env.single_action_space.shape[0]))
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
    p.add_argument("--sections", default="1,2,3,4,5,6", help="comma-separated sections to run (default: all)")
    p.add_argument("--targets", action="store_true", help="issue 27's targets alone (sections 1, 2 and the gate lines)")
    p.add_argument("--model", action="store_true", help="the model alone: a control period, us per arm (issue 27 item 1)")
    args = p.parse_args()
    if args.model:
        print(f"machine: {platform.machine()}, Python {platform.python_version()}, NumPy {np.__version__}; "
              "medians of 3 repeats")  # fmt: skip
        model_period_section(3)
        return
    if args.targets:
        print(f"machine: {platform.machine()}, Python {platform.python_version()}, NumPy {np.__version__}; medians of 3 repeats\n")
        single_env_section(4000, 3)
        vector_section(2000, 3)
        model_period_section(3)
        plant_torque_section(3)
        gate_section(3)
        return
    sections = {int(x) for x in args.sections.split(",")}
    steps, repeats = (2000, 1) if args.quick else (10000, 5)
    print(f"machine: {platform.machine()}, Python {platform.python_version()}, NumPy {np.__version__}; "
          f"medians of {repeats} repeat(s)\n")  # fmt: skip

    if 1 in sections:
        single_env_section(steps, repeats)
    if 2 in sections:
        vector_section(steps, repeats)
        model_period_section(repeats)
        plant_torque_section(repeats)
    if 3 in sections:
        baseline_section(repeats)
    if 4 in sections:
        evaluation_section(2 if args.quick else 10)
    if 5 in sections:
        training_section(1 if args.quick else 3)
    if 6 in sections:
        cold_start_section()


def cold_start_section() -> None:
    """The main job (``crobot-eval``, its defaults) in a fresh process, first with an empty numba
    cache directory (the kernels compiled, as on the first run after the install), then again (the
    kernels loaded from that cache)."""
    import os
    import subprocess
    import sys
    import tempfile

    print("\n6. the main job (crobot-eval) in a fresh process, then the start-up alone: wall time [s]")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        for label in ("first run (kernels compiled)", "second run (kernels cached)"):
            out = Path(tmp) / label.split()[0]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "crobot_gym.cli", "--no-progress", "--out", str(out)], env=env,
                           check=True, capture_output=True)  # fmt: skip
            print(f"   {label:32s} {time.perf_counter() - t0:6.1f}")
        # the start-up that a process running no episode pays (kernels cached), medians of 5
        commands = {"python -c 'import crobot_gym'": ["-c", "import crobot_gym"],
                    "crobot-eval --help": ["-m", "crobot_gym.cli", "--help"],
                    "crobot-eval --list": ["-m", "crobot_gym.cli", "--list"]}  # fmt: skip
        for label, args in commands.items():
            walls = []
            for _ in range(5):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, *args], env=env, check=True, capture_output=True)
                walls.append(time.perf_counter() - t0)
            print(f"   {label:32s} {statistics.median(walls):6.2f}")


def single_env_section(steps: int, repeats: int) -> None:
    print("1. single env, steps/s (gym.make, constant action)")
    cases = {
        "Pendulum-v1": ("Pendulum-v1", np.zeros(1, np.float32), {}),
        "ConstrainedArm-v1 analytic": ("ConstrainedArm-v1", np.zeros(2), {}),
        # the three-link arm (issue 27 item 1: within 2x of the two-link env's step time)
        "ConstrainedArm3Wall-v1 analytic": ("ConstrainedArm3Wall-v1", np.zeros(3), {}),
    }
    try:
        import mujoco  # noqa: F401

        cases["ConstrainedArm-v1 mujoco bilateral"] = ("ConstrainedArm-v1", np.zeros(2), {"backend": "mujoco"})
        cases["ConstrainedArm-v1 mujoco contact"] = ("ConstrainedArm-v1", np.zeros(2), {"backend": "mujoco", "surface_model": "contact"})
    except ImportError:
        print("   (mujoco not installed: MuJoCo rows skipped)")
    rates = {k: [] for k in cases}
    for _ in range(repeats):  # interleaved
        for name, (env_id, a, kw) in cases.items():
            rates[name].append(single_rate(env_id, steps, a, **kw))
    pend = statistics.median(rates["Pendulum-v1"])
    two = statistics.median(rates["ConstrainedArm-v1 analytic"])
    for name, r in rates.items():
        m = statistics.median(r)
        extra = f"   step time x two-link {two / m:6.1f}" if "3Wall" in name else ""
        print(f"   {name:38s} {m:10.0f}   ratio to Pendulum-v1 {m / pend:6.3f}{extra}")



def vector_section(steps: int, repeats: int) -> None:
    print("\n2. vector env, env-steps/s (zero torque)")
    print(f"   {'scenario':10s} {'N':>6s} {'batched':>12s} {'SyncVectorEnv':>14s} {'ratio':>8s}")
    # N = 1 on the paper scenario and N = 16 on the test family: the batched env's fixed cost per
    # step (issue 27 item 2: at most 100 and 300 us), printed below as us per step
    for scenario, n in (("paper", 1), ("test", 16), ("paper", 64), ("paper", 1024), ("paper", 8192), ("test", 1024)):
        budget = steps * (4 if n >= 1024 else 1)
        b = median_of(lambda: vector_rate(n, None, budget, scenario), repeats)
        s = median_of(lambda: vector_rate(n, "sync", max(budget // 4, 3 * n) if n < 8192 else 3 * n, scenario),
                      1 if n >= 1024 else repeats)  # fmt: skip
        per_step = f"   ({1e6 * n / b:.0f} us a batched step)" if n <= 16 else ""
        print(f"   {scenario:10s} {n:6d} {b:12.0f} {s:14.0f} {b / s:8.1f}{per_step}")
    # issue 27 item 1: the three-link arm batched, its test family (a stacked n-link model) included,
    # at the two-link arm's cost per arm-step
    print("\n   the three-link arm batched (ConstrainedArm3Wall-v1) against the two-link arm, us per arm-step")
    for scenario, n in (("paper", 64), ("test", 64)):
        two = median_of(lambda: vector_rate(n, None, steps, scenario), repeats)
        three = median_of(lambda: vector_rate(n, None, steps, scenario, "ConstrainedArm3Wall-v1"), repeats)
        print(f"   {scenario:10s} {n:6d}   two-link {1e6 / two:7.1f}   three-link {1e6 / three:7.1f}   ratio {two / three:5.1f}")
    task_family_section(steps, repeats)


def task_family_section(steps: int, repeats: int, n: int = 64) -> None:
    """The test family of each two-link task batched on ``n`` arms, us per arm-step against the
    circle's: a wall's and an off-centre circle's family step their plants stacked, as the
    circle's does (one call of the model for every member's arms)."""
    print(f"\n   the test family of each two-link task batched, N = {n}: us per arm-step (x the circle's)")
    ids = ("ConstrainedArm-v1", "ConstrainedArmWall-v1", "ConstrainedArmOffsetCircle-v1")
    rates = {i: [] for i in ids}
    for _ in range(repeats):  # interleaved
        for i in ids:
            rates[i].append(vector_rate(n, None, steps, "test", i))
    circle = statistics.median(rates[ids[0]])
    for i, r in rates.items():
        print(f"   {i:32s} {1e6 / statistics.median(r):7.1f} ({circle / statistics.median(r):.2f})")


BASELINES = ("adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity")

#: Section 3's batch: the arms the batched engine gives one controller in issue 27's 80-episode job
#: (section 4: the test family's 4 members x 4 seeds).
BATCH = 16


def baseline_section(repeats: int) -> None:
    print("\n3. baselines on the paper scenario (one 5 s episode, 2500 steps each)")
    from crobot_gym.evaluation import get_policy_factory
    from crobot_gym.rollout import run_episode

    env = gym.make("ConstrainedArm-v1")
    ctx = env.unwrapped.control_context
    names = BASELINES
    walls = {n: [] for n in names}
    calls = {n: [] for n in names}
    batched = {n: [] for n in names}
    for _ in range(repeats):
        for name in names:  # interleaved: episode wall time, then the controller alone, on one arm and on BATCH
            ctrl = get_policy_factory(name)(ctx)
            t0 = time.perf_counter()
            r = run_episode(env, ctrl, seed=0)
            walls[name].append(time.perf_counter() - t0)
            obs = np.vstack([r.obs0[None], r.obs[:-1]])  # what the controller saw
            for rows, out in ((obs, calls[name]), (np.repeat(obs[:, None], BATCH, axis=1), batched[name])):
                ctrl.reset()
                t0 = time.perf_counter()
                for o in rows:
                    ctrl(o)
                out.append(1e6 * (time.perf_counter() - t0) / len(rows))
    n_adapted = {"adaptive_vsc": 3, "regressor_adaptive": get_policy_factory("regressor_adaptive")(ctx).n_adapted}
    ref = statistics.median(calls["adaptive_vsc"])
    print("   controller time per call: the controller alone, replaying the observations of its own episode,")
    print(f"   on one arm and on {BATCH} arms at once (as the batched engine calls it in section 4's 80 episodes);")
    print(f"   per-arm gain: {BATCH} calls on one arm against one call on {BATCH} arms")
    print(f"   {'controller':20s} {'episode [s]':>12s} {'us/call':>9s} {'vs adaptive_vsc':>16s} {'adapted params':>15s}"
          f" {f'N={BATCH} us/call':>15s} {'per-arm gain':>13s}")  # fmt: skip
    for name in names:
        us, many = statistics.median(calls[name]), statistics.median(batched[name])
        wall = statistics.median(walls[name])
        print(f"   {name:20s} {wall:12.2f} {us:9.1f} {us / ref:16.2f} {n_adapted.get(name, 0):15d}"
              f" {many:15.1f} {BATCH * us / many:12.1f}x")  # fmt: skip
    from threadpoolctl import threadpool_limits

    from crobot_gym.evaluation.jobs import BLAS_THREADS

    with threadpool_limits(BLAS_THREADS, user_api="blas"):  # as the evaluation runs them
        policy_cost_section(env, ctx, repeats)
    blas_section(repeats)
    gate_section(repeats)


def policy_cost_section(env, ctx, repeats: int, batch: int = 64) -> None:
    """The shipped residual policies' time per call against their base's, one arm and per arm in a
    batch of ``batch`` (each replays the observations of its own paper episode; a batch repeats
    them on every arm)."""
    from crobot_gym.evaluation import get_policy_factory
    from crobot_gym.evaluation.registry import list_policies
    from crobot_gym.rollout import run_episode

    names = [n for n in ("residual_adaptive_vsc", "residual_computed_torque", "residual_regressor_adaptive_observer")
             if n in list_policies()]  # fmt: skip
    if not names:
        return
    pairs = [(n, get_policy_factory(n)(ctx).controller.base_name) for n in names]
    cost = {n: {"one": [], "batch": []} for pair in pairs for n in pair}
    for _ in range(repeats):
        for name in cost:  # interleaved
            ctrl = get_policy_factory(name)(ctx)
            r = run_episode(env, ctrl, seed=0)
            obs = np.vstack([r.obs0[None], r.obs[:-1]])[:500]
            for key, rows in (("one", obs), ("batch", np.repeat(obs[:, None], batch, axis=1))):
                ctrl.reset()
                t0 = time.perf_counter()
                for o in rows:
                    ctrl(o)
                cost[name][key].append(1e6 * (time.perf_counter() - t0) / len(rows) / (1 if key == "one" else batch))
    print(f"\n   shipped policies against their base: us/call on one arm, us per arm and call in a batch of {batch}")
    print(f"   {'policy':38s} {'one arm':>8s} {'x base':>7s} {f'N={batch}':>8s} {'x base':>7s}")
    for name, base in pairs:
        one, many = (statistics.median(cost[name][k]) for k in ("one", "batch"))
        b_one, b_many = (statistics.median(cost[base][k]) for k in ("one", "batch"))
        print(f"   {name:38s} {one:8.1f} {one / b_one:7.2f} {many:8.2f} {many / b_many:7.2f}   (base {base}: {b_one:.1f}, {b_many:.2f})")


def model_period_section(repeats: int, n: int = 64, calls: int = 300) -> None:
    """The model alone: one control period (``model.advance``: two RK4 substeps and the state at
    their end, no plant torque) of ``n`` arms of the wall tasks' paper scenario, us per
    arm-period: the two-link arm's closed-form model (``ConstrainedModel``, what
    ``ConstrainedArmWall-v1`` steps), the ``n``-joint model (``PlanarConstrainedModel``, the one
    the three-link env steps) given the same two links at the same states, and the three-link
    arm (``ConstrainedArm3Wall-v1``). Issue 27 item 1's second line asks the three-link arm
    batched at the two-link arm's cost per arm-step: the ratios say how much of the gap is the
    third joint and how much the closed form."""
    from crobot_gym.model.planar import PlanarArmParams, PlanarConstrainedModel

    def start(env_id):
        env = gym.make_vec(env_id, num_envs=n, scenario="paper").unwrapped
        env.reset(seed=0)
        return env, env.plants[0], env.q1.copy(), env.qd1.copy()

    wall, closed, q1, qd1 = start("ConstrainedArmWall-v1")
    planar2 = PlanarConstrainedModel(PlanarArmParams.from_two_link(closed.params), closed.surface)
    three_env, three, q13, qd13 = start("ConstrainedArm3Wall-v1")
    cases = {"two-link, closed form": (closed, q1, qd1, np.zeros((n, 2))),
             "two links, n-joint model": (planar2, q1[:, None], qd1[:, None], np.zeros((n, 2))),
             "three-link, n-joint model": (three, q13, qd13, np.zeros((n, 3)))}  # fmt: skip

    def per_arm(model, a, b, u) -> float:
        model.advance(a, b, u, wall.dt, wall.n_substeps)  # loaded before the clock starts
        t0 = time.perf_counter()
        for _ in range(calls):
            model.advance(a, b, u, wall.dt, wall.n_substeps)
        return 1e6 * (time.perf_counter() - t0) / calls / n

    times = {k: [] for k in cases}
    for _ in range(repeats):  # interleaved
        for k, case in cases.items():
            times[k].append(per_arm(*case))
    base = statistics.median(times["two-link, closed form"])
    print(f"\n   the model alone: a control period of {n} arms (wall tasks' paper scenario), us per arm-period")
    for k, v in times.items():
        print(f"   {k:28s} {statistics.median(v):7.2f}   ({statistics.median(v) / base:.2f}x the closed form)")
    wall.close()
    three_env.close()


def plant_torque_section(repeats: int, n: int = 16, calls: int = 2000) -> None:
    """A control period of the test family's ``n`` arms under their plant torques (friction,
    steps, pulses, noise: ``perturbations.stacked_torque_fn``), as the batched env advances it:
    in one compiled call (``crobot_gym/perturbations/compiled.py``, what the env runs) and by the
    integrator in Python with the same torque function (what a user's perturbation gets), us per
    period."""
    env = gym.make_vec("ConstrainedArm-v1", num_envs=n, scenario="test").unwrapped
    env.reset(seed=0)
    env.step(np.zeros((n, 2)))
    live = env._all_arms
    model, fn = env._stacked_model(live), env._stacked_torques(live, list(env._groups(live)))
    python = lambda t, q, qd: fn(t, q, qd)  # noqa: E731 - the same torques without the compiled period
    rng = np.random.default_rng(0)
    q1, qd1, u = env.q1.copy(), rng.normal(0.0, 1.0, n), rng.normal(0.0, 5.0, (n, 2))
    times = [np.full(n, 0.002 * i) for i in range(50)]

    def per_call(torques) -> float:
        t0 = time.perf_counter()
        for i in range(calls):
            model.advance(q1, qd1, u, env.dt, env.n_substeps, torques, times[i % 50], None)
        return 1e6 * (time.perf_counter() - t0) / calls

    compiled = statistics.median(per_call(fn) for _ in range(repeats))
    in_python = statistics.median(per_call(python) for _ in range(repeats))
    print(f"\n   a control period of the test family's {n} arms under their plant torques, us: "
          f"compiled {compiled:6.1f}, the integrator in Python {in_python:6.1f} ({in_python / compiled:.1f}x)")


def gate_section(repeats: int, batch: int = 64, calls: int = 300) -> None:
    """The observer gate alone (``agents.residual.ObserverGate``: its one-step prediction of the
    nominal model) against its base, ``regressor_adaptive``, us per call on one arm and on
    ``batch`` arms, replaying the base's own observations on ``test_medium`` (issue 27 item 5:
    at most 2x the base)."""
    from agents.residual import ObserverGate
    from crobot_gym.evaluation import get_policy_factory
    from crobot_gym.rollout import run_episode

    env = gym.make("ConstrainedArm-v1", scenario="test_medium")
    ctx = env.unwrapped.control_context
    r = run_episode(env, get_policy_factory("regressor_adaptive")(ctx), seed=0)
    obs = np.vstack([r.obs0[None], r.obs[:-1]])[:calls]
    cost = {(who, n): [] for who in ("base", "gate") for n in (1, batch)}
    for _ in range(repeats):  # interleaved
        for n in (1, batch):
            rows = obs if n == 1 else np.repeat(obs[:, None], n, axis=1)
            base = get_policy_factory("regressor_adaptive")(ctx)
            base.reset()
            t0 = time.perf_counter()
            for o in rows:
                base(o)
            cost[("base", n)].append(1e6 * (time.perf_counter() - t0) / len(rows))
            gate, u = ObserverGate(1.5, 1.5).runtime(ctx), np.zeros((n, 2)) if n > 1 else np.zeros(2)
            t0 = time.perf_counter()
            for o in rows:
                gate(o)
                gate.applied(u)
            cost[("gate", n)].append(1e6 * (time.perf_counter() - t0) / len(rows))
    print("\n   the observer gate alone against its base (regressor_adaptive), us/call on test_medium's observations")
    for n in (1, batch):
        b, g = statistics.median(cost[("base", n)]), statistics.median(cost[("gate", n)])
        print(f"   N={n:<4d} base {b:9.1f}   gate {g:9.1f}   gate / base {g / b:5.2f}")


def blas_section(repeats: int, batch: int = 50, width: int = 256) -> None:
    """One SAC-sized actor (two hidden layers of ``width``) on ``batch`` arms, with the BLAS's own
    threads and with the evaluation's :data:`~crobot_gym.evaluation.jobs.BLAS_THREADS`."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from agents.actor import MlpActor
    from crobot_gym.evaluation.jobs import BLAS_THREADS

    rng = np.random.default_rng(0)
    actor = MlpActor([rng.normal(size=(width, 13)), rng.normal(size=(width, width)), rng.normal(size=(2, width))],
                     [np.zeros(width), np.zeros(width), np.zeros(2)], activation="relu", squash=True)  # fmt: skip
    obs = rng.normal(size=(batch, 13))
    threads = max((i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"), default=1)

    def per_call():
        t0 = time.perf_counter()
        for _ in range(200):
            actor(obs)
        return 1e6 * (time.perf_counter() - t0) / 200

    own, limited = [], []
    for _ in range(repeats):  # interleaved
        own.append(per_call())
        with threadpool_limits(BLAS_THREADS, user_api="blas"):
            limited.append(per_call())
    a, b = statistics.median(own), statistics.median(limited)
    print(f"\n   BLAS threads: an actor of two {width}-wide layers on {batch} arms, us/call")
    print(f"   {threads} BLAS threads (its default) {a:10.1f}   {BLAS_THREADS} (the evaluation's) {b:10.1f}   ratio {a / b:6.2f}")


def evaluation_section(seeds: int) -> None:
    from crobot_gym.evaluation import default_policies, evaluate

    names = default_policies()
    print(f"\n4. evaluation: {len(names)} controllers and policies x test family (4 members) x {seeds} seeds, one process")
    walls = {}
    for engine in ("batched", "serial"):  # warm-up: imports and first-call costs are not the engine's
        evaluate(names, ["test"], range(2), engine=engine, env_kwargs={"duration": 0.01})
    # then issue 27 item 2's smaller job: the five baselines x the test family x 4 seeds (80 episodes)
    # The batched engine's time is the median of 3 runs (a second or a few each, where one slow spell
    # of the shared machine moves one run by a third); the serial engine's is one run of minutes.
    for label, (ctrls, n_seeds) in {"": (names, seeds), " (five baselines, 4 seeds)": (BASELINES, 4)}.items():
        for engine, runs in (("batched", 3), ("serial", 1)):
            times = []
            for _ in range(runs):
                t0 = time.perf_counter()
                recs = evaluate(list(ctrls), ["test"], range(n_seeds), engine=engine).records
                times.append(time.perf_counter() - t0)
            walls[engine] = statistics.median(times)
            each = f" (median of {', '.join(f'{t:.2f}' for t in times)})" if runs > 1 else ""
            print(f"   {engine:8s} {len(recs)} episodes in {walls[engine]:7.2f} s{each}{label}")
        print(f"   batched engine / serial engine speed-up: {walls['serial'] / walls['batched']:.1f}x")


def training_section(rollouts: int) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.residual import ResidualWrapper
    from agents.vec_env import ResidualVecEnv

    class _Nothing(BaseCallback):
        def _on_step(self) -> bool:
            return True

    torch.set_num_threads(1)  # as crobot-train
    wk = {"base": "adaptive_vsc", "scale": 20.0, "filter_time": 0.02}
    print(f"\n5. residual PPO on adaptive_vsc, train family: {rollouts} rollouts of 4096 steps, then one PPO update "
          "(10 epochs, minibatch 256)")  # fmt: skip
    print(f"   {'path':34s} {'collect [steps/s]':>18s} {'update [s]':>11s} {'end to end [steps/s]':>21s}")
    rates = {}
    cases = {
        "DummyVecEnv, 8 envs x 512 steps": (lambda: make_vec_env("ConstrainedArm-v1", n_envs=8, seed=0, env_kwargs={"scenario": "train"},
                                                                 wrapper_class=ResidualWrapper, wrapper_kwargs=wk), 512),
        "ResidualVecEnv, 64 arms x 64 steps": (lambda: VecMonitor(ResidualVecEnv(64, seed=0, scenario="train", **wk)), 64),
        "ResidualVecEnv, 256 arms x 16 steps": (lambda: VecMonitor(ResidualVecEnv(256, seed=0, scenario="train", **wk)), 16),
    }  # fmt: skip
    for label, (make, n_steps) in cases.items():
        env = VecNormalize(make(), norm_obs=False)
        model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=256, n_epochs=10, gamma=0.995, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [64, 64], "log_std_init": -2.0})  # fmt: skip
        model._setup_learn(10**9, callback=None)
        cb = _Nothing()
        cb.init_callback(model)
        t0 = time.perf_counter()
        for _ in range(rollouts):
            model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=n_steps)
        collect = rollouts * 4096 / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        model.train()
        update = time.perf_counter() - t0
        rates[label] = (collect, 4096 / (4096 / collect + update))
        print(f"   {label:34s} {collect:18.0f} {update:11.2f} {rates[label][1]:21.0f}")
        env.close()
    base = rates["DummyVecEnv, 8 envs x 512 steps"]
    for label, (c, e) in list(rates.items())[1:]:
        print(f"   {label}: collection {c / base[0]:.1f}x, end to end {e / base[1]:.1f}x the DummyVecEnv path")
    recipe_section(rollouts)


def recipe_section(rollouts: int) -> None:
    """The two PPO recipes as their files give them (agents/hyperparams/ppo.yml, the fast one;
    benchmarks/ppo_8x512.yml, the first), on the batched path: collection, one update, its share,
    with torch on one and on two threads."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.train import ZOO_KEYS, load_hyperparams, parse_schedule
    from agents.vec_env import ResidualVecEnv

    class _Nothing(BaseCallback):
        def _on_step(self) -> bool:
            return True

    print(f"\n5b. the PPO recipes on the batched path ({rollouts} rollouts, then one update; residual on adaptive_vsc)")
    print(f"   {'recipe':44s} {'threads':>7s} {'collect [steps/s]':>18s} {'update [ms/1k steps]':>21s} "
          f"{'update share':>12s} {'end to end [steps/s]':>21s}")  # fmt: skip
    for label, conf in (("fast (agents/hyperparams/ppo.yml)", ROOT / "agents" / "hyperparams" / "ppo.yml"),
                        ("first (benchmarks/ppo_8x512.yml)", ROOT / "benchmarks" / "ppo_8x512.yml")):  # fmt: skip
        hp = load_hyperparams(conf)
        kwargs = {k: parse_schedule(k, v) for k, v in hp.items() if k not in ZOO_KEYS}
        per = hp["n_envs"] * hp["n_steps"]
        for threads in (1, 2):
            torch.set_num_threads(threads)
            env = VecNormalize(VecMonitor(ResidualVecEnv(hp["n_envs"], seed=0, scenario="train", base="adaptive_vsc",
                                                         scale=20.0, filter_time=0.02)), norm_obs=False, gamma=hp["gamma"])  # fmt: skip
            model = PPO("MlpPolicy", env, seed=0, device="cpu", **kwargs)
            model._setup_learn(10**9, callback=None)
            cb = _Nothing()
            cb.init_callback(model)
            t0 = time.perf_counter()
            for _ in range(rollouts):
                model.collect_rollouts(model.env, cb, model.rollout_buffer, n_rollout_steps=hp["n_steps"])
            collect = time.perf_counter() - t0
            t0 = time.perf_counter()
            model.train()
            update = time.perf_counter() - t0
            per_step = collect / (rollouts * per) + update / per
            print(f"   {label:44s} {threads:7d} {rollouts * per / collect:18.0f} {1e3 * update / per * 1000:21.1f} "
                  f"{update / per / per_step:12.0%} {1 / per_step:21.0f}")  # fmt: skip
            env.close()
    torch.set_num_threads(1)


if __name__ == "__main__":
    main()
