"""The PPO recipes: the shipped file trains as written, the first recipe's file still loads, and the
recipe benchmark reads runs, refuses to draw from nothing, and times what it says (issue 23, item 1)."""

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.mark.parametrize("conf", ["agents/hyperparams/ppo.yml", "benchmarks/ppo_8x512.yml"])
def test_a_recipe_file_trains_one_rollout_as_written(tmp_path, conf):
    """Each PPO recipe with its own envs, rollout, minibatches and epochs (short episodes, no
    validation): one rollout and its update."""
    from agents.train import ZOO_KEYS, load_hyperparams, train

    hp = load_hyperparams(ROOT / conf)
    cfg = {"algo": "ppo", "seed": 0, "out": str(tmp_path / "run"), "timesteps": hp["n_envs"] * hp["n_steps"],
           "n_envs": hp["n_envs"], "policy": "MlpPolicy", "env_kwargs": {"scenario": "train", "duration": 0.2},
           "wrapper": {"base": "adaptive_vsc", "scale": 20.0, "feature_scales": None, "filter_time": 0.02},
           "normalize": hp["normalize"], "algo_kwargs": {k: v for k, v in hp.items() if k not in ZOO_KEYS},
           "eval_freq": 10**9, "checkpoint_freq": 10**9, "vec": "batched"}  # fmt: skip
    model = train(cfg, progress=False, argv=[])
    assert model.num_timesteps == cfg["timesteps"] and model.n_epochs == hp["n_epochs"]
    assert model.batch_size == hp["batch_size"] and (tmp_path / "run" / "final_actor.safetensors").is_file()


def test_the_recipe_files_and_the_search_agree():
    """The shipped recipe is the best trial's parameters as docs/residual-rl.md prints them, the
    recipe benchmark's config names both files, and the search's space holds the shipped values."""
    hp = yaml.safe_load((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text())["ConstrainedArm-v1"]
    shipped = {"n_envs": hp["n_envs"], "n_steps": hp["n_steps"], "batch_size": hp["batch_size"], "n_epochs": hp["n_epochs"],
               "gamma": hp["gamma"], "gae_lambda": hp["gae_lambda"], "clip_range": hp["clip_range"],
               "max_grad_norm": hp["max_grad_norm"], "log_std_init": hp["policy_kwargs"]["log_std_init"]}  # fmt: skip
    import optuna
    from tune_ppo_fast import suggest

    trial = optuna.trial.FixedTrial({**shipped, "learning_rate": hp["learning_rate"], "lr_schedule": "constant", "width": 64})
    params = suggest(trial)
    assert {k: params[k] for k in shipped} == shipped and params["learning_rate"] == hp["learning_rate"]
    cfg = yaml.safe_load((ROOT / "benchmarks" / "ppo_recipes.yml").read_text())
    assert "benchmarks/ppo_8x512.yml" in cfg["recipes"]["first"]["args"] and "--conf-file" not in cfg["recipes"]["fast"]["args"]


def _run(folder: Path, rows):
    folder.mkdir(parents=True)
    (folder / "evaluations.csv").write_text("timesteps,cost,tracking_rms_deg,force_rms,torque_rms,chattering,wall_s\n"
                                            + "".join(f"{s},{c},0,0,0,0,{w}\n" for s, c, w in rows))  # fmt: skip
    (folder / "final_actor.safetensors").write_bytes(b"")
    (folder / "training_time.txt").write_text(f"{rows[-1][0]} steps in {rows[-1][2] + 5:.1f} s wall ({rows[-1][0]} total)\n")


def test_the_recipe_benchmark_times_the_best_so_far(tmp_path, capsys):
    import ppo_recipes

    runs = tmp_path / "runs"
    _run(runs / "a" / "seed_0", [(100, 50.0, 10.0), (200, 30.0, 20.0), (300, 40.0, 30.0)])
    _run(runs / "a" / "seed_1", [(100, 45.0, 12.0), (200, 39.0, 24.0), (300, 20.0, 36.0)])
    c = ppo_recipes.read_run(runs / "a" / "seed_0")
    assert c["best"].tolist() == [50.0, 30.0, 30.0]
    assert ppo_recipes.reach_time(c, 38.12) == 20.0 and ppo_recipes.reach_time(c, 10.0) == float("inf")
    assert ppo_recipes.best_within(c, 25.0) == 30.0 and ppo_recipes.best_within(c, 5.0) == float("inf")
    grid = ppo_recipes.on_grid([c], "wall_s", np.array([5.0, 10.0, 25.0, 99.0]))
    assert np.isnan(grid[0, 0]) and grid[0, 1:].tolist() == [50.0, 30.0, 30.0]
    conf = tmp_path / "recipes.yml"
    conf.write_text(yaml.safe_dump({"runs": str(runs), "seeds": "0-1", "recipes": {"a": {"args": "", "label": "A"}}}))
    out = tmp_path / "fig.png"
    assert ppo_recipes.main(["--config", str(conf), "--out", str(out), "--budget", "25"]) == 0
    table = capsys.readouterr().out
    assert "| a | 2 | 20, 36 | 30.0, 39.0 |" in table and table.splitlines()[2].endswith("| 33 | 38 |") and out.stat().st_size > 0
    conf.write_text(yaml.safe_dump({"runs": str(runs), "seeds": "0-1", "recipes": {"a": {"args": ""}, "b": {"args": ""}}}))
    assert ppo_recipes.main(["--config", str(conf), "--out", str(tmp_path / "other.png")]) == 2
    assert "no finished runs of b" in capsys.readouterr().err and not (tmp_path / "other.png").exists()


@pytest.mark.slow
def test_the_search_stops_its_workers_on_sigterm(tmp_path):
    """SIGTERM to the search (kill, a scheduler) ends its worker processes too: they once went on
    training beside the next benchmark."""
    import os
    import signal
    import subprocess
    import time

    cmd = [sys.executable, str(ROOT / "benchmarks" / "tune_ppo_fast.py"), "--trials", "2", "--jobs", "2", "--budget", "1000",
           "--root", str(tmp_path)]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: list[int] = []
    deadline = time.time() + 60
    while time.time() < deadline and len(children) < 2:
        time.sleep(0.5)
        path = f"/proc/{proc.pid}/task/{proc.pid}/children"
        children = [int(c) for c in open(path).read().split()] if os.path.exists(path) else []
    time.sleep(3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err, err[-2000:]
    assert len(children) >= 2
    time.sleep(1)
    assert not [c for c in children if os.path.exists(f"/proc/{c}") and "Z" not in open(f"/proc/{c}/stat").read().split()[2]]


@pytest.mark.parametrize("conf, algo", [("agents/hyperparams/td3.yml", "td3"), ("agents/hyperparams/sac.yml", "sac"),
                                        ("benchmarks/sac_plain_1m.yml", "sac")])  # fmt: skip
def test_the_tuned_off_policy_files_train_as_written(tmp_path, conf, algo):
    """The tuned SAC and TD3 files (docs/offpolicy-search.md) with their own envs, updates per step,
    batch, network and exploration (TD3's rl-zoo3 noise_type and noise_std become SB3's
    action_noise), for a few hundred transitions past learning_starts."""
    from agents.train import ZOO_KEYS, load_hyperparams, train

    hp = load_hyperparams(ROOT / conf)
    kw = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    kw["learning_starts"] = 64
    wrapper = hp["env_wrapper"][0]["agents.residual.ResidualWrapper"]
    cfg = {"algo": algo, "seed": 0, "out": str(tmp_path / "run"), "timesteps": 64 + 16 * hp["n_envs"], "n_envs": hp["n_envs"],
           "policy": "MlpPolicy", "env_kwargs": {"scenario": "train", "duration": 0.2},
           "wrapper": {"base": wrapper["base"], "scale": wrapper["scale"], "feature_scales": None, "filter_time": 0.02},
           "normalize": hp["normalize"], "algo_kwargs": kw, "eval_freq": 10**9, "checkpoint_freq": 10**9, "vec": "batched"}  # fmt: skip
    model = train(cfg, progress=False, argv=[])
    assert model.batch_size == hp["batch_size"] and model.gradient_steps == hp["gradient_steps"]
    if algo == "td3":  # SB3 wraps the noise in a VecNoise, one per env
        from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

        noise = model.action_noise
        assert isinstance(noise, VectorizedActionNoise) and isinstance(noise.base_noise, NormalActionNoise)
        assert np.allclose(noise.base_noise._sigma, hp["noise_std"])
    assert (tmp_path / "run" / "final_actor.safetensors").is_file()


@pytest.mark.parametrize("hp, message", [({"noise_type": "pink", "noise_std": 0.1}, "noise_type must be normal or ornstein-uhlenbeck"),
                                         ({"noise_type": "normal", "noise_std": -1}, "noise_std must be a positive number"),
                                         ({"noise_std": 0.2}, "noise_std needs noise_type")])  # fmt: skip
def test_a_bad_noise_is_refused(hp, message):
    from agents.train import action_noise

    with pytest.raises(ValueError, match=message):
        action_noise(hp, 2, "td3.yml")


def test_the_off_policy_search_space_prices_its_updates():
    """benchmarks/tune_offpolicy.py's samplers stay in the space its docstring states."""
    import optuna
    import tune_offpolicy

    for sampler in (tune_offpolicy.sample_sac, tune_offpolicy.sample_td3):
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
        for _ in range(20):
            params = sampler(study.ask(), 2, 8, {})
            assert params["policy_kwargs"]["net_arch"] in ([64, 64], [256, 256])
            assert params["train_freq"] == 1 and params["gradient_steps"] in (1, 2) and 64 <= params["batch_size"] <= 512
