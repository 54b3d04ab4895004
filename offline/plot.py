"""Figures of one grasp: the hand's collision boxes and the object (the paper's Fig. 10)."""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from service.core.hand.model import HandModel
from service.core.kinematics.tree import collision_geometry
from service.core.solve.configurations import Configurations

_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count("1") == 1]


def box_corners(model: HandModel, configs: Configurations, i: int = 0) -> list[np.ndarray]:
    """(8, 3) corners of every collision box in the object frame for configuration ``i``."""
    g = collision_geometry(
        model, configs.joints[i], configs.wrist_rotation[i], configs.wrist_position[i]
    )
    signs = np.array([[1 if v & m else -1 for m in (1, 2, 4)] for v in range(8)], dtype=float)
    return [
        g.box_centre[b] + (signs * g.box_half[b]) @ g.box_rot[b].T for b in range(len(g.box_link))
    ]


def plot_grasp(model: HandModel, configs: Configurations, path: str, i: int = 0) -> None:
    """Draw configuration ``i`` in two views (x-z and x-y of O) with the object slab."""
    h = float(configs.heights[i])
    w = float(configs.widths[i])
    boxes = box_corners(model, configs, i)
    tips = configs.tip_centres[i]
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))
    for ax, (a, b, label) in zip(axes, [(0, 2, "z"), (0, 1, "y")], strict=True):
        for corners in boxes:
            for e0, e1 in _EDGES:
                ax.plot(corners[[e0, e1], a], corners[[e0, e1], b], color="0.25", lw=0.8)
        colours = ["tab:red", "tab:blue", "tab:green", "tab:orange"]
        for f, (colour, finger) in enumerate(zip(colours, model.grasping_fingers, strict=True)):
            radius = finger.tip.radius if finger.tip is not None else 0.0
            circle = plt.Circle((tips[f, a], tips[f, b]), radius, color=colour, alpha=0.6)
            ax.add_patch(circle)
        if b == 2:
            ax.add_patch(plt.Rectangle((-w / 2, 0), w, h, color="tab:cyan", alpha=0.3))
            ax.axhline(configs.allowed_height[i], color="tab:cyan", ls="--", lw=0.8)
        else:
            ax.axvspan(-w / 2, w / 2, color="tab:cyan", alpha=0.3)
        ref = configs.reference_points[i]
        ax.plot(ref[a], ref[b], "k*", ms=10)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(f"{label} (m)")
        ax.grid(alpha=0.3)
    q = configs.q[i]
    fig.suptitle(
        f"{model.name}: width {w * 1000:.0f} mm, height {h * 1000:.0f} mm, Q = {q:.3g}, "
        f"allowed height {configs.allowed_height[i] * 1000:.1f} mm"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
