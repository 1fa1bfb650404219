algo: ppo
base: adaptive_vsc
scale: 20.0
filter_time: 0.02
feature_scales: null
# The gate it runs with (it trained without one): the observer gate, zero where the nominal model
# predicts the plant, so the policy is its base exactly there. Thresholds chosen on the wall:train
# family by python benchmarks/observer_thresholds.py --policy agents/shipped/residual_wall_adaptive_vsc --family wall:train
# (the smallest at which no member's cost is above the base's and the fewest members' force error is).
gate:
  kind: observer
  accel: 0.3
  force: 0.3
  time_constant: 0.05
trained_gate: null
scenario: wall:train
task: wall          # the task and family it was trained on: crobot-eval refuses other tasks without --off-task
family: train
timesteps: 1200000
selected: best validation cost 66.24 at 1000000 steps (wall:train family, seeds 0-1; adaptive_vsc alone costs 122.12
  there)
command: crobot-train --algo ppo --conf-file benchmarks/ppo_8x512.yml --base adaptive_vsc --scenario wall:train --seed 0 --out runs/wall_avsc
training_time: 1574 s wall for 1200000 steps on this 2-core machine, run beside two other trainings (three processes
  on two cores); PPO, 8 envs stepped as one batched env (--vec batched), torch 1 thread
actor: 'actor.safetensors: the best validation model''s deterministic actor, weights only (agents/actor.py)'
