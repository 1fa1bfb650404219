algo: ppo
base: computed_torque
scale: 20.0
filter_time: 0.02
feature_scales: null
# The gate it runs with (it trained without one): the observer gate, zero where the nominal model
# predicts the plant, so the policy is its base exactly there. Thresholds chosen on the train
# family by python benchmarks/observer_thresholds.py --policy agents/shipped/residual_computed_torque
# (the smallest at which no member's cost is above the base's and the fewest members' force error is).
gate:
  kind: observer
  accel: 1.5
  force: 1.5
  time_constant: 0.05
trained_gate: null
scenario: train
task: circle          # the task and family it was trained on: crobot-eval refuses other tasks without --off-task
family: train
timesteps: 1200000
selected: 'best validation cost 12.06 at 1100000 steps (train family, seeds 0-1); the first release''s
  (DummyVecEnv, older model arithmetic) had 11.03 at 1200000: 1.2M training steps amplify last-bit differences'
command: crobot-train --algo ppo --conf-file benchmarks/ppo_8x512.yml --base computed_torque --scenario train --timesteps 1200000 --seed 0
  --eval-freq 100000 --out runs/residual_computed_torque
training_time: 533 s wall for 1200000 steps on this 2-core machine, run concurrently with the other shipped
  policy (one core each); PPO, 8 envs stepped as one batched env (--vec batched), torch 1 thread
actor: 'actor.safetensors: the best validation model''s deterministic actor, weights only (agents/actor.py)'
