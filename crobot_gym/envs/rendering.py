"""A light 2-D drawing of the arm, the surface and the contact force (NumPy only).

The picture puts the model frame's +y (the direction of gravity in the paper's model) downward,
so the arm is drawn the way gravity pulls it.
"""

from __future__ import annotations

import numpy as np

from crobot_gym.model.constrained import ConstrainedModel

SIZE = 400
_BG, _SURF, _LINK, _JOINT, _FORCE, _DES = (
    (255, 255, 255), (120, 120, 120), (40, 90, 200), (20, 20, 20), (220, 50, 30), (30, 160, 60),
)


def draw_arm(model: ConstrainedModel, obs: np.ndarray, info: dict, size: int = SIZE) -> np.ndarray:
    """Return an ``(size, size, 3)`` uint8 frame for observation ``obs``."""
    p = model.params
    reach = p.l1 + p.l2
    cx, cy = model.surface.focus
    extent = 1.15 * max(reach, abs(cx) + abs(cy) + model.surface.size)
    scale = size / (2 * extent)
    yy, xx = np.mgrid[0:size, 0:size]
    wx = (xx + 0.5) / scale - extent  # world x of each pixel
    wy = (yy + 0.5) / scale - extent  # world y, growing downward (gravity down)
    img = np.empty((size, size, 3), np.uint8)
    img[:] = _BG
    px = 1.0 / scale  # one pixel in metres

    with np.errstate(invalid="ignore", divide="ignore"):  # the curve phi = 0, any surface
        img[np.abs(model.surface.distance(wx, wy)) < 1.5 * px] = _SURF

    def segment(a, b, width, colour):
        a, b = np.asarray(a), np.asarray(b)
        d = b - a
        L2 = float(d @ d) or 1e-12
        s = np.clip(((wx - a[0]) * d[0] + (wy - a[1]) * d[1]) / L2, 0, 1)
        dist = np.hypot(wx - a[0] - s * d[0], wy - a[1] - s * d[1])
        img[dist < width * px] = colour

    def dot(c, radius, colour):
        img[np.hypot(wx - c[0], wy - c[1]) < radius * px] = colour

    q1, q2 = float(obs[0]), float(obs[1])
    elbow = model.arm.elbow(q1)
    ee = model.arm.forward_kinematics(q1, q2)
    q1d = float(obs[5])
    q2d = float(model.sigma(q1d))
    if np.isfinite(q2d):
        dot(model.arm.forward_kinematics(q1d, q2d), 6, _DES)
    segment((0.0, 0.0), elbow, 4, _LINK)
    segment(elbow, ee, 4, _LINK)
    for c in ((0.0, 0.0), elbow, ee):
        dot(c, 6, _JOINT)
    lam = float(obs[4])
    gx, gy = model.surface.grad(*ee)
    n = np.hypot(gx, gy) or 1.0
    length = 0.02 * lam  # 2 cm per N/m, along grad(phi): the force on the end-effector
    segment(ee, (ee[0] + length * gx / n, ee[1] + length * gy / n), 2.5, _FORCE)
    return img


class HumanWindow:
    """Shows frames in a matplotlib window (``render_mode="human"``)."""

    def __init__(self):
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover - depends on the install
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'render_mode="human" needs matplotlib: pip install matplotlib (a dependency of crobot-gym: reinstall it with pip install -e .)'
            ) from exc
        self._plt = plt
        self._fig, self._ax = plt.subplots()
        self._im = None
        self._ax.set_axis_off()

    def show(self, frame: np.ndarray, pause: float) -> None:
        if self._im is None:
            self._im = self._ax.imshow(frame)
        else:
            self._im.set_data(frame)
        self._plt.pause(pause)

    def close(self) -> None:
        self._plt.close(self._fig)
