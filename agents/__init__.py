"""Learned policies (residual RL with Stable-Baselines3) on top of the scripted baselines.

- :mod:`agents.residual`: the residual controller (a bounded, filtered, optionally gated torque
  added to a baseline's) and its Gymnasium wrapper; :mod:`agents.vec_env` the same on the
  batched env;
- :mod:`agents.train`: ``crobot-train`` (rl-zoo3 hyperparameter files in ``agents/hyperparams``);
- :mod:`agents.actor` and :mod:`agents.policies`: trained actors as weights only, and the shipped
  policies (``agents/shipped``) as :class:`crobot_gym.policy.Policy` factories, registered as
  ``crobot_gym.policies`` entry points so that ``crobot-eval`` scores them like the baselines;
- :mod:`agents.sb3_models`: SB3 zips and rl-zoo3 folders trained elsewhere, and ``crobot-export``.
"""
