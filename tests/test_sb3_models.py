"""Models trained outside crobot-train (agents/sb3_models.py): a plain SB3 model, an rl-zoo3 log
folder, their exported actors, scored by crobot-eval exactly like a controller."""

import json
import pickle
from collections import OrderedDict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import crobot_gym  # noqa: F401
from agents.sb3_models import export_main
from crobot_gym.cli import main as eval_main

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO, SAC  # noqa: E402


@pytest.fixture(scope="module")
def plain_ppo(tmp_path_factory):
    """A plain PPO trained a few thousand steps the way SB3's docs do, saved as a zip."""
    folder = tmp_path_factory.mktemp("plain")
    model = PPO("MlpPolicy", "ConstrainedArm-v1", n_steps=1024, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    model.save(folder / "plain_ppo")
    return model, folder / "plain_ppo.zip"


def _observations(n=64):
    env = gym.make("ConstrainedArm-v1")
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    return obs + rng.normal(0, [0.3, 0.3, 2, 2, 5, 0.3, 1, 5, 5], (n, 9)), env.unwrapped.control_context


def _load(path, trust=True):
    from agents.policies import load_policy_factory

    return load_policy_factory(str(path), trust_pickle=trust)


def test_a_plain_ppo_acts_as_its_sb3_predict(plain_ppo):
    """The torque equals model.predict(obs, deterministic=True), PPO's mean clipped to the box,
    on one arm and on a batch."""
    model, zip_path = plain_ppo
    obs, context = _observations()
    policy = _load(zip_path)(context)
    expected = model.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(policy(obs), expected, atol=1e-4)
    np.testing.assert_allclose(policy(obs[0]), expected[0], atol=1e-4)


def test_a_plain_sac_scales_its_tanh_output_to_the_torque_box(tmp_path):
    model = SAC("MlpPolicy", "ConstrainedArm-v1", learning_starts=10, policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu")
    model.learn(40)
    model.save(tmp_path / "sac")
    obs, context = _observations()
    policy = _load(tmp_path / "sac.zip")(context)
    got, expected = policy(obs), model.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(got, expected, atol=150 * 1e-5)  # float32 tanh scaled by the 150 N m box
    assert np.ptp(got) > 1.0  # not all at one bound


def test_crobot_eval_scores_a_plain_sb3_zip_like_a_controller(plain_ppo, tmp_path, capsys):
    _, zip_path = plain_ppo
    out = tmp_path / "r"
    assert eval_main(["--policy", str(zip_path), "--trust-pickle", "--duration", "0.3", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    rec = json.loads((out / "metrics.json").read_text())[0]
    assert rec["controller"] == f"{zip_path.parent.name}/plain_ppo@2048" and rec["steps"] > 0
    line = f"policy {rec['controller']}: SB3 PPO model, {zip_path}, 2048 steps, trained on an unrecorded scenario"
    assert line in printed and line.removeprefix("policy ") in (out / "leaderboard.md").read_text()


def test_a_plain_zip_is_refused_without_trust_and_the_message_says_how_to_export(plain_ppo, tmp_path, capsys):
    _, zip_path = plain_ppo
    assert eval_main(["--policy", str(zip_path), "--duration", "0.1", "--no-progress", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "--trust-pickle" in err and f"crobot-export {zip_path} --trust-pickle --out DIR" in err
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_the_exported_actor_scores_as_the_zip_did_with_no_pickle(plain_ppo, tmp_path):
    _, zip_path = plain_ppo
    exported = tmp_path / "exported"
    assert export_main([str(zip_path), "--out", str(exported)]) == 2  # a zip needs --trust-pickle to export
    assert export_main([str(zip_path), "--out", str(exported), "--trust-pickle"]) == 0
    assert sorted(p.name for p in exported.iterdir()) == ["actor.safetensors", "policy.yml"]
    assert export_main([str(zip_path), "--out", str(exported), "--trust-pickle"]) == 2  # no silent overwrite
    recs = {}
    for name, args in {"zip": [str(zip_path), "--trust-pickle"], "exported": [str(exported)]}.items():
        assert eval_main(["--policy", *args, "--duration", "0.3", "--no-figures", "--no-progress", "--out", str(tmp_path / name)]) == 0
        recs[name] = json.loads((tmp_path / name / "metrics.json").read_text())[0]
    for key in ("tracking_rms_deg", "force_rms", "torque_rms", "cost", "steps"):
        assert recs["zip"][key] == pytest.approx(recs["exported"][key], rel=1e-9, abs=1e-12), key
    assert recs["exported"]["controller"] == "exported/actor@2048"


def _zoo_folder(root: Path, model, config: dict, vecnormalize=None) -> Path:
    """A log folder laid out as rl-zoo3 writes it (OrderedDict YAML, the final model as <env>.zip)."""
    run = root / "logs" / "ppo" / "ConstrainedArm-v1_1"
    (run / "ConstrainedArm-v1").mkdir(parents=True)
    model.save(run / "ConstrainedArm-v1")
    (run / "ConstrainedArm-v1" / "config.yml").write_text(yaml.dump(OrderedDict(sorted(config.items()))))
    (run / "ConstrainedArm-v1" / "args.yml").write_text(yaml.dump(OrderedDict([("algo", "ppo"), ("env", "ConstrainedArm-v1")])))
    if vecnormalize is not None:
        with open(run / "ConstrainedArm-v1" / "vecnormalize.pkl", "wb") as f:
            pickle.dump(vecnormalize, f)
    return run


def test_an_rl_zoo3_folder_that_normalised_observations_is_read_with_its_statistics(plain_ppo, tmp_path):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    model, _ = plain_ppo
    venv = VecNormalize(make_vec_env("ConstrainedArm-v1", n_envs=1), norm_obs=True, norm_reward=False)
    venv.reset()
    for _ in range(50):
        venv.step(np.zeros((1, 2)))
    run = _zoo_folder(tmp_path, model, {"normalize": {"norm_obs": True}, "env_kwargs": {"scenario": "train"}}, venv)
    obs, context = _observations()
    factory = _load(run)
    expected = model.predict(venv.normalize_obs(obs), deterministic=True)[0]
    np.testing.assert_allclose(factory(context)(obs), expected, atol=1e-4)
    assert factory.provenance["kind"] == "rl-zoo3 PPO model" and factory.tasks == ("circle",)
    assert factory.trained_on == "the circle task's train family"


def test_a_model_of_another_observation_is_refused_with_its_sizes(tmp_path):
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, seed=0, device="cpu")
    model.save(tmp_path / "pendulum")
    _, context = _observations(1)
    with pytest.raises(ValueError, match="maps 3 inputs to 1 actions, and this scenario's arm gives 9 observations for 2 torques"):
        _load(tmp_path / "pendulum.zip")(context)


def test_a_folder_of_nothing_known_is_refused_naming_what_is_read(tmp_path):
    with pytest.raises(ValueError, match="crobot-export .policy.yml and actor.safetensors., an rl-zoo3 log folder"):
        _load(tmp_path)
