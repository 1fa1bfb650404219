"""Learned policies (residual RL with Stable-Baselines3) on top of the scripted baselines.

Not written yet: issue 6 (residual wrapper, ``crobot-train``, shipped policies). It will
implement the same :class:`crobot_gym.policy.Policy` interface as ``baselines`` and register its
policies as ``crobot_gym.policies`` entry points, so ``crobot-eval`` scores them unchanged.
"""
