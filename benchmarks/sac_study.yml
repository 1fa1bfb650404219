# rl-zoo3 hyperparameters of the RL study's SAC rows (docs/rl-study.md): agents/hyperparams/sac.yml
# with 8 batched envs and one gradient step per step of them (one update per 8 transitions), so
# that 5 seeds x 4 methods fit in an hour of two cores: SAC's cost is its updates (60-150 a second
# here), not the env. 1e5 transitions (the shipped SAC budget) = 1.2e4 updates a run.
ConstrainedArm-v1:
  n_envs: 8
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  env_kwargs:
    scenario: train
  env_wrapper:
    - agents.residual.ResidualWrapper:
        base: adaptive_vsc   # crobot-train --base overrides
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
