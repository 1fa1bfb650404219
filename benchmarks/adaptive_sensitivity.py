"""Why the adaptive law tracks worse than the fixed-gain one with the paper's gains.

    python benchmarks/adaptive_sensitivity.py

Runs adaptive_vsc on the paper scenario with the paper's gains and with one interpretation
changed at a time (dead-zone thresholds, initial rho_hat, adaptation rate, episode length),
and prints the tracking and force metrics and the final rho_hat. Used by
docs/reproducing-the-paper.md.
"""

from __future__ import annotations

from functools import partial

from baselines import VSCGains, adaptive_vsc
from crobot_gym.evaluation import evaluate

CASES = {
    "paper gains (dead zone 0.2/0.4)": (VSCGains.paper(), 5.0),
    "dead zone 0.05/0.1": (VSCGains(modulation_inner=0.05, modulation_outer=0.1), 5.0),
    "no dead zone": (VSCGains(modulation_inner=0.0, modulation_outer=1e-9), 5.0),
    "no dead zone, 20 s episode": (VSCGains(modulation_inner=0.0, modulation_outer=1e-9), 20.0),
    "paper gains, 20 s episode": (VSCGains.paper(), 20.0),
    "eta x10": (VSCGains(eta=(45.0, 45.0, 45.0)), 5.0),
    "rho_hat(0) = rho_d = (3.5, 3.5, 20)": (VSCGains(rho0=(3.5, 3.5, 20.0)), 5.0),
}


def main() -> None:
    print("| variant | tracking_rms_deg | tracking_final_deg | force_max [N/m] | final rho_hat |")
    print("|---|---|---|---|---|")
    lines = {}
    for duration in dict.fromkeys(d for _, d in CASES.values()):  # the variants of one length: one batch
        cases = {name: partial(adaptive_vsc, gains=gains) for name, (gains, d) in CASES.items() if d == duration}
        res = evaluate(cases, env_kwargs={"duration": duration}, keep_rollouts=True)
        for rec in res.records:
            name = rec["controller"]
            rho = res.rollouts[(name, "paper", 0, "analytic")].signals["rho_hat"][-1]
            lines[name] = (f"| {name} | {rec['tracking_rms_deg']:.3f} | {rec['tracking_final_deg']:.3f} | "
                           f"{rec['force_max']:.3f} | ({rho[0]:.2f}, {rho[1]:.2f}, {rho[2]:.2f}) |")  # fmt: skip
    print("\n".join(lines[name] for name in CASES))


if __name__ == "__main__":
    main()
