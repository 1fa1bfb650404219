"""SB3 callbacks that speak the project's metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.actor import MlpActor
from agents.residual import ResidualPolicy


class MetricsEvalCallback(BaseCallback):
    """Every ``eval_freq`` steps, evaluate the current policy through the project's evaluation
    path (same envs, metrics and seeds as ``crobot-eval``), log ``eval/<metric>`` (mean over
    scenarios and seeds: cost, tracking_rms_deg, force_rms, torque_rms, chattering) to the
    logger (TensorBoard) and keep the model with the lowest mean episode cost as
    ``best_model.zip``.

    Args:
        eval_freq: environment steps between evaluations (summed over the vectorised envs).
        scenarios, seeds: what to evaluate on (a validation set: by default episodes of the
            training family at fixed seeds, never the test family).
        base, scale, feature_scales: the residual configuration being trained.
        save_dir: where ``best_model.zip`` and ``evaluations.csv`` go.
        env_kwargs: the training env's keywords other than the scenario (duration, torque
            limit, reward weights...), so validation runs the task that is trained.
    """

    METRICS = ("cost", "tracking_rms_deg", "force_rms", "torque_rms", "chattering")

    def __init__(self, eval_freq: int, scenarios, seeds, base, scale, feature_scales, save_dir, verbose: int = 0,
                 filter_time: float = 0.02, env_kwargs: dict | None = None):  # fmt: skip
        super().__init__(verbose)
        self.eval_freq = int(eval_freq)
        self.scenarios, self.seeds = list(scenarios), list(seeds)
        self.base, self.scale, self.feature_scales = base, scale, feature_scales
        self.filter_time = filter_time
        self.env_kwargs = dict(env_kwargs or {})
        self.save_dir = Path(save_dir)
        self.best_cost = self._recorded_best(self.save_dir / "evaluations.csv")
        self._last = 0

    @staticmethod
    def _recorded_best(csv: Path) -> float:
        """The lowest validation cost a resumed run has recorded (``inf`` for a new run), so a
        resume never replaces ``best_model.zip`` by a worse model."""
        if not csv.is_file():
            return np.inf
        costs = []
        for line in csv.read_text().splitlines()[1:]:
            try:
                costs.append(float(line.split(",")[1]))
            except (IndexError, ValueError):
                continue
        return min(costs, default=np.inf)

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last < self.eval_freq:
            return True
        self._last = self.num_timesteps
        self.evaluate_now()
        return True

    def evaluate_now(self) -> dict:
        from crobot_gym.evaluation import evaluate

        actor = MlpActor.from_sb3(self.model)

        def factory(context):
            return ResidualPolicy(actor, context, self.base, self.scale, self.feature_scales, self.filter_time)

        recs = evaluate({"policy": factory}, self.scenarios, self.seeds, env_kwargs=self.env_kwargs).records
        means = {"cost": float(np.mean([-r["return"] for r in recs]))}
        for m in self.METRICS[1:]:
            means[m] = float(np.mean([r[m] for r in recs]))
        for k, v in means.items():
            self.logger.record(f"eval/{k}", v)
        self.logger.record("eval/terminated", sum(bool(r["terminated"]) for r in recs))
        self.save_dir.mkdir(parents=True, exist_ok=True)
        csv = self.save_dir / "evaluations.csv"
        if not csv.exists():
            csv.write_text("timesteps," + ",".join(self.METRICS) + "\n")
        with open(csv, "a") as f:
            f.write(f"{self.num_timesteps}," + ",".join(f"{means[m]:.6g}" for m in self.METRICS) + "\n")
        if means["cost"] < self.best_cost:
            self.best_cost = means["cost"]
            self.model.save(self.save_dir / "best_model.zip")
            actor.save(self.save_dir / "best_actor.safetensors")
            if self.verbose:
                print(f"new best eval cost {self.best_cost:.4g} at {self.num_timesteps} steps")
        return means
