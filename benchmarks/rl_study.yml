# The RL study (docs/rl-study.md): every method of the table, how it is trained, what it is
# judged on. `python benchmarks/rl_study.py --train` trains what is missing (crobot-train
# --seeds: a finished seed is skipped), then evaluates and writes the tables and figures.
seeds: 0-4                    # training seeds of every learned method
episodes: 10                  # test episodes per task and policy (episode seeds 0..9 of each task)
tasks: [test, paper]          # the held-out test family (its four members) and the paper scenario
runs: runs/study              # where the sweeps live: <runs>/<method>/seed_<s>/
baselines: [adaptive_vsc, fixed_vsc, computed_torque, regressor_adaptive, pd_gravity]
workers: 2                    # runs trained at once, and evaluation processes (both cores of this machine)
# Every row at its tuned budget (issue 23): PPO the fast recipe (agents/hyperparams/ppo.yml, 1.4M steps,
# docs/ppo-search.md), SAC and TD3 the files tuned by rl-zoo3's Optuna search (agents/hyperparams/sac.yml
# and td3.yml, 1e5 transitions, docs/offpolicy-search.md). Plain RL rows drive the torques directly,
# up to the residual bound of 50 N m. Listed cheapest first, so that an interrupted --train has the
# most rows done.
methods:                      # method: crobot-train arguments (the sweep adds --seeds and --out)
  ppo: --algo ppo --base none --scale 50
  residual_ppo_adaptive_vsc: --algo ppo --base adaptive_vsc
  residual_ppo_computed_torque: --algo ppo --base computed_torque
  residual_ppo_regressor_adaptive: --algo ppo --base regressor_adaptive
  # "do no harm" (docs/rl-study.md): the residual gated by the base's own errors (agents.residual.ResidualGate)
  residual_ppo_regressor_adaptive_gated: --algo ppo --base regressor_adaptive --gate 0.5,0.5
  # gated by the nominal model's one-step innovations (agents.residual.ObserverGate): off where the model is right
  residual_ppo_regressor_adaptive_observer: --algo ppo --base regressor_adaptive --gate observer
  td3: --algo td3 --base none --scale 50
  residual_td3_adaptive_vsc: --algo td3 --base adaptive_vsc
  residual_td3_computed_torque: --algo td3 --base computed_torque
  residual_td3_regressor_adaptive: --algo td3 --base regressor_adaptive
  sac: --algo sac --base none --scale 50
  residual_sac_adaptive_vsc: --algo sac --base adaptive_vsc
  residual_sac_computed_torque: --algo sac --base computed_torque
  residual_sac_regressor_adaptive: --algo sac --base regressor_adaptive
deployed:                     # a method's trained weights evaluated under another residual gate
  # the observer-gated runs with the gate's thresholds raised for deployment: chosen on the train
  # family by `python benchmarks/observer_thresholds.py` (docs/residual-rl.md, "Do no harm")
  residual_ppo_regressor_adaptive_observer_deployed:
    runs_of: residual_ppo_regressor_adaptive_observer
    gate: observer:1,1
