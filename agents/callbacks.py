"""SB3 callbacks that speak the project's metrics, and progress a log file can read."""

from __future__ import annotations

import sys
import time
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
                 filter_time: float = 0.02, env_kwargs: dict | None = None, log=None, gate=None):  # fmt: skip
        super().__init__(verbose)
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.eval_freq = int(eval_freq)
        self.scenarios, self.seeds = list(scenarios), list(seeds)
        self.base, self.scale, self.feature_scales = base, scale, feature_scales
        self.filter_time = filter_time
        self.gate = gate
        self.env_kwargs = dict(env_kwargs or {})
        self.save_dir = Path(save_dir)
        self.best_cost = self._recorded_best(self.save_dir / "evaluations.csv")
        self._last = 0  # the step of the last validation (a resumed run: of the resume's start)
        self._t0 = None  # training wall clock, validations excluded (the evaluations.csv wall_s column)
        self._wall_before = max(self._recorded(self.save_dir / "evaluations.csv", "wall_s"), default=0.0)

    def _on_training_start(self) -> None:
        self._last = self.model.num_timesteps  # a resumed run validates eval_freq steps after its start, not at once
        self._t0 = time.perf_counter()
        self._excluded = 0.0

    def training_wall(self) -> float:
        """Seconds of training so far (this process's and a resumed run's recorded ones), the
        validations' own time excluded."""
        if self._t0 is None:
            return self._wall_before
        return self._wall_before + time.perf_counter() - self._t0 - self._excluded

    @staticmethod
    def _recorded(csv: Path, column: str) -> list[float]:
        """The values of ``column`` that a resumed run's ``evaluations.csv`` recorded (none for a
        new run or a record without that column; unreadable rows are passed over)."""
        lines = csv.read_text().splitlines() if csv.is_file() else []
        header = lines[0].split(",") if lines else []
        if column not in header:
            return []
        i, values = header.index(column), []
        for line in lines[1:]:
            try:
                values.append(float(line.split(",")[i]))
            except (IndexError, ValueError):
                continue
        return values

    @classmethod
    def _recorded_best(cls, csv: Path) -> float:
        """The lowest validation cost a resumed run has recorded (``inf`` for a new run), so a
        resume never replaces ``best_model.zip`` by a worse model."""
        return min(cls._recorded(csv, "cost"), default=np.inf)

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last < self.eval_freq:
            return True
        self._last = self.num_timesteps
        self.evaluate_now()
        return True

    def _on_training_end(self) -> None:
        """The run's end is validated too (unless its last validation was at that step): the
        final actor has its cost in ``evaluations.csv``, and a run shorter than ``eval_freq``
        writes no best actor that was never validated."""
        if self._last != self.num_timesteps:
            self._last = self.num_timesteps
            self.evaluate_now()

    def evaluate_now(self) -> dict:
        """Validate now: log, record (with the training wall time at the validation's start) and
        keep the best model; the validation's own time is left out of the training wall time."""
        started, wall = time.perf_counter(), self.training_wall()
        try:
            return self._validate(wall)
        finally:
            if self._t0 is not None:
                self._excluded += time.perf_counter() - started

    def _validate(self, wall: float) -> dict:
        from crobot_gym.evaluation import evaluate

        actor = MlpActor.from_sb3(self.model)

        def factory(context):
            return ResidualPolicy(actor, context, self.base, self.scale, self.feature_scales, self.filter_time, self.gate)

        recs = evaluate({"policy": factory}, self.scenarios, self.seeds, env_kwargs=self.env_kwargs).records
        means = {"cost": float(np.mean([r["cost"] for r in recs]))}
        for m in self.METRICS[1:]:
            means[m] = float(np.mean([r[m] for r in recs]))
        for k, v in means.items():
            self.logger.record(f"eval/{k}", v)
        self.logger.record("eval/terminated", sum(bool(r["terminated"]) for r in recs))
        self.save_dir.mkdir(parents=True, exist_ok=True)
        csv = self.save_dir / "evaluations.csv"
        if not csv.exists():
            csv.write_text("timesteps," + ",".join(self.METRICS) + ",wall_s\n")
        with open(csv, "a") as f:
            f.write(f"{self.num_timesteps}," + ",".join(f"{means[m]:.6g}" for m in self.METRICS)
                    + f",{wall:.2f}\n")
        best = means["cost"] < self.best_cost
        if best:
            self.best_cost = means["cost"]
            self.model.save(self.save_dir / "best_model.zip")
            actor.save(self.save_dir / "best_actor.safetensors")
        n_term = sum(bool(r["terminated"]) for r in recs)
        from crobot_gym.evaluation.tables import force_units

        self.log(f"validation at {self.num_timesteps} steps: cost {means['cost']:.4g}"
                 f"{' (new best)' if best else f' (best {self.best_cost:.4g})'}, tracking {means['tracking_rms_deg']:.3g} deg, "
                 f"force {means['force_rms']:.3g} {force_units(recs)}, torque {means['torque_rms']:.3g} N m, "
                 f"chattering {means['chattering']:.3g} N m/s, {n_term} of {len(recs)} terminated")  # fmt: skip
        return means


class ProgressCallback(BaseCallback):
    """Training progress from the run's current step to its target, counted in total steps (a
    resumed run starts at the step it resumes from, not at 0). On a terminal, a tqdm bar; else
    (a log file, a scheduler) a plain line every ``every`` seconds and at the end:
    ``step 150008 / 1900000 (7.9%), 2310 steps/s, 12.6 min left``. :meth:`write` prints a line
    without breaking the bar (the validation results go through it)."""

    def __init__(self, target: int, tty: bool | None = None, every: float = 30.0, file=None, label: str = ""):
        super().__init__(0)
        self.target, self.every, self.label = int(target), float(every), label
        self.file = file or sys.stderr
        self.tty = self.file.isatty() if tty is None else tty
        self.bar = None

    def write(self, line: str) -> None:
        line = f"{self.label}: {line}" if self.label else line
        if self.bar is not None:
            self.bar.write(line, file=self.file)
        else:
            print(line, file=self.file, flush=True)

    def _on_training_start(self) -> None:
        self._start, self._t0 = self.model.num_timesteps, time.perf_counter()
        self._next = self._t0 + self.every
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=self.target, initial=self._start, unit="step", unit_scale=True, file=self.file,
                            desc=self.label or "training", dynamic_ncols=True)  # fmt: skip
        else:
            self.write(f"training from step {self._start} to {self.target}")

    def _line(self) -> str:
        n = self.model.num_timesteps
        dt = max(time.perf_counter() - self._t0, 1e-9)
        rate = (n - self._start) / dt
        left = (self.target - n) / rate / 60 if rate > 0 else float("nan")
        shown = min(n, self.target)  # PPO ends on a whole rollout, past the target: train() says so
        return f"step {shown} / {self.target} ({100 * shown / self.target:.1f}%), {rate:.0f} steps/s, {max(left, 0):.1f} min left"

    def _on_step(self) -> bool:
        now = time.perf_counter()
        if now < self._next:
            return True
        if self.bar is not None:  # the bar redraws at most twice a second
            self.bar.n = min(self.model.num_timesteps, self.target)
            self.bar.refresh()
            self._next = now + 0.5
        else:
            self.write(self._line())
            self._next = now + self.every
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.n = min(self.model.num_timesteps, self.target)
            self.bar.close()
            self.bar = None
        else:
            self.write(self._line())
