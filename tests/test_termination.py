"""Termination is charged: an episode that ends early pays for the rest of its horizon at the
cost rate of the termination bound (crobot_gym.envs.task.termination_charge), in the env's
reward by default and so in every episode cost of the leaderboard."""

import math

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
from crobot_gym.envs.task import make_task, termination_rate
from crobot_gym.episodes import expand_names
from crobot_gym.evaluation import evaluate, summarize


class Zero:
    """No torque at all: the arm falls. Takes one arm or a batch, as the baselines do."""

    batched = True

    def __call__(self, obs, indices=None):
        return np.zeros(np.shape(obs)[:-1] + (2,))

    def reset(self, indices=None):
        pass


class Constant(Zero):
    """150 N m on both joints, whatever happens."""

    def __call__(self, obs, indices=None):
        return np.full(np.shape(obs)[:-1] + (2,), 150.0)


class Random(Zero):
    """Uniform torques in the action space."""

    def __init__(self):
        self.rng = np.random.default_rng(0)

    def __call__(self, obs, indices=None):
        return self.rng.uniform(-150.0, 150.0, np.shape(obs)[:-1] + (2,))


TRIVIAL = {"zero_torque": lambda ctx: Zero(), "constant_torque": lambda ctx: Constant(), "random_torque": lambda ctx: Random()}
SCRIPTED = ["adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"]


def _zero_torque_episode(**kwargs):
    """(return, last reward, terminated, last info) of zero torque on the paper scenario."""
    env = gym.make("ConstrainedArm-v1", **kwargs)
    env.reset(seed=0)
    total = 0.0
    while True:
        _, r, terminated, truncated, info = env.step(np.zeros(2))
        total += r
        if terminated or truncated:
            return total, r, terminated, info


def test_the_charge_is_the_documented_rule():
    """Zero torque on the paper scenario ends at 0.814 s (tracking error past 45 deg): the
    reward of that step holds, on top of its own cost, -dt times the remaining steps times
    (45^2 + lambda_d^2 + 2e-4 150^2) = 2129.5 per second of the 4.186 s left."""
    task = make_task("paper")
    assert termination_rate(task) == pytest.approx(45.0**2 + 2 * 1e-4 * 150.0**2)
    total, r, terminated, info = _zero_torque_episode()
    assert terminated and info["termination"] == "tracking_error"
    left = task.n_steps - round(info["t"] / task.dt)
    expected = -task.dt * left * (45.0**2 + 10.0**2 + 2 * 1e-4 * 150.0**2)
    assert info["reward_termination"] == pytest.approx(expected, rel=1e-12)
    assert r == pytest.approx(info["reward_tracking"] + info["reward_force"] + info["reward_torque"] + expected)
    assert -total > 8000  # 331.9 without the charge: it ranked above adaptive_vsc (549.6)

    total_off, _, _, info = _zero_torque_episode(charge_termination=False)
    assert info["reward_termination"] == 0.0 and -total_off == pytest.approx(-total + expected, rel=1e-9)


@pytest.mark.slow
def test_trivial_policies_rank_below_every_scripted_baseline_on_every_scenario():
    """Zero torque, a constant 150 N m and uniform random torques, on every scenario of the
    suite (the 13 of `all`): each costs more than every scripted baseline. (The test family's
    members were checked too when this was written, at twice the time of this test.)"""
    scenarios = expand_names(["all"])
    rows = summarize(evaluate(_policies(), scenarios, [0]).records)
    by = {(r["scenario"], r["controller"]): r["cost"] for r in rows}
    for sc in scenarios:
        worst_scripted = max(by[(sc, c)] for c in SCRIPTED)
        for t in TRIVIAL:
            assert by[(sc, t)] > worst_scripted, (sc, t, by[(sc, t)], worst_scripted)


def _policies():
    from crobot_gym.evaluation import get_policy_factory

    return {**{n: get_policy_factory(n) for n in SCRIPTED}, **TRIVIAL}


def test_batched_env_charges_as_the_single_env():
    venv = gym.make_vec("ConstrainedArm-v1", num_envs=3, duration=1.0)
    venv.reset(seed=[0, 1, 2])
    totals, done = np.zeros(3), np.zeros(3, bool)
    while not done.all():
        _, r, te, tr, info = venv.step(np.zeros((3, 2)))
        totals += np.where(done, 0.0, r)
        done |= te | tr
    total = _zero_torque_episode(duration=1.0)[0]
    assert totals[0] == pytest.approx(total, rel=1e-12) and math.isfinite(total)


def test_the_charge_counts_the_remaining_steps_and_is_zero_when_none_remain():
    """termination_charge by its docstring: -dt (remaining rate + w_force sum lambda_d^2), with
    remaining = n_steps - k, never negative: 0 after the last step, one step's rate before it."""
    from crobot_gym.envs.task import termination_charge

    task = make_task(duration=0.1)
    n, dt, rate = task.n_steps, task.dt, termination_rate(task)
    assert termination_charge(task, n, 0.0) == 0.0 and termination_charge(task, n + 3, 0.0) == 0.0
    assert termination_charge(task, n - 1, 0.0) == pytest.approx(-dt * rate, rel=1e-12)
    assert termination_charge(task, 10, 400.0) == pytest.approx(-dt * ((n - 10) * rate + task.reward_weights.force * 400.0), rel=1e-12)
    np.testing.assert_allclose(termination_charge(task, np.array([n, n - 1]), np.zeros(2)), [0.0, -dt * rate], rtol=1e-12)


@pytest.mark.parametrize("batched", [False, True])
def test_the_three_link_charge_sums_lambda_d(batched):
    """Zero torque on the three-link table ends early too; its charge is the same rule, with the
    remaining steps' ``lambda_d = 20 N`` (the last entry of the arm's 7 reference values, not its
    fourth, which is joint 2's reference velocity) and three joints at the torque limit."""
    env = gym.make_vec("ConstrainedArm3Wall-v1", num_envs=1) if batched else gym.make("ConstrainedArm3Wall-v1")
    task = env.unwrapped.task if not batched else env.task
    env.reset(seed=0)
    while True:
        _, r, terminated, truncated, info = env.step(np.zeros((1, 3)) if batched else np.zeros(3))
        if np.any(terminated) or np.any(truncated):
            break
    assert np.all(terminated)
    t, charge = (info["t"][0], info["reward_termination"][0]) if batched else (info["t"], info["reward_termination"])
    left = task.n_steps - round(t / task.dt)
    w = task.reward_weights
    rate = w.tracking * 45.0**2 + 3 * w.torque * 150.0**2
    assert termination_rate(task) == pytest.approx(rate) and left > 100
    assert charge == pytest.approx(-task.dt * (left * rate + w.force * left * 20.0**2), rel=1e-12)
