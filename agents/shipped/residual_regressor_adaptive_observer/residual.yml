algo: ppo
base: regressor_adaptive
scale: 20.0
filter_time: 0.02
feature_scales: null
# The gate it runs with: the observer gate's thresholds raised for deployment, chosen on the train
# family (python benchmarks/observer_thresholds.py: the smallest threshold at which no train member's
# cost or force error RMS is above the base's). It trained with trained_gate.
gate:
  kind: observer
  accel: 1.5
  force: 1.5
  time_constant: 0.05
trained_gate:
  kind: observer
  accel: 0.3
  force: 0.3
  time_constant: 0.05
scenario: train
task: circle          # the task and family it was trained on: crobot-eval refuses other tasks without --off-task
family: train
timesteps: 1200000
selected: 'seed 0 of the RL study''s 5 (docs/rl-study.md), the one with the best validation cost: 1.512 at
  950000 steps (train family, seeds 0-1, under the training gate)'
command: crobot-train --algo ppo --conf-file benchmarks/ppo_8x512.yml --base regressor_adaptive --gate observer --seeds 0-4 --workers 1 --out
  runs/study/residual_ppo_regressor_adaptive_observer (seed 0 of the sweep)
training_time: 1259 s wall for 1200000 steps on this 2-core machine, beside another seed's run (one core
  each); PPO, 8 envs stepped as one batched env (--vec batched), torch 1 thread
actor: 'actor.safetensors: the best validation model''s deterministic actor, weights only (agents/actor.py)'
