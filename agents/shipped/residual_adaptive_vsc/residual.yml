algo: ppo
base: adaptive_vsc
scale: 20.0
filter_time: 0.02
feature_scales: null
scenario: train
task: circle          # the task and family it was trained on: crobot-eval refuses other tasks without --off-task
family: train
timesteps: 1200000
selected: best validation cost 38.12 at 900000 steps (train family, seeds 0-1); the same weights as the
  first release's, which trained on DummyVecEnv
command: crobot-train --algo ppo --conf-file benchmarks/ppo_8x512.yml --base adaptive_vsc --scenario train --timesteps 1200000 --seed 0 --eval-freq
  100000 --out runs/residual_adaptive_vsc
training_time: 533 s wall for 1200000 steps on this 2-core machine, run concurrently with the other shipped
  policy (one core each); PPO, 8 envs stepped as one batched env (--vec batched), torch 1 thread
actor: 'actor.safetensors: the best validation model''s deterministic actor, weights only (agents/actor.py)'
