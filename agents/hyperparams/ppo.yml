# rl-zoo3 hyperparameters for ConstrainedArm-v1: residual PPO, the fast recipe.
# Used by crobot-train --algo ppo, and by
#   python -m rl_zoo3.train --algo ppo --env ConstrainedArm-v1 --gym-packages crobot_gym --conf-file agents/hyperparams/ppo.yml
# Mappings only (no Python strings to eval).
# Found by benchmarks/tune_ppo_fast.py (Optuna, TPE + median pruning, 150 s of training a trial on
# one core; docs/residual-rl.md, "Training in minutes"): 64 arms x 128 steps on the batched env,
# 4 minibatches of 2048 x 5 epochs per rollout. About 1.4M steps in 150 s; the first recipe
# (benchmarks/ppo_8x512.yml) took 533 s for 1.2M.
ConstrainedArm-v1:
  n_envs: 64                 # crobot-train steps them as one batched env (--vec batched)
  n_timesteps: !!float 1.4e6   # about 150 s of training on one core of this machine
  policy: MlpPolicy
  env_kwargs:
    scenario: train          # the training family: random references, nominal..hard perturbations
  env_wrapper:
    - agents.residual.ResidualWrapper:
        base: adaptive_vsc   # crobot-train --base overrides
        scale: 20.0          # residual bound [N m]
        filter_time: 0.02    # residual low-pass [s]: no chattering at the 500 Hz control rate
  normalize: {norm_obs: false, norm_reward: true}   # features are already normalised
  n_steps: 128               # 8192 steps a rollout
  batch_size: 2048
  n_epochs: 5
  gamma: 0.99                # 100 steps = 0.2 s of horizon at the 2 ms period
  gae_lambda: 0.98
  learning_rate: !!float 1.43e-3
  clip_range: 0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0       # exploration 0.37 x scale at the start
