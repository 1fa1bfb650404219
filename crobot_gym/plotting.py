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

#: Okabe & Ito's colour-blind-safe palette (their yellow left out: too light on white).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
LINE_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)), (0, (1, 1)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def _registered_order() -> list[str]:
    """Every registered policy by its factory's ``rank`` (the evaluation's default order),
    installed or not, so a controller's style does not depend on what else is installed."""
    from crobot_gym.evaluation.registry import get_policy_factory, list_policies

    ranked = []
    for name in list_policies():
        try:
            ranked.append((getattr(get_policy_factory(name), "rank", float("inf")), name))
        except Exception:  # noqa: BLE001 - a plugin that does not load still keeps its place
            ranked.append((float("inf"), name))
    return [n for _, n in sorted(ranked)]


def controller_styles(names) -> dict[str, dict]:
    """``{name: {"color", "linestyle", "marker"}}``, the same for a controller in every figure:
    registered controllers and policies take their place in the default order (the paper's
    adaptive law first, solid blue; its fixed-gain law second, dashed vermillion), others
    (policy files) follow in the order given. Seven colours and seven line styles: past
    seven, a colour comes back with another line style."""
    order = _registered_order()
    order += [n for n in names if n not in order]
    out = {}
    for n in names:
        i = order.index(n)
        out[n] = {"color": PALETTE[i % len(PALETTE)], "linestyle": LINE_STYLES[(i + i // len(PALETTE)) % len(LINE_STYLES)],
                  "marker": MARKERS[i % len(MARKERS)]}  # fmt: skip
    return out


def _legend_outside(ax, **kw) -> None:
    """The legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False, fontsize=9, **kw)


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('Figures need matplotlib: pip install matplotlib (a dependency of crobot-gym: reinstall it with pip install -e .)') from exc
    return plt


def plain_log_axis(axis) -> None:
    """Decade ticks of a log axis as plain numbers (``0.01``, ``100``): the default labels are
    mathtext, which the figures turn off (:func:`_plain_text`)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _plain_text(fn):
    """Run a figure function with matplotlib's mathtext off: scenario and controller names are
    shown as written (a name like ``a$x$b`` is text, never a formula that fails to parse); log
    axes label their ticks with :func:`plain_log_axis`."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context({"text.parse_math": False}):
            return fn(*args, **kwargs)

    return wrapper


def _with_t0(r: Rollout, values: np.ndarray, initial) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([[0.0], r.t]), np.concatenate([[initial], values])


def _context(scenario: str, seed, backend: str | None) -> str:
    parts = [f"scenario {scenario}"]
    if seed is not None:
        parts.append(f"seed {seed}")
    if backend:
        parts.append(f"{backend} backend")
    return ", ".join(parts)


@_plain_text
def paper_figures(rollouts: dict[str, Rollout], out_dir: str | Path, scenario: str = "paper", *,
                  seed: int | None = None, backend: str | None = None, prefix: str | None = None,
                  force_unit: str | None = None) -> list[Path]:  # fmt: skip
    """Write the Section 4 figures for ``{controller: rollout}`` of one scenario, seed and
    backend (named in each title); return the file paths, ``<prefix>_fig<k>_<what>.png``
    (``prefix`` defaults to the scenario). ``force_unit``: the unit of lambda, as the episodes'
    records carry it; without it the scenario is looked up by name (N/m if it is not registered)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = _PaperFigures(rollouts, out, prefix or scenario, _context(scenario, seed, backend))
    figs.desired_trajectory()
    figs.per_controller("fig4_tracking_error", "Fig. 4: tracking error", "e_m = q1 - q1d [deg]",
                        lambda r: _with_t0(r, np.degrees(r.tracking_error), 0.0))  # fmt: skip
    if force_unit is None:  # the scenario's surface says it; N/m for one built in code and not registered
        from crobot_gym.episodes import force_unit as unit_of

        force_unit = unit_of(scenario, default="N/m")
    figs.per_controller("fig5_contact_force", "Fig. 5: contact force", f"lambda [{force_unit}]",
                        lambda r: _with_t0(r, r.obs[:, 4], r.obs0[4]),
                        ref=lambda r: _with_t0(r, r.obs[:, 8], r.obs0[8]))  # fmt: skip
    figs.per_controller("fig6_torque_joint1", "Fig. 6: torque at joint 1", "u1 [N m]", lambda r: (r.t, r.u[:, 0]))
    figs.per_controller("fig7_torque_joint2", "Fig. 7: torque at joint 2", "u2 [N m]", lambda r: (r.t, r.u[:, 1]))
    figs.adapted_parameters()
    return figs.paths


class _PaperFigures:
    """:func:`paper_figures`' figures, one method a kind, each saved as ``<prefix>_<name>.png``."""

    def __init__(self, rollouts: dict[str, Rollout], out: Path, prefix: str, context: str):
        self.plt, self.rollouts, self.out, self.prefix, self.context = _plt(), rollouts, out, prefix, context
        self.styles = controller_styles(list(rollouts))
        self.first = next(iter(rollouts.values()))
        self.paths: list[Path] = []

    def save(self, fig, name: str) -> None:
        p = self.out / f"{self.prefix}_{name}.png"
        fig.savefig(p, dpi=100, bbox_inches="tight")
        self.plt.close(fig)
        self.paths.append(p)

    def desired_trajectory(self) -> None:
        fig, ax = self.plt.subplots(figsize=(7.0, 3.2), layout="constrained")
        t, q1d = _with_t0(self.first, self.first.obs[:, 5], self.first.obs0[5])
        ax.plot(t, np.degrees(q1d), "k")
        ax.set(xlabel="t [s]", ylabel="q1d [deg]", title=f"Fig. 3: desired trajectory\n{self.context}")
        ax.grid(alpha=0.3)
        self.save(fig, "fig3_desired_trajectory")

    def per_controller(self, name, title, ylabel, getter, ref=None) -> None:
        """One line per controller of ``getter(rollout) -> (t, y)``, and ``ref``'s in grey."""
        fig, ax = self.plt.subplots(figsize=(8.5, 3.4), layout="constrained")
        for ctrl, r in self.rollouts.items():
            t, y = getter(r)
            st = self.styles[ctrl]
            ax.plot(t, y, color=st["color"], linestyle=st["linestyle"], label=ctrl, lw=1.4)
        if ref is not None:
            t, y = ref(self.first)
            ax.plot(t, y, color="0.55", lw=2.5, alpha=0.6, label="reference", zorder=0)
        ax.set(xlabel="t [s]", ylabel=ylabel, title=f"{title}\n{self.context}")
        _legend_outside(ax)
        ax.grid(alpha=0.3)
        self.save(fig, name)

    def adapted_parameters(self) -> None:
        """Fig. 8: one panel per adapted gain, one colour and line per controller that adapts
        (none drawn when no controller does)."""
        adaptive = {c: r for c, r in self.rollouts.items() if "rho_hat" in r.signals}
        if not adaptive:
            return
        k = max(r.signals["rho_hat"].shape[1] for r in adaptive.values())
        fig, axes = self.plt.subplots(k, 1, figsize=(8.5, 1.9 * k + 0.8), sharex=True, layout="constrained")
        axes = np.atleast_1d(axes)
        for ctrl, r in adaptive.items():
            rho, st = r.signals["rho_hat"], self.styles[ctrl]
            for i in range(rho.shape[1]):
                axes[i].plot(r.t, rho[:, i], color=st["color"], linestyle=st["linestyle"], lw=1.4, label=ctrl)
        for i, ax in enumerate(axes):
            ax.set_ylabel(f"rho_hat{i + 1}")
            ax.grid(alpha=0.3)
        axes[0].set_title(f"Fig. 8: adapted parameters\n{self.context}")
        axes[-1].set_xlabel("t [s]")
        _legend_outside(axes[0])
        self.save(fig, "fig8_adapted_parameters")


@_plain_text
def summary_figure(rows: list[dict], metrics: list[str], path: str | Path, title: str | None = None) -> Path:
    """Aggregates as interval plots (as rliable draws them): one panel per metric, one band
    per scenario (and backend), each controller a marker at its mean across seeds with its 95%
    confidence interval as a bar; a log axis where values span more than two decades."""
    plt = _plt()
    keys = list(dict.fromkeys((r["scenario"], r["backend"]) for r in rows))
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    by = {(r["scenario"], r["backend"], r["controller"]): r for r in rows}
    styles = controller_styles(ctrls)
    height = max(3.0, 0.22 * len(keys) * max(len(ctrls), 3) * 0.55 + 1.6)
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics) + 0.8, height), sharey=True, layout="constrained")
    axes = np.atleast_1d(axes)
    band = 0.8 / max(len(ctrls), 1)
    for ax, m in zip(axes, metrics):
        for j, c in enumerate(ctrls):
            ys, xs, es = [], [], []
            for i, k in enumerate(keys):
                r = by.get((*k, c))
                if r is not None:
                    ys.append(i + (j - (len(ctrls) - 1) / 2) * band)
                    xs.append(r[m])
                    es.append(r.get(m + "_ci95", 0.0) if r["n"] > 1 else 0.0)
            st = styles[c]
            ax.errorbar(xs, ys, xerr=es, fmt=st["marker"], color=st["color"], ms=4.5, elinewidth=1.4, capsize=0,
                        label=c)  # fmt: skip
        vals = [r[m] for r in rows]
        if vals and min(vals) > 0 and max(vals) / min(vals) > 100:
            ax.set_xscale("log")
            plain_log_axis(ax.xaxis)
        for i in range(1, len(keys)):
            ax.axhline(i - 0.5, color="0.85", lw=0.8)
        ax.set_xlabel(m)
        ax.grid(alpha=0.3, axis="x")
    labels = [s if b == "analytic" else f"{s} ({b})" for s, b in keys]
    axes[0].set_yticks(range(len(keys)), labels)
    axes[0].set_ylim(len(keys) - 0.5, -0.5)
    n = rows[0]["n"] if rows and all(r["n"] == rows[0]["n"] for r in rows) else None
    sub = f"mean and 95% CI over {n} seeds" if n and n > 1 else ("one seed: no interval" if n == 1 else "mean and 95% CI over seeds")
    fig.suptitle(f"{title + ': ' if title else ''}{sub}")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=min(len(ctrls), 4), frameon=False)
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
