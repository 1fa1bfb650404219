# rl-zoo3 hyperparameters for ConstrainedArm-v1: residual SAC, tuned on the train family by rl-zoo3's
# Optuna search (TPE, median pruner) in the cost-aware space of benchmarks/tune_offpolicy.py: the best
# trial of the search in docs/offpolicy-search.md (its record, the budget and the command).
# 8 batched envs, train_freq 1, gradient_steps 2: one update per 4 transitions.
ConstrainedArm-v1:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  env_kwargs:
    scenario: train
  env_wrapper:
    - agents.residual.ResidualWrapper:
        base: adaptive_vsc
        scale: 20.0          # residual bound [N m]
        filter_time: 0.02    # residual low-pass [s]
  normalize: {norm_obs: false, norm_reward: true}
  learning_rate: !!float 4.22e-4
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.9936
  tau: 0.0082
  train_freq: 1
  gradient_steps: 2
  policy_kwargs:
    net_arch: [256, 256]
    log_std_init: -1.19
