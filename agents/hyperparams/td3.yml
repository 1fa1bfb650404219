# rl-zoo3 hyperparameters for ConstrainedArm-v1: residual TD3, tuned on the train family by rl-zoo3's
# Optuna search (TPE, median pruner) in rl-zoo3's own TD3 space: trial 4 of the search in
# docs/offpolicy-search.md (its record, the budget and the command). 8 envs, gradient_steps =
# train_freq (rl-zoo3's sampler): one update per 8 transitions.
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
  learning_rate: !!float 2.05e-4
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 32
  gamma: 0.9994
  tau: 0.076
  train_freq: 5
  gradient_steps: 5
  noise_type: normal
  noise_std: 0.327
  policy_kwargs:
    net_arch: [256, 256]
