algo: ppo
base: adaptive_vsc
scale: 20.0
filter_time: 0.02
feature_scales: null
scenario: wall:train
timesteps: 1200000
selected: best validation cost 66.24 at 1000000 steps (wall:train family, seeds 0-1; adaptive_vsc alone costs 122.12
  there)
command: crobot-train --algo ppo --base adaptive_vsc --scenario wall:train --seed 0 --out runs/wall_avsc
training_time: 1574 s wall for 1200000 steps on this 2-core machine, run beside two other trainings (three processes
  on two cores); PPO, 8 envs stepped as one batched env (--vec batched), torch 1 thread
actor: 'actor.safetensors: the best validation model''s deterministic actor, weights only (agents/actor.py)'
