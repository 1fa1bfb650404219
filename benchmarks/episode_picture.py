"""One episode of the paper scenario in one picture (the README's opening figure).

    python benchmarks/episode_picture.py            # writes docs/figures/episode.png

Left: the arm at six instants of the episode's motion (0 to 2.5 s, every 0.5 s) on the circle it is held on, the end-effector's path
and the desired point, drawn from the recorded joint angles. Right, against time: the free
joint's angle and its reference, the contact force λ and its reference λ_d, and the two torques,
for the paper's adaptive controller and computed torque.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("adaptive_vsc", "computed_torque")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "docs" / "figures" / "episode.png"))
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crobot_gym.evaluation import evaluate
    from crobot_gym.evaluation.jobs import make_env
    from crobot_gym.plotting import controller_styles

    result = evaluate(list(CONTROLLERS), ["paper"], [0], keep_rollouts=True)
    rollouts = {c: result.rollouts[(c, "paper", 0, "analytic")] for c in CONTROLLERS}
    model = make_env("paper").unwrapped.control_context.nominal
    styles = controller_styles(list(CONTROLLERS))

    fig = plt.figure(figsize=(11, 4.6), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1, 1.5])
    ax = fig.add_subplot(grid[:, 0])
    r = rollouts["adaptive_vsc"]
    q1, q2 = r.obs[:, 0], r.obs[:, 1]
    th = np.linspace(0, 2 * np.pi, 400)
    cx, cy = model.surface.focus
    ax.plot(cx + model.surface.size * np.cos(th), cy + model.surface.size * np.sin(th), color="0.75", lw=6, zorder=0,
            label="the circle (the surface)")  # fmt: skip
    ee = np.array([model.arm.forward_kinematics(a, b) for a, b in zip(q1, q2)])
    ax.plot(ee[:, 0], ee[:, 1], color=styles["adaptive_vsc"]["color"], lw=1.5, label="end-effector path")
    for k, i in enumerate(np.searchsorted(r.t, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5])):  # the reference moves until 2.5 s
        elbow, tip = model.arm.elbow(q1[i]), model.arm.forward_kinematics(q1[i], q2[i])
        shade = 0.25 + 0.6 * (1 - k / 5)
        ax.plot([0, elbow[0], tip[0]], [0, elbow[1], tip[1]], "-o", color=(shade, shade, shade), lw=2.5, ms=4, zorder=2)
        ax.annotate(f"{r.t[i]:.1f} s", tip, textcoords="offset points", xytext=(6, -10), fontsize=8)
    ax.plot([0], [0], "ks", ms=7)
    ax.set_aspect("equal")
    ax.invert_yaxis()  # gravity acts along +y of the model frame, as in the paper: drawn downward
    ax.set(title="the arm held on the circle (adaptive_vsc)", xlabel="x [m]", ylabel="y [m] (gravity down)")
    ax.legend(loc="upper right", fontsize=8)

    panels = [("free joint q1 [deg]", lambda x: np.degrees(x.obs[:, 0]), lambda x: np.degrees(x.obs[:, 5]), "q1d"),
              ("contact force λ [N/m]", lambda x: x.obs[:, 4], lambda x: x.obs[:, 8], "λ_d"),
              ("torques u1, u2 [N m]", None, None, None)]  # fmt: skip
    for row, (title, value, ref, ref_name) in enumerate(panels):
        a = fig.add_subplot(grid[row, 1])
        for c, ro in rollouts.items():
            color = styles[c]["color"]
            if value is None:
                a.plot(ro.t, ro.u[:, 0], color=color, lw=1, label=f"{c} u1")
                a.plot(ro.t, ro.u[:, 1], color=color, lw=1, ls="--", label=f"{c} u2")
            else:
                a.plot(ro.t, value(ro), color=color, lw=1.2, label=c)
        if ref is not None:
            a.plot(r.t, ref(r), color="k", lw=1, ls=":", label=ref_name)
        a.set_ylabel(title, fontsize=8)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=3, loc="best")
        if row == 2:
            a.set_xlabel("t [s]")
    fig.suptitle("ConstrainedArm-v1, the paper scenario: track q1d along the circle while pressing on it with λ_d", fontsize=10)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
