"""Figures of recorded rollouts (matplotlib, loaded lazily; PNG files).

:func:`paper_figures` draws the figures of the paper's Section 4 for several controllers on one
scenario: Fig. 3 desired trajectory, Fig. 4 tracking error, Fig. 5 contact force lambda against
lambda_d, Figs. 6-7 torques at joints 1 and 2, Fig. 8 the adapted ``rho_hat`` (for policies that
expose it). As in the paper, the adaptive controller is solid and the fixed-gain one dashed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crobot_gym.rollout import Rollout

_LINES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (1, 1))]


def _style(names) -> dict:
    """A line style per controller, in the order given (the evaluation's default order puts
    the paper's adaptive law first, solid, and its fixed-gain law second, dashed, as the paper)."""
    return {n: _LINES[i % len(_LINES)] for i, n in enumerate(names)}


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('Figures need matplotlib: pip install matplotlib (a dependency of crobot-gym: reinstall it with pip install -e .)') from exc
    return plt


def _with_t0(r: Rollout, values: np.ndarray, initial) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([[0.0], r.t]), np.concatenate([[initial], values])


def paper_figures(rollouts: dict[str, Rollout], out_dir: str | Path, scenario: str = "paper") -> list[Path]:
    """Write the Section 4 figures for ``{controller: rollout}``; return the file paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    styles = _style(rollouts)

    def save(fig, name):
        p = out / f"{scenario}_{name}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    first = next(iter(rollouts.values()))
    fig, ax = plt.subplots(figsize=(6, 3.2))
    t, q1d = _with_t0(first, first.obs[:, 5], first.obs0[5])
    ax.plot(t, np.degrees(q1d), "k")
    ax.set(xlabel="t [s]", ylabel="q1d [deg]", title="Fig. 3: desired trajectory")
    save(fig, "fig3_desired_trajectory")

    def per_controller(name, title, ylabel, getter, ref=None):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for ctrl, r in rollouts.items():
            t, y = getter(r)
            ax.plot(t, y, linestyle=styles[ctrl], label=ctrl, lw=1.2)
        if ref is not None:
            t, y = ref(first)
            ax.plot(t, y, color="0.5", lw=0.8, label="reference")
        ax.set(xlabel="t [s]", ylabel=ylabel, title=title)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save(fig, name)

    per_controller("fig4_tracking_error", "Fig. 4: tracking error", "e_m = q1 - q1d [deg]",
                   lambda r: _with_t0(r, np.degrees(r.tracking_error), 0.0))
    per_controller("fig5_contact_force", "Fig. 5: contact force", "lambda [N/m]",
                   lambda r: _with_t0(r, r.obs[:, 4], r.obs0[4]),
                   ref=lambda r: _with_t0(r, r.obs[:, 8], r.obs0[8]))
    per_controller("fig6_torque_joint1", "Fig. 6: torque at joint 1", "u1 [N m]", lambda r: (r.t, r.u[:, 0]))
    per_controller("fig7_torque_joint2", "Fig. 7: torque at joint 2", "u2 [N m]", lambda r: (r.t, r.u[:, 1]))

    adaptive = {c: r for c, r in rollouts.items() if "rho_hat" in r.signals}
    if adaptive:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for ctrl, r in adaptive.items():
            rho = r.signals["rho_hat"]
            for i in range(rho.shape[1]):
                ax.plot(r.t, rho[:, i], linestyle=styles[ctrl], color=f"C{i}", label=f"{ctrl} rho{i + 1}")
        ax.set(xlabel="t [s]", ylabel="rho_hat", title="Fig. 8: adapted parameters")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
        save(fig, "fig8_adapted_parameters")
    return paths


def summary_figure(rows: list[dict], metrics: list[str], path: str | Path) -> Path:
    """One panel per metric: scenarios (and backends) on the x axis, controllers as grouped
    bars, 95% confidence intervals as error bars; a log scale where values span decades."""
    plt = _plt()
    keys = list(dict.fromkeys((r["scenario"], r["backend"]) for r in rows))
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    by = {(r["scenario"], r["backend"], r["controller"]): r for r in rows}
    fig, axes = plt.subplots(len(metrics), 1, figsize=(max(6.0, 0.55 * len(keys) * len(ctrls) / 2 + 2), 2.6 * len(metrics)))
    axes = np.atleast_1d(axes)
    width = 0.8 / len(ctrls)
    for ax, m in zip(axes, metrics):
        for j, c in enumerate(ctrls):
            xs, ys, es = [], [], []
            for i, k in enumerate(keys):
                r = by.get((*k, c))
                if r is not None:
                    xs.append(i + (j - (len(ctrls) - 1) / 2) * width)
                    ys.append(r[m])
                    es.append(r.get(m + "_ci95", 0.0))
            ax.bar(xs, ys, width, yerr=es, label=c, color=f"C{j}", capsize=2)
        vals = [abs(r[m]) for r in rows if r[m] != 0]
        if vals and min(vals) > 0 and max(vals) / min(vals) > 100 and all(r[m] > 0 for r in rows):
            ax.set_yscale("log")
        labels = [s if b == "analytic" else f"{s}\n{b}" for s, b in keys]
        ax.set_xticks(range(len(keys)), labels, rotation=45, ha="right", fontsize=7)
        ax.set_ylabel(m, fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=7, ncol=len(ctrls))
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
