# The PPO recipes benchmarks/ppo_recipes.py compares (docs/residual-rl.md, "Training in minutes"):
# crobot-train arguments of each; the sweep adds --seeds, --out <runs>/<recipe> and --workers.
# Both train residual PPO on adaptive_vsc on the train family, torch on one thread, validating
# every 100k steps; each run had one core (two runs at a time on this 2-core machine).
runs: runs/recipes
seeds: 0-4
recipes:
  first:
    label: first recipe (8 x 512, 10 epochs of 256, lr 3e-4)
    args: --algo ppo --base adaptive_vsc --conf-file benchmarks/ppo_8x512.yml --eval-freq 100000
    workers: 2
  fast:
    label: fast recipe (64 x 128, 5 epochs of 2048, lr 1.43e-3)
    args: --algo ppo --base adaptive_vsc --eval-freq 100000
    workers: 2
