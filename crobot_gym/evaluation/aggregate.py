"""Learned policies judged as RL papers now judge them (Agarwal et al., "Deep RL at the edge of
the statistical precipice", NeurIPS 2021): interquartile mean (IQM) and mean of the episode cost
with stratified bootstrap confidence intervals, probabilities of improvement, performance
profiles. The estimators are ``rliable``'s, the reference implementation by the paper's
authors (the ``stats`` extra, which pins the ``arch`` and ``pandas`` it imports with).

A *method* is a list of policies (one per training seed; a scripted baseline is a list of one).
Its score matrix has one column per *task* (a scenario, for example each member of the test
family) and one row per *run*: a policy of the method on one episode seed of the task. So the
bootstrap resamples training seeds x test episodes within each task, and the intervals hold both
the spread over seeds and the spread over episodes. Episode costs are lower-is-better; the
probability of improvement and the profiles are computed on ``-cost`` (rliable's convention is
higher-is-better) and reported for costs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from contextlib import contextmanager

import numpy as np

from crobot_gym.evaluation.tables import _fmt


def _rliable():
    import warnings

    warnings.filterwarnings("ignore", category=FutureWarning, module="arch")  # rliable passes arch a RandomState
    try:
        from rliable import library, metrics
    except ImportError as exc:  # pragma: no cover - depends on the install
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'The aggregate statistics need rliable: pip install -e ".[stats]" in the crobot-gym folder '
            "(it pins arch<8 and pandas<3, which rliable imports with today)."
        ) from exc
    return library, metrics


def score_matrices(records: list[dict], methods: Mapping[str, Sequence[str]], tasks: Sequence[str] | None = None,
                   metric: str = "cost", backend: str = "analytic") -> dict[str, np.ndarray]:  # fmt: skip
    """``{method: (runs, tasks) array}`` of ``metric`` (``cost``: the episode cost) from evaluation
    records. Rows are ``(policy, seed)`` pairs in a fixed order; every policy of a method must
    have the same seeds on every task (a ``ValueError`` says which are missing)."""
    tasks = list(tasks) if tasks is not None else list(dict.fromkeys(r["scenario"] for r in records))
    by = {}
    for r in records:
        if r["backend"] == backend:
            by[(r["controller"], r["scenario"], r["seed"])] = r[metric]
    out = {}
    for method, policies in methods.items():
        seeds = sorted({s for (c, t, s) in by if c in policies and t == tasks[0]})
        if not seeds:
            raise ValueError(f"No records of {method!r} ({', '.join(policies)}) on {tasks[0]!r}.")
        cols = []
        for t in tasks:
            missing = [(p, s) for p in policies for s in seeds if (p, t, s) not in by]
            if missing:
                raise ValueError(f"{method!r} lacks records on {t!r} for {missing[:3]}{'...' if len(missing) > 3 else ''}.")
            cols.append([by[(p, t, s)] for p in policies for s in seeds])
        out[method] = np.array(cols, dtype=float).T
    return out


@contextmanager
def _seeded(seed: int):
    """NumPy's global generator seeded for one rliable call, then restored: rliable's stratified
    bootstrap (1.x) draws its resamples with ``np.random.choice`` and ignores the ``random_state``
    it is given (that one only reaches arch's IIDBootstrap, whose own draws it replaces)."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield np.random.RandomState(seed)
    finally:
        np.random.set_state(state)


def interval_estimates(mats: Mapping[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, dict]:
    """Per method: ``{"iqm": (point, low, high), "mean": (...), "median": (...)}`` of the cost,
    95% stratified bootstrap intervals (``reps`` resamples, seeded)."""
    library, metrics = _rliable()

    def agg(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), metrics.aggregate_median(x)])

    out = {}
    for m, x in mats.items():  # a generator per method: its interval does not depend on which others are listed
        with _seeded(seed) as rs:
            points, cis = library.get_interval_estimates({m: x}, agg, reps=reps, random_state=rs)
        out[m] = {k: (float(points[m][i]), float(cis[m][0, i]), float(cis[m][1, i])) for i, k in enumerate(("iqm", "mean", "median"))}
    return out


def probability_of_improvement(mats: Mapping[str, np.ndarray], pairs: Sequence[tuple[str, str]], reps: int = 2000,
                               seed: int = 0, workers: int = 1) -> dict[tuple[str, str], tuple[float, float, float]]:  # fmt: skip
    """``P(X better than Y)`` for each ``(X, Y)`` in ``pairs``: the probability that an episode
    of X costs less than one of Y on the same task, averaged over tasks (ties count half), with
    its 95% stratified bootstrap interval: ``(point, low, high)``.

    Each pair has its own seeded generator, so ``workers`` processes (the pairs shared out among
    them) give the same numbers as one: the bootstrap is the slow part of a study (rliable calls
    SciPy's Mann-Whitney test once per resample, pair and task)."""
    items = [(x, y, mats[x], mats[y], reps, seed) for x, y in pairs]
    if workers > 1 and len(items) > 1:
        import multiprocessing as mp

        from crobot_gym.evaluation.engines import check_spawnable

        check_spawnable()
        with mp.get_context("spawn").Pool(min(workers, len(items))) as pool:
            results = pool.map(_improvement_of_pair, items, chunksize=max(1, len(items) // (4 * workers)))
    else:
        results = [_improvement_of_pair(item) for item in items]
    return {(x, y): r for (x, y), r in zip(pairs, results)}


def _improvement_of_pair(item: tuple) -> tuple[float, float, float]:
    """One pair of :func:`probability_of_improvement`, with a generator of its own."""
    x, y, mx, my, reps, seed = item
    library, metrics = _rliable()
    key = f"{x}|{y}"
    with _seeded(seed) as rs:
        points, cis = library.get_interval_estimates({key: (-mx, -my)}, metrics.probability_of_improvement,
                                                     reps=reps, random_state=rs)  # fmt: skip
    p, ci = np.ravel(points[key]), np.ravel(cis[key])
    return float(p[0]), float(ci[0]), float(ci[-1])


def performance_profiles(mats: Mapping[str, np.ndarray], taus: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[dict, dict]:
    """The fraction of runs (episodes x seeds) with a cost below each ``tau``, with 95% bootstrap
    bands (seeded): ``({method: (len(taus),)}, {method: (2, len(taus))})``."""
    library, _ = _rliable()
    neg = {m: -x for m, x in mats.items()}
    with _seeded(seed):
        return library.create_performance_profile(neg, -np.asarray(taus, dtype=float), reps=reps)


def estimates_table(est: dict[str, dict], runs: Mapping[str, tuple[int, int]] | None = None) -> str:
    """Markdown: IQM, mean and median cost per method with their 95% intervals; ``runs`` gives
    ``(training seeds, runs)`` for a column of counts."""
    head = "| method | IQM cost [95% CI] | mean cost [95% CI] | median cost [95% CI] |" + (" seeds | runs |" if runs else "")
    lines = [head, "|---|---|---|---|" + ("---|---|" if runs else "")]
    for m, e in sorted(est.items(), key=lambda kv: kv[1]["iqm"][0]):
        cells = [f"{_fmt(p)} [{_fmt(lo)}, {_fmt(hi)}]" for p, lo, hi in (e["iqm"], e["mean"], e["median"])]
        extra = [str(runs[m][0]), str(runs[m][1])] if runs and m in runs else []
        lines.append(f"| {m} | " + " | ".join(cells + extra) + " |")
    return "\n".join(lines)


def improvement_table(probs: dict[tuple[str, str], tuple[float, float, float]]) -> str:
    """Markdown: ``P(X < Y)`` in cost with its 95% interval, one row per pair."""
    lines = ["| X | Y | P(X costs less than Y) [95% CI] |", "|---|---|---|"]
    for (x, y), (p, lo, hi) in probs.items():
        lines.append(f"| {x} | {y} | {p:.2f} [{lo:.2f}, {hi:.2f}] |")
    return "\n".join(lines)


def learning_band(curves: Sequence[np.ndarray], reps: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of several seeds' validation curves (``(steps,)`` each, on a shared step grid) and
    its 95% percentile-bootstrap band over seeds: ``(mean, low, high)``."""
    from scipy.stats import bootstrap

    y = np.asarray(curves, dtype=float)
    if len(y) < 2:
        return y.mean(axis=0), y.mean(axis=0), y.mean(axis=0)
    res = bootstrap((y,), np.mean, axis=0, n_resamples=reps, method="percentile", random_state=np.random.default_rng(seed))
    return y.mean(axis=0), res.confidence_interval.low, res.confidence_interval.high
