# rl-zoo3 hyperparameters for ConstrainedArm-v0: residual SAC (about 100 steps/s on 2 CPU cores).
ConstrainedArm-v0:
  n_envs: 1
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
  learning_rate: !!float 3e-4
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
