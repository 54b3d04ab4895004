"""The height the hand leaves free above the grasp plane (the paper's §2.3 "allowed height",
Q_height's argument): the free slab under the collision boxes, from the link poses of the
forward kinematics (:mod:`service.core.kinematics.tree`). Compiled.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.hand.arrays import FloatArray, KinematicArrays

NO_LIMIT_HEIGHT = 1.0  # m: reported as allowed height when no geometry lies over the object


@njit(cache=True, nogil=True)
def allowed_height(
    kin: KinematicArrays,
    half_width: float,
    wrist_rot: FloatArray,
    wrist_pos: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> float:
    """Height of the free slab |x| ≤ w/2, 0 ≤ z ≤ h under the hand's collision boxes.

    The boxes are exact: the lowest point of a box inside the column |x| ≤ w/2 is one of its
    vertices in the column or a crossing of one of its edges with x = ±w/2. A box reaching
    below the grasp plane inside the column means no height fits (0). ``rot``/``pos`` are the
    palm-frame link poses; the wrist pose maps the palm into the object frame.
    """
    best = NO_LIMIT_HEIGHT
    vx = np.empty(8)
    vz = np.empty(8)
    ax = np.empty(3)
    az = np.empty(3)
    for b in range(kin.box_link.shape[0]):
        k = kin.box_link[b]
        # box centre and axes in the object frame
        cx = 0.0
        cz = 0.0
        for i in range(3):
            c_palm = pos[k, i]
            for j in range(3):
                c_palm += rot[k, i, j] * kin.box_pos[b, j]
            cx += wrist_rot[0, i] * c_palm
            cz += wrist_rot[2, i] * c_palm
        cx += wrist_pos[0]
        cz += wrist_pos[2]
        # cull by the bounding sphere: wholly beside the column, or above the best so far
        radius = math.sqrt(
            kin.box_half[b, 0] ** 2 + kin.box_half[b, 1] ** 2 + kin.box_half[b, 2] ** 2
        )
        if abs(cx) - radius > half_width or cz - radius >= best:
            continue
        for e in range(3):  # object-frame x and z of each half edge of the box
            dx = 0.0
            dz = 0.0
            for i in range(3):
                d_palm = 0.0
                for j in range(3):
                    d_palm += rot[k, i, j] * kin.box_rot[b, j, e]
                dx += wrist_rot[0, i] * d_palm
                dz += wrist_rot[2, i] * d_palm
            ax[e] = dx * kin.box_half[b, e]
            az[e] = dz * kin.box_half[b, e]
        for v in range(8):
            sx = 1.0 if v & 1 else -1.0
            sy = 1.0 if v & 2 else -1.0
            sz = 1.0 if v & 4 else -1.0
            vx[v] = cx + sx * ax[0] + sy * ax[1] + sz * ax[2]
            vz[v] = cz + sx * az[0] + sy * az[1] + sz * az[2]
        low = np.inf
        for v in range(8):
            if abs(vx[v]) <= half_width and vz[v] < low:
                low = vz[v]
            for e in range(3):
                u = v | (1 << e)
                if u == v:
                    continue
                for side in (-half_width, half_width):
                    da = vx[v] - side
                    db = vx[u] - side
                    if da * db < 0.0:
                        t = da / (da - db)
                        z = vz[v] + t * (vz[u] - vz[v])
                        if z < low:
                            low = z
        if low < best:
            best = low
    return max(best, 0.0)
