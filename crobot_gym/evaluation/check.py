"""``crobot-eval --check NAME``: does a controller keep the Policy protocol, and at what speed.

A controller of your own (``FILE.py:NAME``, ``MODULE:NAME``, an entry point or a run-time
registration; docs/your-controller.md) is checked on one scenario, the way the evaluation will
run it:

1. **builds**: its factory makes a policy from the scenario's control context;
2. **protocol**: the policy is callable, with ``reset()`` (optional: a policy without state);
3. **one arm**: an episode (at most ``steps`` steps) on the single env, every call returning
   ``n`` finite torques and leaving the observation unchanged;
4. **reset**: the same episode again after ``reset()`` gives the same torques (no state
   carried from one episode to the next, no unseeded randomness);
5. **batch**: a policy that says ``batched = True`` gives, on ``N`` arms at once, the torques it
   gives each arm alone (to 1e-9 N m); each arm is fed the one-arm episode's observations from
   its own starting step, so the arms differ and a state kept per arm is exercised. One that does
   not say it is built once per arm by the batched engine (correct, slower), which is said;
6. **speed**: its median time per call on one arm against ``adaptive_vsc``'s, measured side by
   side (a ratio: the time itself depends on the machine).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from crobot_gym.evaluation.jobs import make_env
from crobot_gym.evaluation.registry import get_policy_factory
from crobot_gym.policy import Policy


@dataclass(frozen=True)
class Check:
    """One check's outcome: ``name``, whether it passed, and what was found."""

    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"  {'ok  ' if self.ok else 'FAIL'} {self.name:9s} {self.detail}"


class _Watched:
    """A policy whose every output and input is checked as it runs."""

    def __init__(self, policy, n: int):
        self.policy, self.n, self.problem, self.seconds, self.calls = policy, n, None, [], 0
        self.inside = False  # True while the policy runs: an exception then is the policy's own

    def reset(self):
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def __call__(self, obs):
        before = np.array(obs, copy=True)
        self.inside, t0 = True, time.perf_counter()
        u = self.policy(obs)
        self.inside = False
        self.seconds.append(time.perf_counter() - t0)
        self.calls += 1
        if self.problem is None:
            a = np.asarray(u)
            if a.shape != (self.n,) or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
                self.problem = f"call {self.calls}: returned {a.dtype} of shape {a.shape}; {self.n} real torques are needed"
            elif not np.all(np.isfinite(a)):
                self.problem = f"call {self.calls}: returned {a.tolist()}, not finite"
            elif not np.array_equal(before, obs):
                self.problem = f"call {self.calls}: changed the observation it was given (copy it before writing to it)"
        return u


def _side_by_side_us(policy, peer, obs: np.ndarray, calls: int = 300) -> tuple[float, float]:
    """Median time per call [us] of ``policy`` and ``peer``, calls interleaved on the same
    observations so that both see the same machine load."""
    ours, theirs = [], []
    for o in obs[:calls]:
        for f, times in ((policy, ours), (peer, theirs)):
            t0 = time.perf_counter()
            f(o)
            times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ours)), 1e6 * float(np.median(theirs))


def check_policy(name: str, scenario="paper", *, steps: int = 300, arms: int = 4) -> list[Check]:
    """The checks of the module docstring, for the policy ``name`` on ``scenario``."""
    from crobot_gym.rollout import run_episode

    results: list[Check] = []
    try:
        factory = get_policy_factory(name)
        env = make_env(scenario)
        context = env.unwrapped.control_context
        policy = factory(context)
    except Exception as exc:  # noqa: BLE001 - whatever the user's code raises is the finding
        return [Check("builds", False, f"{type(exc).__name__}: {exc}")]
    n = context.nominal.n
    results.append(Check("builds", True, f"{type(policy).__name__} for {scenario} ({n} joints, control period {context.control_period:g} s)"))
    has_reset = callable(getattr(policy, "reset", None))
    if not isinstance(policy, Policy):
        results.append(Check("protocol", False, f"a {type(policy).__name__} is not callable: policy(obs) -> torque is needed"))
        return results
    results.append(Check("protocol", True, "callable, with reset()" if has_reset else "callable; no reset(): fine only for a policy without state"))

    watched = _Watched(policy, n)
    try:
        first = run_episode(env, watched, seed=0, max_steps=steps)
    except Exception as exc:  # noqa: BLE001 - its own fault first, else what its output made the env raise
        where = f"call {watched.calls + 1} raised" if watched.inside else f"the env raised, after call {watched.calls}:"
        results.append(Check("one arm", False, watched.problem or f"{where} {type(exc).__name__}: {exc}"))
        return results
    if watched.problem:
        results.append(Check("one arm", False, watched.problem))
        return results
    end = f", ended early: {first.termination}" if first.terminated else ""
    results.append(Check("one arm", True, f"{first.steps} steps, {n} finite torques each{end}"))

    again = run_episode(env, watched, seed=0, max_steps=steps)
    same = again.steps == first.steps and np.allclose(again.u, first.u, rtol=0, atol=1e-12)
    results.append(Check("reset", same, "the same torques after reset()" if same else
                         "a second episode after reset() gave other torques: state carried over, or unseeded randomness"))  # fmt: skip

    if getattr(policy, "batched", False):
        obs = np.asarray(first.obs)  # arm i sees the episode's observations from step i * stride on
        stride = max(1, len(obs) // (2 * arms))
        length = len(obs) - (arms - 1) * stride
        streams = np.stack([obs[i * stride : i * stride + length] for i in range(arms)], axis=1)  # (T, arms, size)
        try:
            alone = [factory(context) for _ in range(arms)]
            together = factory(context)
            for p in (*alone, together):
                p.reset() if has_reset else None
            gap = 0.0
            for row in streams:
                u = np.asarray(together(row.copy()), dtype=float)
                each = np.stack([np.asarray(p(o.copy()), dtype=float) for p, o in zip(alone, row)])
                if u.shape != each.shape:
                    raise ValueError(f"a batch of {arms} observations gave torques of shape {u.shape}, not {each.shape}")
                gap = max(gap, float(np.max(np.abs(u - each))))
        except Exception as exc:  # noqa: BLE001
            results.append(Check("batch", False, f"on {arms} arms at once: {type(exc).__name__}: {exc}"))
        else:
            results.append(Check("batch", gap <= 1e-9, f"{arms} arms at once give each arm's own torques (largest gap {gap:.1e} N m)"
                                 if gap <= 1e-9 else f"{arms} arms at once differ from each arm alone by up to {gap:.3g} N m"))  # fmt: skip
    else:
        results.append(Check("batch", True, "not batched: the batched engine builds one per arm (set batched = True if it takes (N, size) arrays)"))
    env.close()

    if has_reset:
        policy.reset()
    ours, ref = _side_by_side_us(policy, get_policy_factory("adaptive_vsc")(context), np.asarray(first.obs))
    results.append(Check("speed", True, f"{ours:.0f} us a call on one arm, {ours / ref:.2f}x adaptive_vsc's {ref:.0f} us (median, this machine)"))
    return results


def format_checks(name: str, scenario, results: list[Check]) -> str:
    ok = all(r.ok for r in results) and results[-1].name == "speed"
    head = f"crobot-eval --check {name} on {scenario}:"
    tail = (f"passed: put it on the leaderboard with crobot-eval -c {name} (add -c adaptive_vsc to compare)" if ok
            else "failed: fix the first FAIL above and run the check again")  # fmt: skip
    return "\n".join([head, *(r.line() for r in results), tail])
