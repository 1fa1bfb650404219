"""A seeded, stratified random sample of mutmut's mutants, and the score it estimates.

    python tests/mutation_sample.py sample > /tmp/sample.txt      # 5% of each part, at least 80
    mutmut run $(cat /tmp/sample.txt)                              # check only those
    python tests/mutation_sample.py score --sample /tmp/sample.txt # the estimate


mutmut 3 checks every mutant of the configured paths (``[tool.mutmut]`` in ``pyproject.toml``);
here that is several thousand, hours of both cores. Checking a random sample of them and
estimating the kill rate is the standard way out (random mutant sampling: a 10% sample ranks
test suites like the full set, Zhang et al., ICSE 2013). The sample is stratified by part
(model, envs, metrics, baselines, residual), so each part gets its own estimate, and the overall
one weights each part by its number of mutants. Intervals: Wilson's for a part
(``scipy.stats.binomtest``), and the stratified normal interval, with the finite-population
correction, for the whole.

A mutant counts as detected when a test fails (``killed``) or the tests time out. ``no tests``
(nothing in mutmut's selection reaches it) and ``survived`` count against the score. The
survivors judged equivalent are listed in docs/testing.md; they count against it too.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARTS = {  # part -> module prefixes, as [tool.mutmut] only_mutate lists them
    "crobot_gym/model": ("crobot_gym.model.",),
    "crobot_gym/envs": ("crobot_gym.envs.",),
    "crobot_gym/metrics.py": ("crobot_gym.metrics.",),
    "baselines/": ("baselines.",),
    "agents/residual.py": ("agents.residual.",),
}
DETECTED = {1, 3, 36, -24, 24, 152, 255}  # killed, pytest internal error, timeouts (mutmut's codes)


def part_of(name: str) -> str | None:
    for part, prefixes in PARTS.items():
        if name.startswith(prefixes):
            return part
    return None


def load(mutants: Path) -> dict[str, int | None]:
    """Every mutant's name and exit code (``None``: not checked) from mutmut's ``.meta`` files."""
    codes: dict[str, int | None] = {}
    metas = sorted(mutants.rglob("*.meta"))
    if not metas:
        sys.exit(f"no mutmut results under {mutants}: run `mutmut run` (or a sample of it) first")
    for meta in metas:
        codes.update(json.loads(meta.read_text())["exit_code_by_key"])
    return codes


def sample(codes: dict[str, int | None], fraction: float, least: int, seed: int) -> list[str]:
    """``fraction`` of each part's mutants, at least ``least`` (all of a smaller part), drawn
    without replacement by a generator seeded with ``seed``."""
    by_part = defaultdict(list)
    for name in sorted(codes):
        if (part := part_of(name)) is not None:
            by_part[part].append(name)
    rng = random.Random(seed)
    out = []
    for part in PARTS:
        names = by_part[part]
        out += rng.sample(names, min(max(least, math.ceil(fraction * len(names))), len(names)))
    return out


def wilson(k: int, n: int) -> tuple[float, float]:
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return ci.low, ci.high


def score(codes: dict[str, int | None], chosen: list[str]) -> list[dict]:
    """One row a part and one for the whole: mutants, sampled, checked, detected and the estimate."""
    population = defaultdict(int)
    for name in codes:
        if (part := part_of(name)) is not None:
            population[part] += 1
    unknown = [n for n in chosen if n not in codes]
    if unknown:
        sys.exit(f"{len(unknown)} sampled mutants are not in mutmut's results (first: {unknown[0]}); "
                 "the source changed since the sample was drawn: draw it again")
    rows, total = [], sum(population.values())
    est = var = 0.0
    for part in PARTS:
        names = [n for n in chosen if part_of(n) == part]
        checked = [n for n in names if codes[n] is not None]
        det = sum(codes[n] in DETECTED for n in checked)
        surv = sum(codes[n] == 0 for n in checked)
        n, N = len(checked), population[part]
        p = det / n if n else math.nan
        lo, hi = wilson(det, n) if n else (math.nan, math.nan)
        rows.append(dict(part=part, mutants=N, sampled=len(names), checked=n, detected=det, survived=surv,
                         no_tests=n - det - surv, score=p, low=lo, high=hi))
        if n:
            w = N / total
            est += w * p
            var += w * w * p * (1 - p) / max(n - 1, 1) * (1 - n / N)
    half = 1.96 * math.sqrt(var)
    rows.append(dict(part="all (weighted by mutants)", mutants=total, sampled=len(chosen),
                     checked=sum(r["checked"] for r in rows), detected=sum(r["detected"] for r in rows),
                     survived=sum(r["survived"] for r in rows), no_tests=sum(r["no_tests"] for r in rows),
                     score=est, low=est - half, high=est + half))
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=("sample", "score"))
    p.add_argument("--fraction", type=float, default=0.05, help="the share of each part's mutants drawn")
    p.add_argument("--least", type=int, default=80, help="drawn from each part at least (all of a smaller part)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sample", type=Path, help="score: the file of names `sample` wrote")
    p.add_argument("--mutants", type=Path, default=ROOT / "mutants", help="mutmut's folder")
    a = p.parse_args()
    codes = load(a.mutants)
    if a.what == "sample":
        if not 0 < a.fraction <= 1 or a.least < 1:
            p.error(f"--fraction must be in (0, 1] and --least at least 1, got {a.fraction} and {a.least}")
        print("\n".join(sample(codes, a.fraction, a.least, a.seed)))
        return 0
    if a.sample is None:
        p.error("score needs --sample FILE (the names `sample` printed)")
    chosen = [ln.strip() for ln in a.sample.read_text().splitlines() if ln.strip()]
    print("| part | mutants | sampled | checked | detected | survived | no test | score (95% CI) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in score(codes, chosen):
        print(f"| {r['part']} | {r['mutants']} | {r['sampled']} | {r['checked']} | {r['detected']} | {r['survived']} "
              f"| {r['no_tests']} | {100 * r['score']:.1f}% [{100 * r['low']:.1f}, {100 * r['high']:.1f}] |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
