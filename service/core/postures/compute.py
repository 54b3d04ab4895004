"""What a robot needs to execute a grasp answer: three postures and the wrist's approach.

For one solver row (:mod:`service.core.solve.layout`, frames in the object frame O) and the
hand's :class:`~service.core.hand.model.Execution` (clearance m, force N, stiffness N·m/rad):

- **grasp**: the row's joint angles, the fingertips on the faces.
- **pregrasp**: each grasping finger's flexion joints opened together by one angle δ ≥ 0, the
  reverse of the way they close (the last one closes the way that moves its tip along the pad
  normal of the contact frame that :mod:`service.core.hand.canonical` derives, the others by
  their signs in the finger's planar chain), each stopped at its limit. δ is the smallest
  opening at which the fingertip sphere's surface is at least the clearance from its face's
  plane (the thumb's x = −w/2, the others' x = +w/2) and none of the finger's turning geometry
  (the boxes on the links its flexion moves, and its fingertip sphere) meets the object volume
  V = {|x| ≤ w/2, z ≤ h}, any y: the object continues below the grasp plane z = 0. Found by
  Newton's method on the tip's gap from the grasp, or where a collision bounds it by a scan in
  SCAN_STEP cells and bisection to DELTA_TOL (:func:`_search_opening`). Every other joint stays
  as in the grasp. The clearance achieved is the smallest tip gap over the grasping fingers, 0 if
  one still meets V; it is less than asked only where the limits stop a finger.
- **squeeze**: the posture to command so that a position-controlled hand (joint torque
  τ = k·(q_command − q)) presses with the requested force: with the fingers held on the faces
  the command error is dq = Jᵀ f / k per finger (DexGraspNet's step), J the positional
  Jacobian (3 × the finger's joints) of its contact point moving with its tip link, in O. Each
  of index, middle and ring pushes with f = F·n, n = (−1, 0, 0) its push into the object; the
  thumb's f = −(their sum), so the internal forces balance (no net force on the object).
  Clamped to the joint limits; rest fingers stay.
- **approach**: the hand sits on O's +z side (its palm faces −z), so the wrist comes down
  along (0, 0, −1) from the pre-grasp wrist position ``grasp position + desired_distance·ẑ``
  (rotation: the grasp's) to the grasp pose, the hand in the pregrasp posture, then closes.
  As ``moveit_msgs/GripperTranslation``: ``desired_distance`` is the smallest retreat along
  +z at which every part of the hand (every collision box and fingertip sphere) in the
  pregrasp posture is at least the clearance above the object's top z = h; ``min_distance``
  the retreat that just brings the hand's lowest point to z = h.

Why the straight approach is collision-free: seen from the hand, the object volume at a
retreat s ≥ 0 is V shifted down by s, {|x| ≤ w/2, z ≤ h − s}, a subset of V itself, and it
only shrinks as s grows. The pregrasp posture at the grasp pose (s = 0) is clear of V: the
opened fingers by the search above; the palm, every other link and any rest finger's boxes
because a valid grasp leaves them clear (its allowed height, docs/geometry.md, is at least h,
and a box reaching below the grasp plane inside |x| ≤ w/2 leaves none). So the hand is clear
at every s on the way down; only then do the fingers close onto the faces.

Rows not solved give NaN postures in the batch form; the single form refuses them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import Execution, HandModel, derived
from service.core.hand.roles import DEFAULT_GRASP_TYPE, FINGER_ROLES, N_FINGERS, THUMB
from service.core.kinematics.rotations import about_axis
from service.core.kinematics.tree import (
    FloatArray,
    IntArray,
    KinematicArrays,
    kinematics_for,
    link_poses,
    lowest_along,
    point_jacobian,
)
from service.core.solve import ik, layout

NEWTON_STEPS = 8  # on the tip's gap: 2 or 3 reach ROOT_TOL from the grasp
SCAN_STEP = 0.05  # rad: pregrasp opening scan cell (a 1 cm clearance takes ~0.05-0.1 rad)
DELTA_TOL = 1e-4  # rad: the opening's bracket where its bound is a collision, not the tip
ROOT_TOL = 1e-7  # m: the tip's clearance above the one asked that ends a search
REACH_TOL = 1e-9  # m: the tip's clearance counts as reached to round-off
# m: the solver's precision. Geometry that meets the object by less counts as touching, not
# intersecting: the grasp touches by construction, and LEAP's rounded axes leave its tips up to
# 0.6 µm off their targets (hand.canonical.PARALLEL_TOL).
CONTACT_TOL = 1e-6
APPROACH = (0.0, 0.0, -1.0)  # the wrist's approach direction in O

# Layout of a postures row (one per answer; the joint vectors last, n = joints of the hand)
P_APPROACH = 0  # approach direction in O, 3
P_DESIRED = 3  # desired_distance, m
P_MIN = 4  # min_distance, m
P_WRIST = 5  # pre-grasp wrist position in O, 3
P_CLEARANCE = 8  # clearance the pregrasp achieves, m
P_CLAMPED = 9  # 1.0 when a squeeze joint was clamped at a limit
P_PREGRASP = 10  # pregrasp joint vector, n; the squeeze's follows it


def postures_row_size(n_joints: int) -> int:
    """Length of a postures row for a hand of ``n_joints`` actuated joints."""
    return P_PREGRASP + 2 * n_joints


class FingerArrays(NamedTuple):
    """The four grasping fingers (:data:`FINGER_ROLES` order) as the postures kernel reads
    them for one grasp type; rows are padded with -1 past each finger's count. A finger the
    type leaves out neither squeezes nor opens: it stays at rest."""

    joints: IntArray  # (fingers, J) joint-vector indices of every joint of the finger, root to tip
    open_q: IntArray  # (fingers, K) its flexion joints
    open_dir: FloatArray  # (fingers, K) the sign that opens each of them (the reverse of closing)
    moving: IntArray  # (fingers, M) links that turn with the flexion
    moving_m: IntArray  # (fingers, M) how many of the finger's flexion joints are above each
    boxes: IntArray  # (fingers, Bf) boxes on those links
    box_m: IntArray  # (fingers, Bf) how many of the finger's flexion joints are above each
    push: FloatArray  # (fingers,) each finger's push along O's x per unit force; 0: unused


def _padded(rows: list[list[int]], dtype: Any = np.int64, fill: float = -1) -> Any:
    width = max(1, *(len(r) for r in rows))
    out = np.full((len(rows), width), fill, dtype=dtype)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def build_finger_arrays(model: HandModel, kind: str = DEFAULT_GRASP_TYPE) -> FingerArrays:
    """Derive :class:`FingerArrays` for grasp type ``kind`` (uncached: use
    :func:`finger_arrays_for`)."""
    kin = kinematics_for(model)
    a = kin.arrays
    hand = arrays_for_model(model, kind)
    qindex = {name: i for i, name in enumerate(kin.joints)}
    rot, pos = np.empty((len(kin.links), 3, 3)), np.empty((len(kin.links), 3))
    link_poses(hand.rest, a, rot, pos)
    joints, open_q, open_dir, moving, moving_m, boxes, box_m = [], [], [], [], [], [], []
    for f, role in enumerate(FINGER_ROLES):
        finger = model.finger(role)
        flex = [qindex[n] for n, fn in zip(finger.joints, finger.functions, strict=True)
                if fn == "flexion"]  # fmt: skip
        count = int(hand.flex_count[f])
        assert [int(j) for j in hand.flex_q[f, :count]] == flex
        sign = hand.flex_sign[f, :count]
        # which way the last flexion joint closes: the tip centre's motion along its pad
        tip, last = int(a.sphere_link[f]), int(a.joint_link[flex[-1]])
        r_last = rot[last].T @ rot[tip]
        centre = r_last @ a.sphere_centre[f] + rot[last].T @ (pos[tip] - pos[last])
        pad = r_last @ hand.tip_frame[f][:, 0]
        closing = 1.0 if np.cross(a.link_axis[last], centre) @ pad > 0 else -1.0
        joints.append([qindex[n] for n in finger.joints])
        open_q.append(flex)
        open_dir.append([-closing * s * sign[-1] for s in sign])
        flex_links = [int(a.joint_link[j]) for j in flex]

        def above(link: int, flex_links: list[int] = flex_links) -> int:
            return sum(_descends(a.link_parent, link, k) for k in flex_links)

        turning = [k for k in range(len(kin.links)) if above(k) > 0]
        moving.append(turning)
        moving_m.append([above(k) for k in turning])
        on = [b for b, k in enumerate(a.box_link) if int(k) in turning]
        boxes.append(on)
        box_m.append([above(int(a.box_link[b])) for b in on])
    return FingerArrays(
        joints=_padded(joints),
        open_q=_padded(open_q),
        open_dir=_padded(open_dir, np.float64, 0.0),
        moving=_padded(moving),
        moving_m=_padded(moving_m),
        boxes=_padded(boxes),
        box_m=_padded(box_m),
        push=_pushes(hand.used),
    )


def _pushes(used: tuple[int, ...]) -> FloatArray:
    """Per unit force: each pressing finger pushes −1 along O's x, the thumb balances them."""
    push = np.zeros(N_FINGERS)
    for f in used:
        push[f] = len(used) - 1 if f == THUMB else -1.0
    return push


def _descends(parent: IntArray, link: int, ancestor: int) -> bool:
    """Whether ``link`` is ``ancestor`` or below it."""
    while link >= 0 and link != ancestor:
        link = int(parent[link])
    return link == ancestor


def finger_arrays_for(model: HandModel, kind: str = DEFAULT_GRASP_TYPE) -> FingerArrays:
    """:class:`FingerArrays` for grasp type ``kind``, derived once per model object
    (:func:`derived`)."""
    return derived(model, f"_posture_fingers_{kind}", lambda m: build_finger_arrays(m, kind))


# ------------------------------------------------------------------------------ kernels
# The search poses nothing: a finger's flexion joints turn about their axis lines at the grasp
# (the product of exponentials), so an opening costs a few rotations, and only the final one is
# written into the link poses. Numba counts a reference (an atomic operation) for each
# array a compiled call is handed and for each ``kin.field`` it evaluates, so the helpers run
# per opening step take plain arrays, those run once per finger are inlined, and every kernel
# takes the fields it reads out of the tuples once. (Inlining the per-step helpers too saves
# little time and multiplies the compile time.)


@njit(cache=True, nogil=True, inline="always")
def _grasp_lines(
    kin: KinematicArrays, fa: FingerArrays, f: int, rot: Any, pos: Any, lines: Any
) -> None:
    """Finger ``f``'s flexion axes and origins (``lines[0, k]``, ``lines[1, k]``) and its tip
    centre (``lines[2, 0]``) in the root frame, from the grasp's link poses."""
    open_q, joint_link, axis = fa.open_q, kin.joint_link, kin.link_axis
    sphere_link, centre = kin.sphere_link, kin.sphere_centre
    for i in range(open_q.shape[1]):
        j = open_q[f, i]
        if j < 0:
            break
        k = joint_link[j]
        for r in range(3):
            lines[0, i, r] = (
                rot[k, r, 0] * axis[k, 0] + rot[k, r, 1] * axis[k, 1] + rot[k, r, 2] * axis[k, 2]
            )
            lines[1, i, r] = pos[k, r]
    k = sphere_link[f]
    c0, c1, c2 = centre[f, 0], centre[f, 1], centre[f, 2]
    for r in range(3):
        lines[2, 0, r] = pos[k, r] + rot[k, r, 0] * c0 + rot[k, r, 1] * c1 + rot[k, r, 2] * c2


@njit(cache=True, nogil=True, inline="always")
def _finger_boxes(
    kin: KinematicArrays, fa: FingerArrays, f: int, rot: Any, pos: Any, boxes: Any
) -> int:
    """Finger ``f``'s turning boxes at the grasp, in the root frame, one row each of
    ``boxes``: the number of its flexion joints above, the centre, the half edges (row-major
    3x3, edge e a column). Returns how many."""
    on, box_m = fa.boxes, fa.box_m
    box_link, box_pos, box_rot, box_half = kin.box_link, kin.box_pos, kin.box_rot, kin.box_half
    count: Any = np.int64(0)  # not the literal 0: numba would compile its callees for it too
    for i in range(on.shape[1]):
        b = on[f, i]
        if b < 0:
            break
        k = box_link[b]
        boxes[i, 0] = box_m[f, i]
        for r in range(3):
            boxes[i, 1 + r] = (
                pos[k, r]
                + rot[k, r, 0] * box_pos[b, 0]
                + rot[k, r, 1] * box_pos[b, 1]
                + rot[k, r, 2] * box_pos[b, 2]
            )
            for e in range(3):
                boxes[i, 4 + 3 * r + e] = box_half[b, e] * (
                    rot[k, r, 0] * box_rot[b, 0, e]
                    + rot[k, r, 1] * box_rot[b, 1, e]
                    + rot[k, r, 2] * box_rot[b, 2, e]
                )
        count += 1
    return count


@njit(cache=True, nogil=True)
def _tip_gap(
    open_dir: Any, count: int, f: int, delta: float, room: Any, lines: Any, radius: float,
    hw: float, wr: Any, wp: Any, gs: Any,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Finger ``f`` (``count`` flexion joints, opening the ways ``open_dir[f]``) opened by
    ``delta`` (joint k by Δ_k = open_k · min(δ, room_k)): its tip's
    gap from its face's plane (the thumb's x = −hw, the others' +hw), the gap's derivative in
    δ, and the tip centre's x, z in O. Joint k turns about its axis line as the joints before
    it moved it, x ↦ R_k (x − o'_k) + o'_k; the motions so far are kept in ``gs[k]`` (3, 4)
    = [R | t], the rigid motion of every link below joint k. The tip's velocity is
    Σ open_k · a'_k × (p − o'_k) over the joints not yet at their limit."""
    cos_d = math.cos(delta)  # every joint short of its limit turns by ±δ
    sin_d = math.sin(delta)
    for i in range(count):
        # the line as the joints before moved it: a' = R a, o' = R o + t (into lines[3:5])
        for r in range(3):
            if i == 0:
                lines[3, i, r] = lines[0, i, r]
                lines[4, i, r] = lines[1, i, r]
            else:
                g0, g1, g2 = gs[i - 1, r, 0], gs[i - 1, r, 1], gs[i - 1, r, 2]
                lines[3, i, r] = g0 * lines[0, i, 0] + g1 * lines[0, i, 1] + g2 * lines[0, i, 2]
                lines[4, i, r] = gs[i - 1, r, 3] + (
                    g0 * lines[1, i, 0] + g1 * lines[1, i, 1] + g2 * lines[1, i, 2]
                )
        x, y, z = lines[3, i, 0], lines[3, i, 1], lines[3, i, 2]
        o0, o1, o2 = lines[4, i, 0], lines[4, i, 1], lines[4, i, 2]
        if delta < room[i]:
            c, s = cos_d, open_dir[f, i] * sin_d
        else:
            c, s = math.cos(room[i]), open_dir[f, i] * math.sin(room[i])
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = about_axis(x, y, z, c, s)
        for col in range(4):
            if i == 0:
                e0 = 1.0 if col == 0 else 0.0
                e1 = 1.0 if col == 1 else 0.0
                e2 = 1.0 if col == 2 else 0.0
            else:
                e0, e1, e2 = gs[i - 1, 0, col], gs[i - 1, 1, col], gs[i - 1, 2, col]
            if col == 3:
                e0, e1, e2 = e0 - o0, e1 - o1, e2 - o2
            gs[i, 0, col] = m00 * e0 + m01 * e1 + m02 * e2
            gs[i, 1, col] = m10 * e0 + m11 * e1 + m12 * e2
            gs[i, 2, col] = m20 * e0 + m21 * e1 + m22 * e2
        gs[i, 0, 3] += o0
        gs[i, 1, 3] += o1
        gs[i, 2, 3] += o2
    m = count - 1
    t0, t1, t2 = lines[2, 0, 0], lines[2, 0, 1], lines[2, 0, 2]
    p0 = gs[m, 0, 3] + gs[m, 0, 0] * t0 + gs[m, 0, 1] * t1 + gs[m, 0, 2] * t2
    p1 = gs[m, 1, 3] + gs[m, 1, 0] * t0 + gs[m, 1, 1] * t1 + gs[m, 1, 2] * t2
    p2 = gs[m, 2, 3] + gs[m, 2, 0] * t0 + gs[m, 2, 1] * t1 + gs[m, 2, 2] * t2
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    for i in range(count):
        if delta >= room[i]:
            continue
        a0, a1, a2 = lines[3, i, 0], lines[3, i, 1], lines[3, i, 2]
        d0, d1, d2 = p0 - lines[4, i, 0], p1 - lines[4, i, 1], p2 - lines[4, i, 2]
        s = open_dir[f, i]
        v0 += s * (a1 * d2 - a2 * d1)
        v1 += s * (a2 * d0 - a0 * d2)
        v2 += s * (a0 * d1 - a1 * d0)
    cx = wp[0] + wr[0, 0] * p0 + wr[0, 1] * p1 + wr[0, 2] * p2
    cz = wp[2] + wr[2, 0] * p0 + wr[2, 1] * p1 + wr[2, 2] * p2
    vx = wr[0, 0] * v0 + wr[0, 1] * v1 + wr[0, 2] * v2
    if f == THUMB:
        return -hw - (cx + radius), -vx, cx, cz
    return cx - radius - hw, vx, cx, cz


@njit(cache=True, nogil=True)
def _corner(c: float, a0: float, a1: float, a2: float, v: int) -> float:
    """One coordinate of box corner ``v`` (bit e set: +half edge e, else −)."""
    return c + (a0 if v & 1 else -a0) + (a1 if v & 2 else -a1) + (a2 if v & 4 else -a2)


@njit(cache=True, nogil=True)
def _box_meets_volume(
    cx: float, cz: float, ax0: float, ax1: float, ax2: float, az0: float, az1: float,
    az2: float, hw: float, h: float,
) -> bool:  # fmt: skip
    """Whether a box (its centre's and half edges' x and z in O) meets V = {|x| ≤ hw, z ≤ h}
    by more than CONTACT_TOL: the lowest point of the box inside the column |x| ≤ side (a
    corner in it or an edge crossing x = ±side, as the allowed height), side =
    hw − CONTACT_TOL, is below h − CONTACT_TOL."""
    side = hw - CONTACT_TOL
    below = h - CONTACT_TOL
    if abs(cx) - abs(ax0) - abs(ax1) - abs(ax2) >= side:
        return False
    if cz - abs(az0) - abs(az1) - abs(az2) >= below:
        return False
    for v in range(8):
        xv = _corner(cx, ax0, ax1, ax2, v)
        zv = _corner(cz, az0, az1, az2, v)
        if abs(xv) <= side and zv < below:
            return True
        for e in range(3):
            u = v | (1 << e)
            if u == v:
                continue
            xu = _corner(cx, ax0, ax1, ax2, u)
            zu = _corner(cz, az0, az1, az2, u)
            for plane in (-side, side):
                da = xv - plane
                db = xu - plane
                if da * db < 0.0 and zv + da / (da - db) * (zu - zv) < below:
                    return True
    return False


@njit(cache=True, nogil=True)
def _boxes_meet(
    gs: FloatArray, boxes: FloatArray, count: int, hw: float, h: float, wr: Any, wp: Any
) -> bool:
    """Whether any of a finger's turning ``boxes`` (:func:`_finger_boxes`), moved by the
    motions ``gs`` (:func:`_tip_gap`), meets V."""
    for b in range(count):
        m = int(boxes[b, 0]) - 1
        # O's x and z rows of wr·R, and the origin's x and z
        wx0 = wr[0, 0] * gs[m, 0, 0] + wr[0, 1] * gs[m, 1, 0] + wr[0, 2] * gs[m, 2, 0]
        wx1 = wr[0, 0] * gs[m, 0, 1] + wr[0, 1] * gs[m, 1, 1] + wr[0, 2] * gs[m, 2, 1]
        wx2 = wr[0, 0] * gs[m, 0, 2] + wr[0, 1] * gs[m, 1, 2] + wr[0, 2] * gs[m, 2, 2]
        wz0 = wr[2, 0] * gs[m, 0, 0] + wr[2, 1] * gs[m, 1, 0] + wr[2, 2] * gs[m, 2, 0]
        wz1 = wr[2, 0] * gs[m, 0, 1] + wr[2, 1] * gs[m, 1, 1] + wr[2, 2] * gs[m, 2, 1]
        wz2 = wr[2, 0] * gs[m, 0, 2] + wr[2, 1] * gs[m, 1, 2] + wr[2, 2] * gs[m, 2, 2]
        ox = wp[0] + wr[0, 0] * gs[m, 0, 3] + wr[0, 1] * gs[m, 1, 3] + wr[0, 2] * gs[m, 2, 3]
        oz = wp[2] + wr[2, 0] * gs[m, 0, 3] + wr[2, 1] * gs[m, 1, 3] + wr[2, 2] * gs[m, 2, 3]
        cx = ox + wx0 * boxes[b, 1] + wx1 * boxes[b, 2] + wx2 * boxes[b, 3]
        cz = oz + wz0 * boxes[b, 1] + wz1 * boxes[b, 2] + wz2 * boxes[b, 3]
        ax0 = wx0 * boxes[b, 4] + wx1 * boxes[b, 7] + wx2 * boxes[b, 10]
        ax1 = wx0 * boxes[b, 5] + wx1 * boxes[b, 8] + wx2 * boxes[b, 11]
        ax2 = wx0 * boxes[b, 6] + wx1 * boxes[b, 9] + wx2 * boxes[b, 12]
        az0 = wz0 * boxes[b, 4] + wz1 * boxes[b, 7] + wz2 * boxes[b, 10]
        az1 = wz0 * boxes[b, 5] + wz1 * boxes[b, 8] + wz2 * boxes[b, 11]
        az2 = wz0 * boxes[b, 6] + wz1 * boxes[b, 9] + wz2 * boxes[b, 12]
        if _box_meets_volume(cx, cz, ax0, ax1, ax2, az0, az1, az2, hw, h):
            return True
    return False


@njit(cache=True, nogil=True)
def _meets(
    cx: float, cz: float, gs: Any, boxes: Any, n_boxes: int, radius: float, hw: float,
    h: float, wr: Any, wp: Any,
) -> bool:  # fmt: skip
    """Whether the opened finger meets V: its fingertip sphere (centre x, z in O, from
    :func:`_tip_gap`) or one of its turning boxes."""
    dx = max(abs(cx) - hw, 0.0)
    dz = max(cz - h, 0.0)
    r = radius - CONTACT_TOL
    return dx * dx + dz * dz < r * r or _boxes_meet(gs, boxes, n_boxes, hw, h, wr, wp)


@njit(cache=True, nogil=True)
def _opening(
    open_dir: Any, f: int, count: int, delta: float, room: Any, lines: Any, gs: Any, boxes: Any,
    n_boxes: int, radius: float, hw: float, h: float, clearance: float, wr: Any, wp: Any,
) -> tuple[bool, float]:  # fmt: skip
    """Finger ``f`` opened by ``delta``: (clear, the tip's gap minus the clearance). Clear:
    the tip reaches the clearance (to REACH_TOL) and the finger does not meet V; the geometry
    is only tested where the tip reaches."""
    gap, _, cx, cz = _tip_gap(open_dir, count, f, delta, room, lines, radius, hw, wr, wp, gs)
    excess = gap - clearance
    if excess < -REACH_TOL:
        return False, excess
    return not _meets(cx, cz, gs, boxes, n_boxes, radius, hw, h, wr, wp), excess


@njit(cache=True, nogil=True)
def _search_opening(
    open_dir: Any, f: int, count: int, widest: float, room: Any, lines: Any, gs: Any, boxes: Any,
    n_boxes: int, radius: float, hw: float, h: float, clearance: float, wr: Any, wp: Any,
) -> tuple[float, float, bool]:  # fmt: skip
    """The smallest clear opening of finger ``f`` (``widest`` if none is, every joint then
    at its limit), the tip's gap there and whether the finger meets V there; ``gs`` holds
    its motions.

    The tip's gap grows smoothly with the opening (the tests check it for every hand), so
    Newton's method from the grasp finds where it reaches the clearance in 2 or 3 steps,
    aiming ROOT_TOL/2 above it so the last step lands in [0, ROOT_TOL] from either side; if
    the finger is clear of V there, that is the smallest opening. Otherwise (a collision, or
    no Newton progress) a scan in SCAN_STEP cells from there finds the first clear opening
    and a bracketed refinement narrows it: regula falsi (Illinois) while the tip's gap is the
    bound, bisection to DELTA_TOL where a collision is."""
    gap, slope, cx, cz = _tip_gap(open_dir, count, f, 0.0, room, lines, radius, hw, wr, wp, gs)
    r = gap - clearance
    # a grasp within the solver's precision of the clearance (none asked) needs no opening
    if r >= -CONTACT_TOL and not _meets(cx, cz, gs, boxes, n_boxes, radius, hw, h, wr, wp):
        return 0.0, gap, False
    target = 0.5 * ROOT_TOL
    x, lo, r_lo = 0.0, 0.0, r
    for _ in range(NEWTON_STEPS):
        if not slope > 0.0:
            break
        x = min(max(x + (target - r) / slope, lo), widest)
        gap, slope, cx, cz = _tip_gap(open_dir, count, f, x, room, lines, radius, hw, wr, wp, gs)
        r = gap - clearance
        if r < -REACH_TOL:
            lo, r_lo = x, r
            if x >= widest:
                # fully open and still short: stopped by the limits
                return widest, gap, _meets(cx, cz, gs, boxes, n_boxes, radius, hw, h, wr, wp)
        elif r <= ROOT_TOL:
            if not _meets(cx, cz, gs, boxes, n_boxes, radius, hw, h, wr, wp):
                return x, gap, False
            lo, r_lo = x, r  # the finger meets V where its tip clears: scan on from here
            break
    tip_fails = r_lo < -REACH_TOL
    hi, r_hi = widest, 0.0
    delta = lo
    found = False
    while delta < widest and not found:
        delta = min(delta + SCAN_STEP, widest)
        ok, r = _opening(open_dir, f, count, delta, room, lines, gs, boxes, n_boxes, radius, hw, h,
                         clearance, wr, wp)  # fmt: skip
        if ok:
            hi, r_hi, found = delta, r, True
        else:
            lo, r_lo, tip_fails = delta, r, r < -REACH_TOL
    kept = 0
    while found and hi - lo > DELTA_TOL and r_hi > ROOT_TOL:
        if tip_fails and r_hi > r_lo:
            x = lo + (hi - lo) * (-r_lo) / (r_hi - r_lo)
            x = min(max(x, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo))
        else:
            x = 0.5 * (lo + hi)
        ok, r = _opening(open_dir, f, count, x, room, lines, gs, boxes, n_boxes, radius, hw, h,
                         clearance, wr, wp)  # fmt: skip
        if ok:
            hi, r_hi = x, r
            if kept == 1:
                r_lo *= 0.5
            kept = 1
        else:
            lo, r_lo, tip_fails = x, r, r < -REACH_TOL
            if kept == -1:
                r_hi *= 0.5
            kept = -1
    gap, _, cx, cz = _tip_gap(open_dir, count, f, hi, room, lines, radius, hw, wr, wp, gs)
    return hi, gap, _meets(cx, cz, gs, boxes, n_boxes, radius, hw, h, wr, wp)


@njit(cache=True, nogil=True, inline="always")
def _pose_finger(fa: FingerArrays, f: int, gs: Any, rot: Any, pos: Any) -> None:
    """Move finger ``f``'s turning links by the motions ``gs`` (:func:`_tip_gap`)."""
    moving, moving_m = fa.moving, fa.moving_m
    for i in range(moving.shape[1]):
        k = moving[f, i]
        if k < 0:
            break
        m = moving_m[f, i] - 1
        for c in range(3):
            e0, e1, e2 = rot[k, 0, c], rot[k, 1, c], rot[k, 2, c]
            for r in range(3):
                rot[k, r, c] = gs[m, r, 0] * e0 + gs[m, r, 1] * e1 + gs[m, r, 2] * e2
        e0, e1, e2 = pos[k, 0], pos[k, 1], pos[k, 2]
        for r in range(3):
            pos[k, r] = gs[m, r, 3] + gs[m, r, 0] * e0 + gs[m, r, 1] * e1 + gs[m, r, 2] * e2


@njit(cache=True, nogil=True, inline="always")
def _squeeze(
    kin: KinematicArrays, fa: FingerArrays, row: Any, grasp: Any, force: float,
    stiffness: float, wr: Any, wp: Any, rot: Any, pos: Any, squeeze: Any,
) -> bool:  # fmt: skip
    """The squeeze posture into ``squeeze`` from the grasp's link poses; whether a joint was
    clamped at its limit."""
    limits, sphere_link, joints = kin.limits, kin.sphere_link, fa.joints
    squeeze[:] = grasp
    jac = np.empty((3, joints.shape[1]))
    point = np.empty(3)
    clamped = False
    for f in range(N_FINGERS):
        if fa.push[f] == 0.0:
            continue  # a finger the grasp type leaves out
        push = fa.push[f] * force  # along O's x
        for i in range(3):  # the contact point in the root frame: wrᵀ (p − wp)
            point[i] = 0.0
            for r in range(3):
                point[i] += wr[r, i] * (row[layout.CONT + 3 * f + r] - wp[r])
        point_jacobian(kin, rot, pos, sphere_link[f], point, joints[f], jac)
        for c in range(joints.shape[1]):
            j = joints[f, c]
            if j < 0:
                break
            # τ = Jᵀ f with J in O = wr·J_root and f = (push, 0, 0)
            tau = push * (wr[0, 0] * jac[0, c] + wr[0, 1] * jac[1, c] + wr[0, 2] * jac[2, c])
            value = grasp[j] + tau / stiffness
            if value < limits[j, 0] or value > limits[j, 1]:
                clamped = True
                value = min(max(value, limits[j, 0]), limits[j, 1])
            squeeze[j] = value
    return clamped


@njit(cache=True, nogil=True, inline="always")
def _pregrasp(
    kin: KinematicArrays, fa: FingerArrays, grasp: Any, hw: float, h: float,
    clearance: float, wr: Any, wp: Any, q: Any, rot: Any, pos: Any,
) -> float:  # fmt: skip
    """Each finger's opening from the grasp's link poses into ``q`` and ``rot``/``pos``;
    returns the clearance achieved (the smallest tip gap, 0 where a finger meets V)."""
    limits, sphere_radius = kin.limits, kin.sphere_radius
    open_q, open_dir = fa.open_q, fa.open_dir
    k_flex = open_q.shape[1]
    room = np.empty(k_flex)
    lines = np.empty((5, k_flex, 3))
    gs = np.empty((k_flex, 3, 4))
    boxes = np.empty((fa.boxes.shape[1], 13))
    achieved = np.inf
    for f in range(N_FINGERS):
        if fa.push[f] == 0.0:
            continue  # a finger the grasp type leaves out stays at rest
        widest = 0.0
        count: Any = np.int64(0)  # not the literal 0 (see _finger_boxes)
        for i in range(k_flex):
            j = open_q[f, i]
            if j < 0:
                break
            lo, hi = limits[j, 0], limits[j, 1]
            room[i] = max(0.0, hi - grasp[j] if open_dir[f, i] > 0.0 else grasp[j] - lo)
            widest = max(widest, room[i])
            count += 1
        _grasp_lines(kin, fa, f, rot, pos, lines)
        n_boxes = _finger_boxes(kin, fa, f, rot, pos, boxes)
        radius = sphere_radius[f]
        delta, gap, meets = _search_opening(open_dir, f, count, widest, room, lines, gs, boxes,
                                            n_boxes, radius, hw, h, clearance, wr, wp)  # fmt: skip
        achieved = min(achieved, 0.0 if meets else gap)
        for i in range(k_flex):
            j = open_q[f, i]
            if j < 0:
                break
            q[j] = grasp[j] + open_dir[f, i] * min(delta, room[i])
        _pose_finger(fa, f, gs, rot, pos)
    return achieved


@njit(cache=True, nogil=True, inline="always")
def _lowest_point(kin: KinematicArrays, wr: Any, wp: Any, rot: Any, pos: Any) -> float:
    """The lowest z in O of every collision box and fingertip sphere: O's z axis in the root
    frame is the wrist rotation's last row."""
    return wp[2] + lowest_along(kin, rot, pos, wr[2, 0], wr[2, 1], wr[2, 2])


@njit(cache=True, nogil=True)
def postures_into(
    kin: KinematicArrays,
    fa: FingerArrays,
    row: FloatArray,
    height: float,
    width: float,
    clearance: float,
    force: float,
    stiffness: float,
    out: FloatArray,
    q: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> None:
    """One answer's postures into ``out`` (``postures_row_size(n)``) from its solver ``row``
    and the execution parameters; NaN for an unsolved row. ``q`` (n,), ``rot`` (L, 3, 3),
    ``pos`` (L, 3) are scratch."""
    n = kin.limits.shape[0]
    if row[layout.STATUS] != ik.OK:
        out[:] = np.nan
        return
    wr = row[layout.WROT : layout.WROT + 9].reshape((3, 3))
    wp = row[layout.WPOS : layout.WPOS + 3]
    grasp = row[layout.Q0 : layout.Q0 + n]
    q[:] = grasp
    link_poses(q, kin, rot, pos)
    squeeze = out[P_PREGRASP + n : P_PREGRASP + 2 * n]
    clamped = _squeeze(kin, fa, row, grasp, force, stiffness, wr, wp, rot, pos, squeeze)
    achieved = _pregrasp(kin, fa, grasp, 0.5 * width, height, clearance, wr, wp, q, rot, pos)
    out[P_PREGRASP : P_PREGRASP + n] = q
    lowest = _lowest_point(kin, wr, wp, rot, pos)
    desired = max(0.0, height + clearance - lowest)
    for i in range(3):
        out[P_APPROACH + i] = APPROACH[i]
        out[P_WRIST + i] = wp[i] - APPROACH[i] * desired
    out[P_DESIRED] = desired
    out[P_MIN] = max(0.0, height - lowest)
    out[P_CLEARANCE] = achieved
    out[P_CLAMPED] = 1.0 if clamped else 0.0


@njit(cache=True, nogil=True)
def postures_many(
    kin: KinematicArrays,
    fa: FingerArrays,
    rows: FloatArray,
    heights: FloatArray,
    widths: FloatArray,
    execution: FloatArray,
    out: FloatArray,
) -> None:
    """Batch of :func:`postures_into`: rows (N, Q0 + n), sizes (N,), ``execution`` (N, 3) →
    ``out`` (N, postures_row_size(n))."""
    n_links = kin.link_parent.shape[0]
    q = np.empty(kin.limits.shape[0])
    rot = np.empty((n_links, 3, 3))
    pos = np.empty((n_links, 3))
    for s in range(rows.shape[0]):
        c, f, k = execution[s, 0], execution[s, 1], execution[s, 2]
        postures_into(kin, fa, rows[s], heights[s], widths[s], c, f, k, out[s], q, rot, pos)


@njit(cache=True, nogil=True)
def postures_one(
    kin: KinematicArrays,
    fa: FingerArrays,
    row: FloatArray,
    height: float,
    width: float,
    clearance: float,
    force: float,
    stiffness: float,
    out: FloatArray,
) -> None:
    """:func:`postures_into` with its scratch made here: each array handed over from Python
    costs a dispatch of its own."""
    n_links = kin.link_parent.shape[0]
    q = np.empty(kin.limits.shape[0])
    rot = np.empty((n_links, 3, 3))
    pos = np.empty((n_links, 3))
    postures_into(kin, fa, row, height, width, clearance, force, stiffness, out, q, rot, pos)


# ------------------------------------------------------------------------------ Python
@dataclass(frozen=True, slots=True)
class Postures:
    """One answer's execution: joint vectors in ``model.actuated_joint_names`` order (rad),
    positions and directions in the object frame O (m)."""

    pregrasp: list[float]
    grasp: list[float]
    squeeze: list[float]
    approach: list[float]  # unit: the wrist's motion from the pre-grasp to the grasp pose
    desired_distance: float
    min_distance: float
    pregrasp_wrist_position: list[float]  # the rotation is the grasp's
    clearance: float  # achieved by the pregrasp: below the one asked where a limit stops it
    squeeze_clamped: bool  # a squeeze joint was stopped at its limit

    @classmethod
    def from_rows(cls, row: list[float], grasp: list[float]) -> Postures:
        """From a postures row and the grasp's joint vector (n,), as lists (slices of a list
        are new lists: nothing else is copied)."""
        n = len(grasp)
        return cls(
            row[P_PREGRASP : P_PREGRASP + n],
            grasp,
            row[P_PREGRASP + n : P_PREGRASP + 2 * n],
            row[P_APPROACH : P_APPROACH + 3],
            row[P_DESIRED],
            row[P_MIN],
            row[P_WRIST : P_WRIST + 3],
            row[P_CLEARANCE],
            row[P_CLAMPED] > 0.5,
        )


@dataclass(frozen=True)
class PostureBatch:
    """Postures of N answers as arrays; ``rows`` (N, postures_row_size(n)) packed, NaN where
    the solver row was not solved."""

    rows: FloatArray
    grasp: FloatArray  # (N, n)

    @property
    def n(self) -> int:
        return int(self.rows.shape[0])

    @property
    def pregrasp(self) -> FloatArray:  # (N, n)
        return self.rows[:, P_PREGRASP : P_PREGRASP + self.grasp.shape[1]]

    @property
    def squeeze(self) -> FloatArray:  # (N, n)
        n = self.grasp.shape[1]
        return self.rows[:, P_PREGRASP + n : P_PREGRASP + 2 * n]

    @property
    def approach(self) -> FloatArray:  # (N, 3)
        return self.rows[:, P_APPROACH : P_APPROACH + 3]

    @property
    def desired_distance(self) -> FloatArray:  # (N,)
        return self.rows[:, P_DESIRED]

    @property
    def min_distance(self) -> FloatArray:  # (N,)
        return self.rows[:, P_MIN]

    @property
    def pregrasp_wrist_position(self) -> FloatArray:  # (N, 3)
        return self.rows[:, P_WRIST : P_WRIST + 3]

    @property
    def clearance(self) -> FloatArray:  # (N,)
        return self.rows[:, P_CLEARANCE]

    @property
    def squeeze_clamped(self) -> np.ndarray:  # (N,) bool
        return self.rows[:, P_CLAMPED] > 0.5

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k: int) -> Postures:
        """Answer ``k``'s postures."""
        return Postures.from_rows(self.rows[k].tolist(), self.grasp[k].tolist())


def execution_values(execution: Execution) -> tuple[float, float, float]:
    """(clearance, force, stiffness), checked: plain floats, as one answer's path can afford."""
    c, f, k = float(execution.clearance), float(execution.force), float(execution.stiffness)
    if not (math.isfinite(c) and math.isfinite(f) and math.isfinite(k)):
        raise ValueError(f"execution parameters must be finite, got {execution}")
    if c < 0 or f < 0 or not k > 0:
        raise ValueError(f"execution needs clearance ≥ 0, force ≥ 0 and stiffness > 0: {execution}")
    return c, f, k


def grasp_postures(
    model: HandModel,
    row: Sequence[float] | FloatArray,
    height: float,
    width: float,
    execution: Execution,
    kind: str = DEFAULT_GRASP_TYPE,
) -> Postures:
    """The postures and approach of one solved row of grasp type ``kind``
    (:mod:`~service.core.solve.layout`, as ``GraspTable.solve_one`` and
    ``service.core.grasp`` produce); ``ValueError`` for an unsolved row."""
    kin = kinematics_for(model)
    fa = finger_arrays_for(model, kind)
    clearance, force, stiffness = execution_values(execution)
    if row[layout.STATUS] != ik.OK:
        raise ValueError("the row holds no solved configuration")
    n = len(kin.joints)
    out = np.empty(postures_row_size(n))
    r = np.asarray(row, dtype=np.float64)
    postures_one(kin.arrays, fa, r, float(height), float(width), clearance, force, stiffness, out)
    if isinstance(row, list):  # as service.core.grasp holds it
        grasp: list[float] = row[layout.Q0 : layout.Q0 + n]
    else:
        grasp = r[layout.Q0 : layout.Q0 + n].tolist()
    return Postures.from_rows(out.tolist(), grasp)


def many_postures(
    model: HandModel,
    rows: FloatArray,
    heights: Any,
    widths: Any,
    executions: Execution | Sequence[Execution],
    kind: str = DEFAULT_GRASP_TYPE,
) -> PostureBatch:
    """:func:`grasp_postures` for rows (N, Q0 + n) of grasp type ``kind``, sizes (N,) (or
    scalars) and one execution parameter set for all or one per row, in one compiled call;
    rows not solved give NaN postures."""
    kin = kinematics_for(model)
    fa = finger_arrays_for(model, kind)
    n = len(kin.joints)
    r = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, layout.row_size(n))
    h = np.ascontiguousarray(np.broadcast_to(np.asarray(heights, dtype=float), r.shape[:1]))
    w = np.ascontiguousarray(np.broadcast_to(np.asarray(widths, dtype=float), r.shape[:1]))
    if isinstance(executions, Execution):
        values = np.tile(execution_values(executions), (r.shape[0], 1))
    elif len(executions) != r.shape[0]:
        raise ValueError(f"{len(executions)} execution parameter sets for {r.shape[0]} answers")
    else:
        checked: dict[int, tuple[float, float, float]] = {}  # a batch shares a few sets
        for e in executions:
            if id(e) not in checked:
                checked[id(e)] = execution_values(e)
        values = np.array([checked[id(e)] for e in executions]).reshape(-1, 3)
    out = np.empty((r.shape[0], postures_row_size(n)))
    postures_many(kin.arrays, fa, r, h, w, values, out)
    return PostureBatch(out, r[:, layout.Q0 : layout.Q0 + n])


__all__ = [
    "APPROACH",
    "FingerArrays",
    "PostureBatch",
    "Postures",
    "execution_values",
    "finger_arrays_for",
    "grasp_postures",
    "many_postures",
    "postures_row_size",
]
