"""The batched env against N copies of the single env, and its SB3 adapter."""

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
from crobot_gym.envs.vector import ConstrainedArmVectorEnv, SB3VecEnv


@pytest.mark.parametrize("scenario", ["paper", "random_reference", "payload"])
def test_batched_matches_sync_vector_env_step_for_step(scenario):
    """Same seeds and actions: observations, rewards, terminations, truncations and the
    next-step autoresets agree to 1e-12 (floating-point rounding of the batched arithmetic)."""
    kw = dict(scenario=scenario, duration=0.05, max_tracking_error=np.radians(0.3))
    v = gym.make_vec("ConstrainedArm-v0", num_envs=5, **kw)
    s = gym.make_vec("ConstrainedArm-v0", num_envs=5, vectorization_mode="sync", **kw)
    assert isinstance(v, ConstrainedArmVectorEnv)
    o1, _ = v.reset(seed=7)
    o2, _ = s.reset(seed=7)
    np.testing.assert_allclose(o1, o2, atol=1e-12)
    rng = np.random.default_rng(1)
    resets = terminations = 0
    for _ in range(120):
        a = rng.uniform(-40, 80, (5, 2))  # a push strong enough that some episodes terminate early
        r1, r2 = v.step(a), s.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_allclose(np.asarray(x, float), np.asarray(y, float), atol=1e-12)
        resets += int(np.sum(r1[3] | r1[2]))
        terminations += int(np.sum(r1[2]))
    assert resets > 5 and terminations > 0  # autoreset and termination both exercised


def test_deterministic_reference_is_tabulated_once_random_ones_per_env():
    v = ConstrainedArmVectorEnv(16, duration=0.1)
    v.reset(seed=0)
    assert v._refs.shape[0] == 1  # the paper reference: one shared table
    v = ConstrainedArmVectorEnv(4, scenario="random_reference", duration=0.1)
    v.reset(seed=0)
    assert v._refs.shape[0] == 5 and not np.array_equal(v._refs[1], v._refs[2])


def test_same_step_autoreset_and_sb3_adapter():
    v = ConstrainedArmVectorEnv(3, autoreset_mode="same_step", duration=0.01)
    v.reset(seed=0)
    for _ in range(5):  # 0.01 s at 2 ms: the fifth step ends the episode
        obs, r, te, tr, info = v.step(np.zeros((3, 2)))
    assert tr.all() and info["_final_obs"].all()
    assert np.all(obs[:, 0] == np.radians(-90))  # already reset to the start
    assert np.all(info["final_obs"][:, 0] != np.radians(-90))

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv

    venv = SB3VecEnv(8, seed=0, duration=0.1)
    assert isinstance(venv, VecEnv)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scenario": "friction"}, "per-step perturbations"),
        ({"scenario": "train"}, "not a family"),
        ({"backend": "mujoco"}, "analytic backend only"),
        ({"num_envs": 0}, "num_envs must be"),
    ],
)
def test_unsupported_configurations_say_what_to_do(kwargs, match):
    kwargs = {"num_envs": 2, **kwargs}
    with pytest.raises(ValueError, match=match):
        ConstrainedArmVectorEnv(**kwargs)


def test_non_finite_actions_name_the_sub_env():
    v = ConstrainedArmVectorEnv(3)
    v.reset(seed=0)
    a = np.zeros((3, 2))
    a[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"sub-envs \[1\]"):
        v.step(a)
