"""Residual RL: the wrapper, tiny learn() runs, checkpoints and resume, shipped policies."""

import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import preload  # rl-zoo3's command lines run in a process forked with it loaded (tests/preload.py)
import pytest
import yaml

import crobot_gym  # noqa: F401
from agents.residual import FEATURE_NAMES, MAX_SCALE, ResidualPolicy, ResidualWrapper, residual_features
from baselines import CONTROLLERS

ROOT = Path(__file__).resolve().parents[1]


class ZeroModel:
    def predict(self, obs, deterministic=True):
        return np.zeros(np.shape(obs)[:-1] + (2,), dtype=np.float32), None


class _Fixed:
    """A residual model that always asks for ``value`` of the full residual, and records the
    features and the ``deterministic`` flag it was last called with (False unless passed)."""

    def __init__(self, value=1.0):
        self.value = value

    def predict(self, feats, deterministic=False):
        self.feats, self.deterministic = np.array(feats), deterministic
        return np.full(np.shape(feats)[:-1] + (2,), self.value), None


@pytest.mark.parametrize("base", ["adaptive_vsc", "computed_torque"])
def test_zero_residual_reproduces_the_base_exactly(base):
    ref_env = gym.make("ConstrainedArm-v1", scenario="medium")
    ctrl = CONTROLLERS[base](ref_env.unwrapped.control_context)
    obs, _ = ref_env.reset(seed=3)
    ctrl.reset()
    env = ResidualWrapper(gym.make("ConstrainedArm-v1", scenario="medium"), base=base, scale=20.0)
    env.reset(seed=3)
    for _ in range(300):
        u = ctrl(obs)
        obs, r, *_, info = ref_env.step(u)
        _, r2, *_, info2 = env.step(np.zeros(2))
        assert np.array_equal(info2["torque"], info["torque"]) and r2 == r
    # ... and so does the evaluation-time policy
    from crobot_gym.evaluation import evaluate

    a = evaluate([base], ["medium"], [3], env_kwargs={"duration": 0.3}).records[0]
    b = evaluate({base: lambda c: ResidualPolicy(ZeroModel(), c, base, 20.0)}, ["medium"], [3], env_kwargs={"duration": 0.3}).records[0]
    for k in ("cost", "tracking_rms_deg", "force_rms", "torque_rms"):
        assert a[k] == b[k]


def test_residual_scale_bound_holds():
    env = ResidualWrapper(gym.make("ConstrainedArm-v1"), base="adaptive_vsc", scale=(7.0, 3.0))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        _, _, te, tr, info = env.step(rng.uniform(-5, 5, 2))  # far outside [-1, 1]: clipped
        assert np.all(np.abs(info["residual_torque"]) <= np.array([7.0, 3.0]) + 1e-12)
        if te or tr:
            break
    with pytest.raises(ValueError, match="residual scale must be a number or two numbers in"):
        ResidualWrapper(gym.make("ConstrainedArm-v1"), scale=MAX_SCALE + 1)


def test_features_are_normalised_and_time_free():
    assert not any("t" == n or "time" in n for n in FEATURE_NAMES)
    env = ResidualWrapper(gym.make("ConstrainedArm-v1", scenario="hard"), base="computed_torque")
    from stable_baselines3.common.env_checker import check_env

    check_env(env, warn=False)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (len(FEATURE_NAMES),)
    f = residual_features(np.array([0.1, 1.4, 0, 0, 12.0, 0.0, 0, 0, 10.0]), np.array([1e3, 0.0]),
                          np.array([5.0, 0.0]), np.array([20.0, 20.0]))  # fmt: skip
    assert f[0] == pytest.approx(2.0) and f[2] == pytest.approx(1.0) and f[9] == 10.0  # clipped
    assert f[11] == pytest.approx(0.25)


def test_residual_filter_is_first_order():
    env = ResidualWrapper(gym.make("ConstrainedArm-v1"), base="adaptive_vsc", scale=10.0, filter_time=0.01)
    env.reset(seed=0)
    a = 1 - np.exp(-0.002 / 0.01)
    for k in range(10):
        *_, info = env.step(np.array([1.0, -0.5]))
        np.testing.assert_allclose(info["residual_torque"], np.array([10.0, -5.0]) * (1 - (1 - a) ** (k + 1)), atol=1e-12)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
@pytest.mark.parametrize("base", ["adaptive_vsc", "computed_torque", "none"])
def test_tiny_learn_each_algo_and_base(tmp_path, algo, base):
    from agents.train import load_hyperparams, train

    hp = load_hyperparams(ROOT / "agents" / "hyperparams" / f"{algo}.yml")
    kw = {k: v for k, v in hp.items() if k not in ("n_envs", "n_timesteps", "policy", "env_wrapper", "normalize", "env_kwargs")}
    kw.update({"n_steps": 64, "batch_size": 64, "n_epochs": 1} if algo == "ppo" else {"learning_starts": 50, "batch_size": 32})
    # off-policy: 50 steps of updates after learning_starts (SAC's file makes 2 updates a step)
    cfg = {"algo": algo, "seed": 0, "out": str(tmp_path / "run"), "timesteps": 100 if algo != "ppo" else 256,
           "n_envs": 2 if algo == "ppo" else 1, "policy": "MlpPolicy",
           "env_kwargs": {"scenario": "train", "duration": 0.2},
           "wrapper": {"base": None if base == "none" else base, "scale": 20.0, "feature_scales": None, "filter_time": 0.02},
           "normalize": {"norm_obs": False, "norm_reward": True}, "algo_kwargs": kw,
           "eval_freq": 10**9, "checkpoint_freq": 10**9}  # fmt: skip
    model = train(cfg, progress=False, argv=[])
    assert model.num_timesteps >= cfg["timesteps"] and model._n_updates > 0  # SB3's count of gradient steps
    assert (tmp_path / "run" / "final_model.zip").is_file() and (tmp_path / "run" / "config.yml").is_file()


def _small_cfg(tmp_path, timesteps):
    from agents.train import load_hyperparams

    hp = load_hyperparams(ROOT / "agents" / "hyperparams" / "ppo.yml")
    kw = {k: v for k, v in hp.items() if k not in ("n_envs", "n_timesteps", "policy", "env_wrapper", "normalize", "env_kwargs")}
    kw.update(n_steps=64, batch_size=64, n_epochs=1)
    return {"algo": "ppo", "seed": 1, "out": str(tmp_path / "run"), "timesteps": timesteps, "n_envs": 2,
            "policy": "MlpPolicy", "env_kwargs": {"scenario": "train", "duration": 0.2},
            "wrapper": {"base": "adaptive_vsc", "scale": 20.0, "feature_scales": None},
            "normalize": {"norm_obs": False, "norm_reward": True}, "algo_kwargs": kw,
            "eval_freq": 128, "checkpoint_freq": 128}  # fmt: skip


def test_files_of_the_v0_ids_still_read_as_their_env(tmp_path):
    """A hyperparameter file keyed by a -v0 id (warned, read as its -v1) and a model trained on a
    -v0 id (its task is the id's) still work: the -v0 ids are the same envs."""
    from agents.sb3_models import _env_task
    from agents.train import load_hyperparams

    assert [_env_task(i) for i in ("ConstrainedArmWall-v0", "ConstrainedArmWall-v1", "ConstrainedArm-v0", "X-v0")] == [
        "wall", "wall", "circle", None]  # fmt: skip
    old = tmp_path / "ppo.yml"
    old.write_text((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text().replace("ConstrainedArm-v1:", "ConstrainedArm-v0:"))
    with pytest.warns(UserWarning, match="keyed by the deprecated ConstrainedArm-v0; read as ConstrainedArm-v1"):
        assert load_hyperparams(old) == load_hyperparams(ROOT / "agents" / "hyperparams" / "ppo.yml")


def test_checkpoint_resume_and_evaluation_callback(tmp_path):
    from agents.train import train

    cfg = _small_cfg(tmp_path, 256)
    train(cfg, progress=False, argv=[])
    run = tmp_path / "run"
    assert sorted(p.name for p in (run / "checkpoints").glob("model_*_steps.zip"))
    lines = (run / "evaluations.csv").read_text().splitlines()
    assert lines[0].startswith("timesteps,cost,tracking_rms_deg") and len(lines) >= 3
    assert (run / "best_model.zip").is_file() and list((run / "tb").rglob("events.out.tfevents*"))
    cfg["timesteps"] = 512
    model = train(cfg, resume=True, progress=False, argv=["--resume", str(run)])
    assert model.num_timesteps == 512  # continued from 256, not restarted
    assert (run / "command.txt").read_text().count("crobot-train") == 2


def test_ctrl_c_saves_the_model(tmp_path, monkeypatch):
    from stable_baselines3 import PPO

    from agents.train import train

    def interrupt(self, *a, **k):
        self.num_timesteps = 64
        raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "learn", interrupt)
    with pytest.raises(SystemExit) as exc:
        train(_small_cfg(tmp_path, 256), progress=False, argv=[])
    assert exc.value.code == 130 and (tmp_path / "run" / "interrupted.zip").is_file()


@pytest.mark.slow
def test_an_interrupted_sac_run_keeps_its_replay_buffer_and_resumes_with_it(tmp_path, monkeypatch):
    from stable_baselines3 import SAC

    from agents.train import train

    cfg = {**_small_cfg(tmp_path, 256), "algo": "sac",
           "algo_kwargs": {"learning_starts": 16, "batch_size": 16, "buffer_size": 1000, "train_freq": 1}}  # fmt: skip
    real_learn = SAC.learn

    def interrupt(self, total_timesteps, *a, **k):
        real_learn(self, 64, *a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(SAC, "learn", interrupt)
    with pytest.raises(SystemExit):
        train(cfg, progress=False, argv=[])
    buf = tmp_path / "run" / "interrupted_replay_buffer.pkl"
    assert buf.is_file()
    monkeypatch.setattr(SAC, "learn", real_learn)
    model = train(cfg, resume=True, progress=False, argv=[])
    assert model.replay_buffer.size() >= 64  # the interrupted run's transitions came back


def test_trained_run_evaluates_with_crobot_eval(tmp_path, capsys):
    from agents.train import train
    from crobot_gym.cli import main

    train(_small_cfg(tmp_path, 128), progress=False, argv=[])
    assert main(["--policy", str(tmp_path / "run"), "-c", "adaptive_vsc", "--duration", "0.2", "--no-progress",
                 "--no-figures", "--out", str(tmp_path / "eval")]) == 0  # fmt: skip
    # the row says which file and how many steps (the validation's best, or the final model's)
    out = capsys.readouterr().out
    assert "| paper | run/best_actor@" in out, out
    assert main(["--policy", str(tmp_path / "nothing"), "--no-progress"]) == 2


def test_a_policy_row_never_takes_a_shipped_name_unless_it_is_the_shipped_file(tmp_path):
    """A half-trained run in a folder named like a shipped policy is named by folder, file and
    steps; the shipped folder itself keeps its registered name; two alike get two rows."""
    import shutil

    from agents.actor import MlpActor
    from agents.policies import SHIPPED_DIR
    from crobot_gym.evaluation import load_policy_path

    run = tmp_path / "residual_adaptive_vsc"
    run.mkdir()
    shutil.copy(SHIPPED_DIR / "residual_adaptive_vsc" / "residual.yml", run)
    actor = MlpActor.load(SHIPPED_DIR / "residual_adaptive_vsc" / "actor.safetensors")
    actor.steps = 150_000
    actor.save(run / "best_actor.safetensors")
    assert load_policy_path(str(run))[0] == "residual_adaptive_vsc/best_actor@150k"
    assert MlpActor.load(run / "best_actor.safetensors").steps == 150_000
    actor.steps = None  # a file without the step count (the first release's)
    actor.save(run / "best_actor.safetensors")
    assert load_policy_path(str(run))[0] == "residual_adaptive_vsc/best_actor"
    assert load_policy_path(str(SHIPPED_DIR / "residual_adaptive_vsc"))[0] == "residual_adaptive_vsc"

    from crobot_gym.cli import main

    assert main(["--policy", str(run), "--policy", str(run), "--duration", "0.05", "--no-progress", "--no-figures",
                 "--out", str(tmp_path / "o")]) == 0  # fmt: skip
    import json

    names = {r["controller"] for r in json.loads((tmp_path / "o" / "metrics.json").read_text())}
    assert names == {"residual_adaptive_vsc/best_actor", "residual_adaptive_vsc/best_actor#2"}


SHIPPED = ["residual_adaptive_vsc", "residual_computed_torque", "residual_regressor_adaptive_observer", "residual_wall_adaptive_vsc"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_loads_and_evaluates(name):
    from crobot_gym.evaluation import evaluate

    folder = ROOT / "agents" / "shipped" / name
    cfg = yaml.safe_load((folder / "residual.yml").read_text())
    assert {"algo", "base", "scale", "command", "training_time"} <= set(cfg)
    assert (folder / "actor.safetensors").stat().st_size < 1_000_000 and not (folder / "model.zip").exists()
    task = "" if cfg["task"] == "circle" else f"{cfg['task']}:"
    rec = evaluate([name], [f"{task}test_medium"], [0], env_kwargs={"duration": 0.5}).records[0]  # on its own task
    assert rec["steps"] == 250 and np.isfinite(rec["cost"])


@pytest.mark.slow
def test_rl_zoo3_trains_with_the_project_hyperparameter_file(tmp_path):
    """The documented command (docs/residual-rl.md) as written, plus a small budget. No --seed:
    rl-zoo3 then draws one up to 2**32, which every scenario and family must take."""
    pytest.importorskip("rl_zoo3")
    import shlex

    doc = (ROOT / "docs" / "residual-rl.md").read_text()
    documented = " ".join(re.search(r"`(python -m rl_zoo3\.train[^`]*)`", doc).group(1).split())
    assert documented == ("python -m rl_zoo3.train --algo ppo --env ConstrainedArm-v1 --gym-packages crobot_gym "
                          "--conf-file agents/hyperparams/ppo.yml")  # fmt: skip
    cmd = [sys.executable, *shlex.split(documented)[1:],
           "-n", "512", "-f", str(tmp_path), "--eval-freq", "-1",
           "--hyperparams", "n_envs:1", "n_steps:256", "batch_size:64", "n_epochs:1"]  # fmt: skip
    cmd[cmd.index("agents/hyperparams/ppo.yml")] = str(ROOT / "agents" / "hyperparams" / "ppo.yml")
    res = preload.run(["python", *cmd[1:]], tmp_path, {**os.environ, "CUDA_VISIBLE_DEVICES": ""}, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    (model,) = tmp_path.rglob("ConstrainedArm-v1.zip")
    # crobot-eval scores the log folder as it is: a residual on adaptive_vsc, trained on the train family
    from agents.policies import load_policy_factory
    from crobot_gym.evaluation import evaluate

    factory = load_policy_factory(str(model.parent), trust_pickle=True)
    assert factory.provenance["kind"] == "rl-zoo3 residual PPO on adaptive_vsc" and factory.provenance["steps"] == 512
    assert factory.tasks == ("circle",) and factory.trained_on == "the circle task's train family"
    rec = evaluate({"zoo": factory}, ["test_medium"], [0], env_kwargs={"duration": 0.3}).records[0]
    assert rec["steps"] > 0 and np.isfinite(rec["cost"])


@pytest.mark.slow
@pytest.mark.parametrize("algo, entry", [("sac", "rl_zoo3"), ("td3", "rl_zoo3"), ("sac", "cost-aware")])  # PPO: ppo-search.md
def test_rl_zoo3s_hyperparameter_search_runs_on_the_project_files(tmp_path, algo, entry):
    """rl-zoo3's Optuna search (``-optimize``, TPE sampler, median pruner), the search the tuning
    of SAC and TD3 runs, on each project hyperparameter file: one short trial, which rl-zoo3 scores
    on an evaluation episode and reports."""
    pytest.importorskip("rl_zoo3")
    small = ["learning_starts:100"]
    head = ["-m", "rl_zoo3.train"] if entry == "rl_zoo3" else [str(ROOT / "benchmarks" / "tune_offpolicy.py")]  # docs/offpolicy-search.md
    cmd = [sys.executable, *head, "--algo", algo, "--env", "ConstrainedArm-v1", "--gym-packages", "crobot_gym",
           "--conf-file", str(ROOT / "agents" / "hyperparams" / f"{algo}.yml"), "-optimize", "--n-trials", "1",
           "--n-timesteps", "300", "--n-jobs", "1", "--sampler", "tpe", "--pruner", "median", "--eval-episodes", "1",
           "--n-evaluations", "1", "-f", str(tmp_path), "--hyperparams", *small]  # fmt: skip
    res = preload.run(["python", *cmd[1:]], tmp_path, {**os.environ, "CUDA_VISIBLE_DEVICES": ""}, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Number of finished trials:  1" in res.stdout and list(tmp_path.rglob("report_ConstrainedArm-v1_1-trials-300-tpe-median_*"))


def test_batched_and_dummy_training_paths_learn_the_same_policy(tmp_path):
    """Same configuration, seed and steps: ResidualVecEnv and DummyVecEnv feed PPO the same
    observations and rewards, so the trained actors agree (to float32 rounding of the features)."""
    from agents.actor import MlpActor
    from agents.train import train

    actors = {}
    for vec in ("batched", "dummy"):
        cfg = {**_small_cfg(tmp_path / vec, 256), "vec": vec}
        actors[vec] = MlpActor.from_sb3(train(cfg, progress=False, argv=[]))
    x = np.random.default_rng(0).uniform(-2, 2, (50, len(FEATURE_NAMES)))
    np.testing.assert_allclose(actors["batched"](x), actors["dummy"](x), atol=1e-5)
    assert (tmp_path / "batched" / "run" / "final_actor.safetensors").is_file()


def test_batched_training_refuses_mujoco(tmp_path):
    from agents.train import make_env

    cfg = {**_small_cfg(tmp_path, 64), "vec": "batched"}
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "backend": "mujoco"}
    with pytest.raises(ValueError, match="--vec dummy"):
        make_env(cfg, 2, 0)


def test_validation_runs_the_trained_task(tmp_path):
    """MetricsEvalCallback evaluates with the training env_kwargs (here a 0.2 s episode): the
    validation episodes have the training episodes' length."""
    from agents.train import train

    train(_small_cfg(tmp_path, 128), progress=False, argv=[])
    lines = (tmp_path / "run" / "evaluations.csv").read_text().splitlines()
    from crobot_gym.evaluation import evaluate, load_policy_path

    name, factory = load_policy_path(str(tmp_path / "run"))
    rec = evaluate({name: factory}, ["train_nominal"], [0], env_kwargs={"duration": 0.2}).records[0]
    assert rec["steps"] == 100 and len(lines) >= 2
    cost = float(lines[1].split(",")[1])
    assert cost < 50  # a 0.2 s episode's cost; the 5 s validation of the old callback cost hundreds


class _Plant:
    """Unpickling this writes a marker file: what a malicious model zip could do."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_planted_zip_runs_nothing_without_trust_pickle(tmp_path, capsys):
    import pickle
    import zipfile

    from crobot_gym.cli import main

    marker = tmp_path / "pwned"
    run = tmp_path / "planted"
    run.mkdir()
    (run / "residual.yml").write_text("algo: ppo\nbase: adaptive_vsc\nscale: 20.0\n")
    with zipfile.ZipFile(run / "model.zip", "w") as z:
        z.writestr("data.pkl", pickle.dumps(_Plant(str(marker))))
    assert main(["--policy", str(run), "--no-progress", "--no-figures", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "--trust-pickle" in err and "run any code" in err and not marker.exists()
    from agents.train import main as train_main

    assert train_main(["--resume", str(run)]) == 2 and not marker.exists()
    assert "--trust-pickle" in capsys.readouterr().err


def _trained_run(tmp_path, steps=256):
    from agents.train import train

    cfg = _small_cfg(tmp_path, steps)
    train(cfg, progress=False, argv=[])
    return Path(cfg["out"])


def test_resume_continues_in_the_folder_given_and_keeps_the_best_model(tmp_path, capsys):
    import shutil

    from agents.train import main

    run = _trained_run(tmp_path)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    original = (run / "final_model.zip").read_bytes()
    # the copy's record says its best cost was 0: no later validation may replace that model
    csv = copy / "evaluations.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0], "1," + ",".join(["0"] * (lines[0].count(",")))] + lines[1:]) + "\n")
    best = (copy / "best_model.zip").read_bytes()
    assert main(["--resume", str(copy), "--timesteps", "512", "--trust-pickle", "--no-progress"]) == 0
    assert (run / "final_model.zip").read_bytes() == original  # the original run is untouched
    assert (copy / "best_model.zip").read_bytes() == best
    assert "512 total" in (copy / "training_time.txt").read_text().splitlines()[-1]
    assert main(["--resume", str(copy), "--base", "computed_torque", "--trust-pickle"]) == 2
    assert "--base" in capsys.readouterr().err


def test_resume_falls_back_from_a_corrupt_checkpoint(tmp_path, capsys):
    import os as _os

    from agents.train import main

    run = _trained_run(tmp_path)
    newest = run / "interrupted.zip"
    newest.write_bytes(b"not a zip")  # the newest file of the run, and corrupt
    _os.utime(newest)
    assert main(["--resume", str(run), "--timesteps", "384", "--trust-pickle", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "interrupted.zip does not load" in err and "resuming" in err


def test_a_fresh_run_into_a_used_folder_needs_force(tmp_path, capsys):
    from agents.train import main

    run = _trained_run(tmp_path)
    args = ["--algo", "ppo", "--timesteps", "64", "--n-envs", "2", "--out", str(run), "--no-progress",
            "--eval-freq", "1000000", "--checkpoint-freq", "1000000"]  # fmt: skip
    assert main(args) == 2 and "--force" in capsys.readouterr().err
    assert (run / "best_model.zip").is_file()
    (run / "best_model.zip").write_bytes(b"stale")
    assert main([*args, "--force"]) == 0
    assert (run / "best_model.zip").read_bytes() != b"stale"  # the old best model did not survive


@pytest.mark.parametrize("extra, match", [
    ("learning_rat: 0.001", "unknown PPO argument"), ("n_epochs: many", "n_epochs must be a number"),
    ("learning_rate: 1e-3", "learning_rate is the string '1e-3': YAML reads a number like 1e-3 without a decimal point as "
                            "text; write it as !!float 1e-3 or 0.001."),
    ("learning_rate: exp_1e-3", "learning_rate takes a number or rl-zoo3's linear schedule 'lin_<positive number>' "
                                "(e.g. lin_1e-3), got 'exp_1e-3'."),
    ("clip_range: lin_-0.2", "clip_range takes a number or rl-zoo3's linear schedule"),
])  # fmt: skip
def test_bad_hyperparameter_files_exit_2(tmp_path, capsys, extra, match):
    from agents.train import main

    conf = tmp_path / "ppo.yml"
    conf.write_text((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text() + f"  {extra}\n")
    args = ["--conf-file", str(conf), "--timesteps", "64", "--n-envs", "2", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main(args) == 2
    assert match in capsys.readouterr().err


@pytest.mark.slow
def test_sigterm_saves_the_model_like_ctrl_c(tmp_path):
    import signal
    import time as _time

    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "agents.train", "--algo", "ppo", "--timesteps", "10000000", "--n-envs", "2",
           "--out", str(run), "--no-progress", "--eval-freq", "100000000", "--checkpoint-freq", "100000000"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    deadline = _time.time() + 60
    while _time.time() < deadline and not (run / "tb").exists():
        _time.sleep(0.2)
    _time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert (run / "interrupted.zip").is_file() and (run / "vecnormalize.pkl").is_file()


@pytest.mark.parametrize("args", [["--timesteps", "0"], ["--n-envs", "0"], ["--scale", "500"], ["--eval-freq", "-1"],
                                  ["--threads", "0"]])
def test_bad_training_arguments_exit_2(tmp_path, capsys, args):
    from agents.train import main

    assert main([*args, "--out", str(tmp_path / "run")]) == 2
    assert "crobot-train:" in capsys.readouterr().err and not (tmp_path / "run").exists()


def test_linear_schedules_are_rl_zoo3s_and_threads_are_recorded(tmp_path):
    """``lin_<x>`` is parsed (never evaluated) into SB3's linear schedule from x to 0, as rl-zoo3
    reads it; the run's torch threads are in config.yml and a resume may change them."""
    from agents.train import main, parse_schedule

    sched = parse_schedule("learning_rate", "lin_1e-3")
    assert sched(1.0) == pytest.approx(1e-3) and sched(0.25) == pytest.approx(2.5e-4) and sched(0.0) == 0.0
    assert parse_schedule("learning_rate", 3e-4) == 3e-4 and parse_schedule("n_epochs", "lin_3") == "lin_3"
    from rl_zoo3.utils import linear_schedule

    assert linear_schedule(1e-3)(0.25) == pytest.approx(sched(0.25))  # the same schedule as rl-zoo3's
    conf = tmp_path / "ppo.yml"
    hp = yaml.safe_load((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text())
    hp["ConstrainedArm-v1"].update(n_steps=32, batch_size=64, learning_rate="lin_3e-4",
                                   env_kwargs={"scenario": "train", "duration": 0.2})  # short validations
    conf.write_text(yaml.safe_dump(hp))
    run = tmp_path / "run"
    args = ["--conf-file", str(conf), "--timesteps", "128", "--n-envs", "2", "--out", str(run), "--no-progress",
            "--threads", "2", "--eval-freq", "64"]  # fmt: skip
    assert main(args) == 0
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["threads"] == 2 and cfg["algo_kwargs"]["learning_rate"] == "lin_3e-4"
    header, *rows = (run / "evaluations.csv").read_text().splitlines()
    assert header.endswith(",wall_s") and len(rows) >= 2
    walls = [float(r.split(",")[-1]) for r in rows]
    assert 0 < walls[0] <= walls[-1]
    assert len(rows) == 2  # 64-step rollouts of 2 envs, a validation after each
    assert main(["--resume", str(run), "--timesteps", "256", "--threads", "1", "--trust-pickle", "--no-progress"]) == 0
    assert yaml.safe_load((run / "config.yml").read_text())["threads"] == 1
    more = [float(r.split(",")[-1]) for r in (run / "evaluations.csv").read_text().splitlines()[1:]]
    assert len(more) > len(walls) and more[len(walls)] >= walls[-1]  # the resumed run's clock goes on from its record


def test_parse_seeds_takes_ranges_and_lists_and_refuses_the_rest():
    from agents.train import parse_seeds

    assert parse_seeds("0-4") == [0, 1, 2, 3, 4] and parse_seeds("0,3,7") == [0, 3, 7] and parse_seeds("0-1,9") == [0, 1, 9]
    for bad in ("", "a", "3-1", "1,1", "-2"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)


def test_a_seed_sweep_trains_each_seed_and_continues_where_it_stopped(tmp_path, capsys):
    """Two seeds into OUT/seed_<s>/ with their own seeds; the same sweep again skips them; a
    partial seed needs --trust-pickle to resume (or --force to start over)."""
    from agents.actor import MlpActor
    from agents.train import train_seeds

    cfg = {**_small_cfg(tmp_path, 64), "out": str(tmp_path / "sweep"), "eval_freq": 10**9, "checkpoint_freq": 10**9}
    runs = train_seeds(cfg, [0, 1], progress=False)
    assert [Path(r).name for r in runs] == ["seed_0", "seed_1"]
    seeds = [yaml.safe_load((Path(r) / "config.yml").read_text())["seed"] for r in runs]
    assert seeds == [0, 1]
    a0, a1 = (MlpActor.load(Path(r) / "final_actor.safetensors") for r in runs)
    assert not np.allclose(a0.weights[0], a1.weights[0])  # different seeds, different networks
    capsys.readouterr()
    train_seeds(cfg, [0, 1], progress=False)
    assert capsys.readouterr().err.count("is finished, skipped") == 2
    partial = tmp_path / "sweep" / "seed_2"
    partial.mkdir()
    (partial / "interrupted.zip").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="--trust-pickle"):
        train_seeds(cfg, [2], progress=False)
    capsys.readouterr()
    stopped = tmp_path / "sweep" / "seed_3"  # killed before its first checkpoint: a log, no model
    (stopped / "checkpoints").mkdir(parents=True)
    (stopped / "evaluations.csv").write_text("timesteps,cost\n")
    train_seeds(cfg, [3], progress=False)  # no --trust-pickle needed: it loads nothing
    assert "nothing to resume: starting it over" in capsys.readouterr().err
    assert (stopped / "final_actor.safetensors").is_file()


def test_a_sweep_skips_a_seed_that_another_sweep_finished_after_it_was_planned(tmp_path, capsys):
    """Two sweeps sharing an out folder: a seed finished by the other one while this one was
    planned (not started) is skipped, not trained again over it (this happened: the study's
    seed 3 was trained twice)."""
    from agents import train as tr

    cfg = {**_small_cfg(tmp_path, 64), "out": str(tmp_path / "sweep"), "eval_freq": 10**9, "checkpoint_freq": 10**9}
    c = tr.seed_configs(cfg, [5])[0]
    Path(c["out"]).mkdir(parents=True)
    (Path(c["out"]) / "final_actor.safetensors").write_bytes(b"finished by the other sweep")
    assert tr._train_one(c, False, False, 0, None) == c["out"]
    assert "finished meanwhile" in capsys.readouterr().err
    assert (Path(c["out"]) / "final_actor.safetensors").read_bytes() == b"finished by the other sweep"


def test_crobot_train_seeds_refuses_flags_it_replaces(capsys):
    from agents.train import main

    assert main(["--seeds", "0-1", "--seed", "3"]) == 2 and "replaces --seed" in capsys.readouterr().err
    assert main(["--workers", "2"]) == 2 and "give --seeds" in capsys.readouterr().err


@pytest.mark.slow
def test_a_seed_sweep_runs_on_ray(tmp_path):
    pytest.importorskip("ray")
    from agents.train import train_seeds

    cfg = {**_small_cfg(tmp_path, 64), "out": str(tmp_path / "sweep"), "eval_freq": 10**9, "checkpoint_freq": 10**9}
    runs = train_seeds(cfg, [3, 4], ray_address="local", workers=2, progress=False)
    assert all((Path(r) / "final_actor.safetensors").is_file() for r in runs)


def test_the_residual_wrapper_applies_base_plus_the_filtered_residual():
    """A constant action a: the torque that reaches the arm is the base's plus
    r_k = r_{k-1} + alpha (scale a - r_{k-1}), alpha = 1 - exp(-dt / 20 ms), and the wrapper's
    spaces, features and info say so (the wrapper itself, not compared with another wrapper)."""
    import math

    import gymnasium as gym

    from agents.residual import FEATURE_CLIP, FEATURE_NAMES, FeatureScales, ResidualWrapper, residual_features
    from baselines import adaptive_vsc

    env = ResidualWrapper(gym.make("ConstrainedArm-v1", scenario="easy"), base="adaptive_vsc", scale=(10.0, 5.0),
                          feature_scales={"torque": 50.0})  # fmt: skip
    assert env.base_name == "adaptive_vsc" and env.filter_time == 0.02
    assert env.feature_scales == FeatureScales(torque=50.0)
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    assert env.observation_space.shape == (len(FEATURE_NAMES),) and env.observation_space.dtype == np.float32
    assert np.all(env.observation_space.high == FEATURE_CLIP)
    feats, _ = env.reset(seed=3, options=None)
    raw = env.unwrapped._obs
    base = adaptive_vsc(env.unwrapped.control_context)
    base.reset()
    np.testing.assert_allclose(feats, residual_features(raw, base(raw), np.zeros(2), env.scale, env.feature_scales))
    alpha = 1.0 - math.exp(-0.002 / 0.02)
    a = np.array([1.0, -0.5], dtype=np.float32)
    r = np.zeros(2)
    for _ in range(5):
        u_base = base(env.unwrapped._obs)
        _, _, _, _, info = env.step(a)
        r = r + alpha * (np.array([10.0, -2.5]) - r)
        np.testing.assert_allclose(info["residual_torque"], r, rtol=1e-12)
        np.testing.assert_allclose(info["base_torque"], u_base, rtol=1e-12)
        np.testing.assert_allclose(info["torque_command"], u_base + r, rtol=1e-12)  # base plus residual, not minus


def test_the_gate_shrinks_the_residual_where_the_base_is_right():
    """ResidualGate: g = min(1, max(|e_m| / angle, |e_lambda| / force)); zero errors apply no
    residual at all (the base's torque exactly), errors past a threshold the residual in full,
    and the bound |u - u_base| <= scale holds through the gate."""
    from agents.residual import ResidualGate, ResidualPolicy

    gate = ResidualGate(angle_deg=0.5, force=0.5)
    obs = np.zeros((4, 9))
    obs[:, 8] = 10.0
    obs[:, 4] = [10.0, 10.0, 10.25, 12.0]  # force errors 0, 0, 0.25, 2
    obs[:, 0] = [0.0, np.radians(0.25), 0.0, 0.0]  # tracking errors 0, 0.25 deg, 0, 0
    assert gate(obs)[:, 0].tolist() == pytest.approx([0.0, 0.5, 0.5, 1.0])
    for bad in ({"angle_deg": 0.0}, {"force": -1.0}, {"angle_deg": float("nan")}, {"force": True}):
        with pytest.raises(ValueError, match="ResidualGate"):
            ResidualGate(**bad)

    env = gym.make("ConstrainedArm-v1")
    ctx = env.unwrapped.control_context
    o, _ = env.reset(seed=0)
    pol = ResidualPolicy(_Fixed(), ctx, "computed_torque", 20.0, filter_time=0.0, gate={"angle_deg": 0.5, "force": 0.5})
    base = CONTROLLERS["computed_torque"](ctx)
    on_ref = o.copy()
    on_ref[4] = on_ref[8]  # no force error, no tracking error: the base alone
    np.testing.assert_array_equal(pol(on_ref), base(on_ref))
    far = o.copy()
    far[0] += np.radians(5.0)
    base.reset()
    assert np.abs(pol(far) - base(far)).max() == pytest.approx(20.0)


def test_crobot_train_records_the_gate_and_evaluation_applies_it(tmp_path, capsys):
    from agents.train import main as train_main

    assert train_main(["--gate", "0.5", "--out", str(tmp_path / "x")]) == 2
    assert "--gate takes DEG,FORCE" in capsys.readouterr().err
    run = tmp_path / "g"
    assert train_main(["--algo", "ppo", "--timesteps", "1024", "--n-envs", "2", "--gate", "0.5,0.5", "--eval-freq", "100000",
                       "--out", str(run), "--no-progress", "--scenario", "paper"]) == 0  # fmt: skip
    import yaml

    assert yaml.safe_load((run / "residual.yml").read_text())["gate"] == {"angle_deg": 0.5, "force": 0.5}
    from agents.policies import build_policy

    env = gym.make("ConstrainedArm-v1")
    assert build_policy(str(run), env.unwrapped.control_context).gate.angle_deg == 0.5


@pytest.mark.parametrize("scenario", ["paper", "test_nominal", "wall:test_nominal", "offset_circle:paper"])
def test_the_observer_gate_makes_the_policy_its_base_where_the_model_is_right(scenario):
    """ObserverGate: on a plant the nominal model describes, the one-step innovations are zero
    whatever the residual does, so a policy asking for the full residual at every step gives its
    base's episode exactly (records equal)."""
    from agents.residual import ResidualPolicy
    from crobot_gym.evaluation import evaluate

    gate = {"kind": "observer", "accel": 0.3, "force": 0.3}
    make = lambda ctx: ResidualPolicy(_Fixed(), ctx, "regressor_adaptive", 20.0, gate=gate)  # noqa: E731
    both = evaluate({"gated": make, "base": CONTROLLERS["regressor_adaptive"]}, [scenario], [0, 1],
                    env_kwargs={"duration": 1.5}).records
    gated_recs = [r for r in both if r["controller"] == "gated"]
    base_recs = [r for r in both if r["controller"] == "base"]
    for g, b in zip(gated_recs, base_recs):
        assert g["cost"] == b["cost"] and g["tracking_rms_deg"] == b["tracking_rms_deg"]


def test_the_observer_gate_opens_on_a_perturbed_plant_and_keeps_the_bound():
    """On test_easy (payload, friction, noise) the innovations pass the thresholds and the
    residual acts, never more than its bound; the gate's state restarts with each episode."""
    from agents.residual import ObserverGate, ResidualPolicy, as_gate, gate_config

    env = gym.make("ConstrainedArm-v1", scenario="test_easy", max_episode_steps=-1)
    ctx = env.unwrapped.control_context
    pol = ResidualPolicy(_Fixed(), ctx, "regressor_adaptive", 20.0, gate=ObserverGate())
    base = CONTROLLERS["regressor_adaptive"](ctx)
    obs, _ = env.reset(seed=0)
    gaps = []
    for _ in range(300):
        u = pol(obs)
        gaps.append(np.abs(pol.signals["residual_torque"]).max())
        obs, *_ = env.step(u)
    assert max(gaps) == pytest.approx(20.0) and gaps[0] == 0.0 and np.mean(np.array(gaps) > 0) > 0.5
    pol.reset()
    base.reset()
    o, _ = env.reset(seed=1)
    np.testing.assert_array_equal(pol(o), base(o))  # the first step after a reset: no innovation yet
    for bad in ({"accel": 0.0}, {"force": -1.0}, {"time_constant": float("nan")}):
        with pytest.raises(ValueError, match="ObserverGate"):
            ObserverGate(**bad)
    assert as_gate(gate_config(ObserverGate(0.2, 0.4))) == ObserverGate(0.2, 0.4)
    with pytest.raises(ValueError, match="gate kind must be one of error, observer"):
        as_gate({"kind": "oracle"})


def test_the_batched_residual_env_applies_the_observer_gate_as_the_wrapper_does():
    """ResidualVecEnv with the observer gate against DummyVecEnv of ResidualWrapper, through resets."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.residual import ResidualWrapper
    from agents.vec_env import ResidualVecEnv

    gate = {"kind": "observer"}
    kw = dict(scenario="test_medium", duration=0.1)
    batched = ResidualVecEnv(3, seed=4, base="regressor_adaptive", gate=gate, **kw)
    dummy = DummyVecEnv([lambda: ResidualWrapper(gym.make("ConstrainedArm-v1", **kw), base="regressor_adaptive", gate=gate)
                         for _ in range(3)])  # fmt: skip
    dummy.seed(4)
    np.testing.assert_allclose(batched.reset(), dummy.reset(), atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(80):  # 50 steps an episode: through an autoreset
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        (o1, r1, d1, _), (o2, r2, d2, _) = batched.step(a), dummy.step(a)
        np.testing.assert_allclose(o1, o2, atol=1e-5)
        np.testing.assert_allclose(r1, r2, rtol=1e-6, atol=1e-7)
        assert np.array_equal(d1, d2)


def test_a_policy_runs_under_a_deployment_gate_and_the_shipped_one_records_both():
    """build_policy(..., deploy_gate=G) runs the stored weights under G instead of the gate they
    trained with (None keeps the recorded one); the shipped observer-gated policy runs its
    deployment gate and records the training one beside it."""
    from agents.policies import SHIPPED_DIR, build_policy
    from agents.residual import ObserverGate

    folder = SHIPPED_DIR / "residual_regressor_adaptive_observer"
    cfg = yaml.safe_load((folder / "residual.yml").read_text())
    assert cfg["gate"]["accel"] > cfg["trained_gate"]["accel"] and cfg["trained_gate"]["kind"] == "observer"
    ctx = gym.make("ConstrainedArm-v1", scenario="test_medium").unwrapped.control_context
    stored = build_policy(str(folder), ctx)
    assert stored.gate == ObserverGate(cfg["gate"]["accel"], cfg["gate"]["force"], cfg["gate"]["time_constant"])
    trained = build_policy(str(folder), ctx, deploy_gate=cfg["trained_gate"])
    assert trained.gate == ObserverGate(0.3, 0.3, 0.05)
    assert build_policy(str(folder), ctx, deploy_gate={"angle_deg": 0.5, "force": 0.5}).gate.angle_deg == 0.5
    # the gate changes what is applied, not the weights: under the lower thresholds the
    # residual acts earlier on test_medium
    from crobot_gym.evaluation import evaluate

    recs = evaluate({"deployed": lambda c: build_policy(str(folder), c),
                     "trained": lambda c: build_policy(str(folder), c, deploy_gate=cfg["trained_gate"])},
                    ["test_medium"], [0], env_kwargs={"duration": 1.0}).records  # fmt: skip
    assert recs[0]["cost"] != recs[1]["cost"]


def test_the_observer_gate_is_the_documented_filter_on_a_known_innovation():
    """ObserverGate against its formula: observations made by the nominal model itself (RK4, two
    substeps) plus a known velocity offset nu*dt and force offset mu each step. The filtered
    innovations follow (1 - (1 - alpha)^k) with alpha = 1 - exp(-dt / time_constant), and g is
    clip(max(|nu_f| / accel, |mu_f| / force) - 1, 0, 1). The torque commanded, -1e4 N m, is
    predicted at the limit (clipped): with no offsets the gate stays at 0."""
    import math

    from agents.residual import ObserverGate

    env = gym.make("ConstrainedArm-v1").unwrapped
    ctx = env.control_context
    model, dt, limit = ctx.nominal, ctx.control_period, ctx.torque_limit
    gate = ObserverGate(accel=0.5, force=0.2, time_constant=0.01)
    alpha = 1.0 - math.exp(-dt / gate.time_constant)
    u = np.array([-1e4, 3.0])
    for nu, mu in ((0.0, 0.0), (2.0, 0.0), (0.0, -0.7)):
        rt = gate.runtime(ctx)
        obs = env.reset(seed=0)[0].astype(float)
        assert rt(obs).item() == 0.0
        for k in range(1, 8):
            rt.applied(u)
            q, v, lam, _ = model.integrate(obs[0], obs[2], -limit, u[1], dt, 2)
            obs = obs.copy()
            obs[0], obs[2], obs[4] = q, v + nu * dt, lam + mu
            g = rt(obs).item()
            decay = 1.0 - (1.0 - alpha) ** k
            assert rt.nu[0] == pytest.approx(nu * decay, rel=1e-6, abs=1e-6)
            assert rt.mu[0] == pytest.approx(mu * decay, rel=1e-6, abs=1e-6)
            expected = min(max(max(abs(nu * decay) / 0.5, abs(mu * decay) / 0.2) - 1.0, 0.0), 1.0)
            assert g == pytest.approx(expected, rel=1e-6, abs=1e-6)
        assert (g > 0.5) == (nu != 0 or mu != 0)


def test_a_residual_policy_exposes_its_bases_signals_and_its_residual():
    """signals: the base's own (regressor_adaptive's s1, lambda_c, theta_hat, as the base alone
    gives them) and the residual torque actually added."""

    env = gym.make("ConstrainedArm-v1", scenario="medium")
    ctx = env.unwrapped.control_context
    obs, _ = env.reset(seed=0)
    pol = ResidualPolicy(_Fixed(0.5), ctx, "regressor_adaptive", 20.0, filter_time=0.0)
    base = CONTROLLERS["regressor_adaptive"](ctx)
    u = pol(obs)
    u_base = base(obs)
    assert set(pol.signals) == set(base.signals) | {"residual_torque"}
    for k, v in base.signals.items():
        np.testing.assert_array_equal(pol.signals[k], v)
    np.testing.assert_allclose(pol.signals["residual_torque"], u - u_base, atol=1e-12)
    assert np.all(pol.signals["residual_torque"] != 0)


def test_feature_scales_given_as_a_mapping_equal_the_dataclass():
    """residual.yml records the feature scales as a mapping: the policy and the wrapper take it
    as they take FeatureScales."""
    from agents.residual import FeatureScales

    env = gym.make("ConstrainedArm-v1", scenario="medium")
    ctx = env.unwrapped.control_context
    obs, _ = env.reset(seed=0)
    feats = []
    for fs in ({"angle_error": 0.1, "force": 5.0}, FeatureScales(angle_error=0.1, force=5.0)):
        model = _Fixed(0.0)
        pol = ResidualPolicy(model, ctx, "adaptive_vsc", 20.0, feature_scales=fs)
        assert pol.feature_scales == FeatureScales(angle_error=0.1, force=5.0)
        pol(obs)
        feats.append(model.feats)
    np.testing.assert_array_equal(feats[0], feats[1])
    wrapped = ResidualWrapper(gym.make("ConstrainedArm-v1"), base="adaptive_vsc", feature_scales={"torque": 10.0})
    assert wrapped.feature_scales == FeatureScales(torque=10.0)


def test_the_residual_policy_acts_deterministically_and_the_observer_resets_per_arm():
    """Evaluation asks the model for its deterministic action (an SB3 policy would otherwise
    sample). The observer gate's reset(indices) clears only those arms' filter state."""
    from agents.residual import ObserverGate

    env = gym.make("ConstrainedArm-v1", scenario="medium")
    ctx = env.unwrapped.control_context
    obs, _ = env.reset(seed=0)
    model = _Fixed(0.0)
    ResidualPolicy(model, ctx, "adaptive_vsc", 20.0)(obs)
    assert model.deterministic is True
    rt = ObserverGate().runtime(ctx)
    batch = np.stack([obs, obs]).astype(float)
    rt(batch)
    rt.applied(np.array([[50.0, 0.0], [50.0, 0.0]]))
    batch[:, 2] += 0.01  # a velocity the nominal model did not predict, on both arms
    rt(batch)
    assert np.all(rt.nu != 0)
    nu1 = rt.nu[1]
    rt.reset(np.array([0]))
    assert rt.nu[0] == 0.0 and rt.nu[1] == nu1 and rt.prev is not None and not rt.prev[3][0] and rt.prev[3][1]
