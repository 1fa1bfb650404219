# Plain SAC's learning curve to 1e6 transitions (docs/offpolicy-search.md): agents/hyperparams/sac.yml's
# tuned values, with a [64, 64] network and one update per 8 transitions, so that 1e6 transitions
# (1.25e5 updates at about 150 a second) fit in half an hour of one core. Run with
# crobot-train --algo sac --base none --scale 50 --conf-file benchmarks/sac_plain_1m.yml --timesteps 1000000
ConstrainedArm-v1:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  env_kwargs:
    scenario: train
  env_wrapper:
    - agents.residual.ResidualWrapper:
        base: none
        scale: 50.0          # plain RL: torques directly, up to 50 N m
        filter_time: 0.02
  normalize: {norm_obs: false, norm_reward: true}
  learning_rate: !!float 4.22e-4
  buffer_size: 1000000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.9936
  tau: 0.0082
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.19
