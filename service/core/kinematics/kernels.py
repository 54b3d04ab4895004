"""Compiled kernels: forward kinematics, the allowed height, and the quality factors.

Scalar code compiled by numba: one configuration costs microseconds, and the batch functions
are plain loops over the same code, so a single query and a sweep of 100,000 run one
implementation. The hand enters as a :class:`service.core.hand.canonical.HandArrays`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.hand.canonical import FloatArray, HandArrays

NO_LIMIT_HEIGHT = 1.0  # m: reported as allowed height when no geometry lies over the object


@njit(cache=True, nogil=True)
def axis_rotation(axis: FloatArray, angle: float, out: FloatArray) -> None:
    """Rodrigues: rotation by ``angle`` about the unit ``axis`` (3,), into ``out`` (3, 3)."""
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    out[0, 0] = c + x * x * v
    out[0, 1] = x * y * v - z * s
    out[0, 2] = x * z * v + y * s
    out[1, 0] = y * x * v + z * s
    out[1, 1] = c + y * y * v
    out[1, 2] = y * z * v - x * s
    out[2, 0] = z * x * v - y * s
    out[2, 1] = z * y * v + x * s
    out[2, 2] = c + z * z * v


@njit(cache=True, nogil=True)
def link_poses(
    q: FloatArray, hand: HandArrays, rot: FloatArray, pos: FloatArray, work: FloatArray
) -> None:
    """Poses of every link in the root frame for joint angles ``q`` (n,).

    Writes rotations into ``rot`` (L, 3, 3) and origins into ``pos`` (L, 3); ``work`` is a
    (2, 3, 3) scratch array.
    """
    n = hand.link_parent.shape[0]
    rot[0] = np.eye(3)
    pos[0] = 0.0
    joint = work[0]
    for k in range(1, n):
        p = hand.link_parent[k]
        for i in range(3):
            pos[k, i] = pos[p, i]
            for j in range(3):
                pos[k, i] += rot[p, i, j] * hand.link_pos[k, j]
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    acc += rot[p, i, m] * hand.link_rot[k, m, j]
                work[1, i, j] = acc
        if hand.link_q[k] >= 0:
            axis_rotation(hand.link_axis[k], q[hand.link_q[k]], joint)
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for m in range(3):
                        acc += work[1, i, m] * joint[m, j]
                    rot[k, i, j] = acc
        else:
            rot[k] = work[1]


@njit(cache=True, nogil=True)
def pose_scratch(hand: HandArrays) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Scratch arrays for :func:`link_poses`, allocated once per batch: rot, pos, work."""
    n_links = hand.link_parent.shape[0]
    return np.zeros((n_links, 3, 3)), np.zeros((n_links, 3)), np.zeros((2, 3, 3))


@njit(cache=True, nogil=True)
def link_poses_many(q: FloatArray, hand: HandArrays, out: FloatArray) -> None:
    """Batch of :func:`link_poses`: ``q`` (m, n) → ``out`` (m, L, 4, 4) root-frame poses."""
    n_links = hand.link_parent.shape[0]
    rot, pos, work = pose_scratch(hand)
    for s in range(q.shape[0]):
        link_poses(q[s], hand, rot, pos, work)
        for k in range(n_links):
            out[s, k, :3, :3] = rot[k]
            out[s, k, :3, 3] = pos[k]
            out[s, k, 3, :] = 0.0
            out[s, k, 3, 3] = 1.0


def link_poses_batch(q: FloatArray, hand: HandArrays) -> FloatArray:
    """Root-frame poses (m, L, 4, 4) of every link for joint angles ``q`` (m, n)."""
    q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, hand.limits.shape[0])
    out = np.empty((q.shape[0], hand.link_parent.shape[0], 4, 4))
    link_poses_many(q, hand, out)
    return out


# --------------------------------------------------------------------------- quality (§2.3)
@njit(cache=True, nogil=True)
def joint_quality(theta: float, lo: float, hi: float, decay: float) -> float:
    """1 at the range centre, linear to 0.5 at the bounds, 0.5·exp(-decay·excess) outside."""
    half = 0.5 * (hi - lo)
    d = abs(theta - 0.5 * (lo + hi))
    if d <= half:
        return 1.0 - 0.5 * d / half
    return 0.5 * math.exp(-decay * (d - half))


@njit(cache=True, nogil=True)
def tip_quality(theta: float, lo: float, hi: float, decay: float) -> float:
    """As :func:`joint_quality` but quadratic inside the range (the paper's fingertip rule)."""
    half = 0.5 * (hi - lo)
    d = abs(theta - 0.5 * (lo + hi))
    if d <= half:
        r = d / half
        return 1.0 - 0.5 * r * r
    return 0.5 * math.exp(-decay * (d - half))


@njit(cache=True, nogil=True)
def height_quality(allowed: float, desired: float, decay: float) -> float:
    """1 when the allowed height reaches the desired one, exp(-decay·shortfall) otherwise."""
    if allowed >= desired:
        return 1.0
    return math.exp(-decay * (desired - allowed))


# ------------------------------------------------------------------------- allowed height
@njit(cache=True, nogil=True)
def allowed_height(
    hand: HandArrays,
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
    for b in range(hand.box_link.shape[0]):
        k = hand.box_link[b]
        # box centre and axes in the object frame
        cx = 0.0
        cz = 0.0
        for i in range(3):
            c_palm = pos[k, i]
            for j in range(3):
                c_palm += rot[k, i, j] * hand.box_pos[b, j]
            cx += wrist_rot[0, i] * c_palm
            cz += wrist_rot[2, i] * c_palm
        cx += wrist_pos[0]
        cz += wrist_pos[2]
        # cull by the bounding sphere: wholly beside the column, or above the best so far
        radius = math.sqrt(
            hand.box_half[b, 0] ** 2 + hand.box_half[b, 1] ** 2 + hand.box_half[b, 2] ** 2
        )
        if abs(cx) - radius > half_width or cz - radius >= best:
            continue
        for e in range(3):  # object-frame x and z of each half edge of the box
            dx = 0.0
            dz = 0.0
            for i in range(3):
                d_palm = 0.0
                for j in range(3):
                    d_palm += rot[k, i, j] * hand.box_rot[b, j, e]
                dx += wrist_rot[0, i] * d_palm
                dz += wrist_rot[2, i] * d_palm
            ax[e] = dx * hand.box_half[b, e]
            az[e] = dz * hand.box_half[b, e]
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
