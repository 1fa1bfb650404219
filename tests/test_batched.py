"""The batched path against the one-arm path: controllers, residual training env, evaluation engines."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

import crobot_gym  # noqa: F401
from agents.residual import ResidualWrapper
from agents.vec_env import ResidualVecEnv
from baselines import CONTROLLERS
from crobot_gym.envs.vector import ConstrainedArmVectorEnv
from crobot_gym.evaluation import default_policies, evaluate

TOL = 1e-9  # rounding of batched against one-arm arithmetic, see tests/test_vector.py


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_batched_controller_equals_one_controller_per_arm(name):
    """One controller on (N, 9) observations of a family (each arm its own member and plant)
    against N one-arm controllers on the rows: same torques and signals, state kept per arm."""
    v = ConstrainedArmVectorEnv(6, scenario="test", duration=0.6)
    obs, _ = v.reset(seed=0)
    ctx = v.control_context
    batched, singles = CONTROLLERS[name](ctx), [CONTROLLERS[name](ctx) for _ in range(6)]
    for k in range(300):
        u = batched(obs)
        assert u.shape == (6, 2)
        np.testing.assert_allclose(u, [c(o) for c, o in zip(singles, obs)], atol=TOL, rtol=0)
        for key, value in batched.signals.items():
            np.testing.assert_allclose(value, [c.signals[key] for c in singles], atol=TOL, rtol=0, err_msg=key)
        obs, *_ = v.step(u)
    # reset of some arms clears exactly their state
    batched.reset([1, 4])
    for i in (1, 4):
        singles[i].reset()
    np.testing.assert_allclose(batched(obs), [c(o) for c, o in zip(singles, obs)], atol=TOL, rtol=0)
    if batched.initial_state():  # a stateful controller refuses a batch of another size
        with pytest.raises(ValueError, match="reset\\(\\) first"):
            batched(obs[:3])


@pytest.mark.parametrize("scenario, base, bound, gate", [
    ("train", "adaptive_vsc", 0.3, None), ("train", "regressor_adaptive", 0.3, None), ("train", None, 0.3, None),
    ("paper", "adaptive_vsc", 0.3, None), ("paper", "computed_torque", 0.03, None),  # computed torque tracks to 0.01 deg
    ("train", "regressor_adaptive", 0.3, {"angle_deg": 0.05, "force": 0.5}),  # the gate shrinks the residual, as in the wrapper
])  # fmt: skip
def test_residual_vec_env_equals_dummy_vec_env_of_wrappers(scenario, base, bound, gate):
    """Features, rewards, dones, terminal observations and TimeLimit flags step for step, through
    terminations (a tight tracking bound, full random residuals on half the arms) and truncations
    (0.06 s episodes, small residuals on the other half)."""
    n = 8
    kw = dict(scenario=scenario, duration=0.06, max_tracking_error=np.radians(bound))
    wk = dict(base=base, scale=20.0, filter_time=0.02, gate=gate)
    d = make_vec_env("ConstrainedArm-v1", n_envs=n, seed=3, env_kwargs=kw, wrapper_class=ResidualWrapper, wrapper_kwargs=wk)
    b = ResidualVecEnv(n, seed=3, **wk, **kw)
    np.testing.assert_allclose(b.reset(), d.reset(), atol=1e-6, rtol=0)  # float32 features: 1e-6 is their rounding
    rng = np.random.default_rng(0)
    flags = set()
    for _ in range(200):
        a = (rng.uniform(-1, 1, (n, 2)) * np.repeat([[1.0], [0.02]], n // 2, axis=0)).astype(np.float32)
        d.step_async(a)
        b.step_async(a)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = d.step_wait(), b.step_wait()
        np.testing.assert_allclose(o2, o1, atol=1e-6, rtol=0)
        np.testing.assert_allclose(r2, r1, atol=1e-6, rtol=1e-6)
        assert np.array_equal(d1, d2)
        for x, y in zip(i1, i2):
            assert ("terminal_observation" in x) == ("terminal_observation" in y)
            if "terminal_observation" in x:
                np.testing.assert_allclose(y["terminal_observation"], x["terminal_observation"], atol=1e-6, rtol=0)
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
                flags.add(x["TimeLimit.truncated"])
    assert flags == {True, False}  # both truncations and terminations happened


@pytest.mark.slow
@pytest.mark.parametrize("name", default_policies())
def test_engines_agree_for_every_controller_and_shipped_policy(name):
    """The batched engine (one batched rollout for all members and seeds) and the serial one
    (one episode at a time) give the same records to 1e-9, on the paper scenario and the test
    family (one controller a test, so none takes 15 s)."""
    kw = dict(scenarios=["paper", "test"], seeds=[0, 1], env_kwargs={"duration": 1.0})
    serial = evaluate([name], engine="serial", **kw).records
    batched = evaluate([name], engine="batched", **kw).records
    assert len(serial) == len(batched) == 5 * 2
    for r, s in zip(serial, batched):
        assert (r["controller"], r["scenario"], r["seed"], r["steps"], r["termination"]) == (
            s["controller"], s["scenario"], s["seed"], s["steps"], s["termination"])  # fmt: skip
        for k, v in r.items():
            if isinstance(v, float) and k != "compute_us_per_step":
                assert s[k] == pytest.approx(v, rel=TOL, abs=TOL), (r["controller"], r["scenario"], k)


def test_a_policy_that_takes_one_arm_runs_one_instance_per_arm():
    calls = []

    class OneArm:
        def __init__(self, ctx):
            self.ctx = ctx

        def __call__(self, obs):
            assert np.shape(obs) == (9,)
            calls.append(1)
            return np.zeros(2)

        def reset(self):
            pass

    recs = evaluate({"zero": OneArm}, ["paper"], [0, 1, 2], env_kwargs={"duration": 0.02}).records
    assert len(recs) == 3 and len(calls) == 30 and all(r["steps"] == 10 for r in recs)
