# The first release's PPO recipe (agents/hyperparams/ppo.yml until 2026-12-18): 8 envs x 512 steps,
# 10 epochs of minibatch 256, lr 3e-4. The shipped policies were trained with it (533 s for 1.2M steps);
# benchmarks/ppo_recipes.py compares it with the fast recipe that replaced it.
# Mappings only (no Python strings to eval).
ConstrainedArm-v1:
  n_envs: 8                # crobot-train steps them as one batched env (--vec batched); see docs/speed.md on more envs
  n_timesteps: !!float 1.2e6   # the shipped policies' budget
  policy: MlpPolicy
  env_kwargs:
    scenario: train          # the training family: random references, nominal..hard perturbations
  env_wrapper:
    - agents.residual.ResidualWrapper:
        base: adaptive_vsc   # crobot-train --base overrides
        scale: 20.0          # residual bound [N m]
        filter_time: 0.02    # residual low-pass [s]: no chattering at the 500 Hz control rate
  normalize: {norm_obs: false, norm_reward: true}   # features are already normalised
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995               # 200 steps = 0.4 s of horizon at the 2 ms period
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0       # start with small exploration: 0.14 x scale
