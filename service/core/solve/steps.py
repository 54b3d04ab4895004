"""Compiled: one whole configuration (steps ii–vii) and its quality, for one P_T-C or many."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.hand.arrays import (
    C_THUMB_POS,
    C_THUMB_ROT,
    C_TIP_RANGES,
    C_WRIST_BASE,
    F_SIGN,
    F_TIP_CENTRE,
    F_TIP_FRAME,
    F_TIP_RADIUS,
    G_CENTRED,
    G_N_ON_FACE,
    G_ON_FACE,
    G_OPPOSED,
    G_USED,
    I_COUNT,
    I_Q,
    I_TIP,
    MAX_FLEX,
    FloatArray,
    HandArrays,
)
from service.core.hand.roles import N_FINGERS, THUMB
from service.core.kinematics.allowed_height import allowed_height
from service.core.kinematics.tree import link_poses, pose_scratch
from service.core.solve.ik import (
    BAD_INPUT,
    LIMIT_TOL,
    NO_WRIST_ORIENTATION,
    OK,
    ON_FACE_UNREACHABLE,
    OPPOSED_UNREACHABLE,
    THUMB_UNREACHABLE,
    finger_on_face,
    flex_from_distance,
    flex_point,
    set_flexion,
    thumb_ik,
    wrist_angles,
    wrist_rotation,
)
from service.core.solve.layout import (
    CONT,
    HALLOW,
    INLIM,
    Q0,
    QEND,
    QUAL,
    REF,
    STATUS,
    TANG,
    TIPS,
    WANG,
    WPOS,
    WROT,
)
from service.core.solve.quality import height_quality, joint_quality, tip_quality


@njit(cache=True, nogil=True)
def sum_row(m: FloatArray, i: int, v: FloatArray) -> float:
    return m[3 * i] * v[0] + m[3 * i + 1] * v[1] + m[3 * i + 2] * v[2]


@njit(cache=True, nogil=True)
def _fail(out: FloatArray, status: int) -> None:
    out[QUAL:QEND] = 0.0
    out[STATUS] = status
    out[INLIM] = 0.0
    out[HALLOW] = 0.0


@njit(cache=True, nogil=True)
def solve_one(
    height: float,
    width: float,
    tc: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    out: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> float:
    """Solve one configuration into ``out`` (Q0 + n,) and return its quality Q (0 if none).

    ``decay`` (3,) holds the joint, fingertip and height decay rates; ``rot``/``pos`` are
    scratch arrays for the link poses.
    """
    out[:] = 0.0
    out[REF : REF + 3] = tc
    if not (height > 0.0 and width > 0.0 and math.isfinite(height) and math.isfinite(width)):
        _fail(out, BAD_INPUT)
        return 0.0
    radius = hand.fingers[:, F_TIP_RADIUS]
    tc_root = hand.constants[C_THUMB_POS : C_THUMB_POS + 3]
    base = hand.constants[C_WRIST_BASE : C_WRIST_BASE + 9]
    q = out[Q0 : Q0 + hand.limits.shape[0]]
    q[:] = hand.rest
    # (ii) the opposed finger: abduction at rest, equal flexion matching |P_M-S - P_T-C|
    opposed = hand.grasp[G_OPPOSED]
    v = np.empty(3)
    v[0] = 0.5 * width + radius[opposed] - tc[0]
    v[1] = -tc[1]
    v[2] = -tc[2]
    ok, phi = flex_from_distance(hand, opposed, math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
    if not ok:
        _fail(out, OPPOSED_UNREACHABLE)
        return 0.0
    set_flexion(
        hand.finger_index[opposed, I_Q : I_Q + MAX_FLEX],
        hand.fingers[opposed, F_SIGN : F_SIGN + MAX_FLEX],
        hand.finger_index[opposed, I_COUNT],
        phi,
        phi,
        q,
    )
    # P_M-S in the root frame straight from the equal-flexion sum (no full FK needed yet)
    p_ms = np.empty(3)
    flex_point(hand, opposed, phi, p_ms)
    d_palm = np.empty(3)
    for i in range(3):
        d_palm[i] = p_ms[i] - tc_root[i]
    v0 = np.empty(3)
    for i in range(3):  # R0 @ d_palm, by hand: numba's @ goes through BLAS, slow at 3x3
        v0[i] = sum_row(base, i, d_palm)
    ok, th4, th5 = wrist_angles(v0, v)
    if not ok:
        _fail(out, NO_WRIST_ORIENTATION)
        return 0.0
    wr = out[WROT : WROT + 9].reshape(3, 3)
    wrist_rotation(th4, th5, base, wr)
    wp = out[WPOS : WPOS + 3]
    for i in range(3):  # (vi) the root link's position from P_T-C
        wp[i] = tc[i]
        for j in range(3):
            wp[i] -= wr[i, j] * tc_root[j]
    out[WANG] = th4
    out[WANG + 1] = th5
    out[WANG + 2] = 0.0
    # (vii) the fingers beside the opposed one, on its face. It needs only the wrist, so a
    # type whose thumb faces the pressing fingers' mean sets them before the thumb.
    centred = hand.grasp[G_CENTRED] == 1
    thumb_y = 0.0
    if centred:
        status = _on_face(hand, width, radius, wr, wp, q)
        if status != OK:
            _fail(out, status)
            return 0.0
        thumb_y = _pressing_mean_y(hand, q, wr, wp, rot, pos)
    # (iv) thumb: target in the reference joint's origin frame
    t_obj = np.empty(3)
    t_obj[0] = -(0.5 * width + radius[THUMB]) - wp[0]
    t_obj[1] = thumb_y - wp[1]
    t_obj[2] = -wp[2]
    t_joint = np.zeros(3)
    for i in range(3):
        t_palm_i = wr[0, i] * t_obj[0] + wr[1, i] * t_obj[1] + wr[2, i] * t_obj[2]
        t_palm_i -= tc_root[i]
        for j in range(3):
            t_joint[j] += hand.constants[C_THUMB_ROT + 3 * i + j] * t_palm_i
    if not thumb_ik(hand, t_joint, decay[0], q):
        _fail(out, THUMB_UNREACHABLE)
        return 0.0
    if not centred:
        status = _on_face(hand, width, radius, wr, wp, q)
        if status != OK:
            _fail(out, status)
            return 0.0
    link_poses(q, hand.kin, rot, pos)
    return _score(height, width, hand, decay, out, rot, pos, wr, wp)


@njit(cache=True, nogil=True)
def _on_face(
    hand: HandArrays, width: float, radius: FloatArray, wr: FloatArray, wp: FloatArray,
    q: FloatArray,
) -> int:  # fmt: skip
    """Step (vii) for each finger the grasp type sets on the opposed finger's face: OK, or
    the status of the first that cannot reach it."""
    for k in range(hand.grasp[G_N_ON_FACE]):
        f = hand.grasp[G_ON_FACE + k]
        if not finger_on_face(hand, f, 0.5 * width + radius[f], wr, wp, q):
            return ON_FACE_UNREACHABLE[k]
    return OK


@njit(cache=True, nogil=True)
def _pressing_mean_y(
    hand: HandArrays, q: FloatArray, wr: FloatArray, wp: FloatArray, rot: FloatArray,
    pos: FloatArray,
) -> float:  # fmt: skip
    """The mean y in O of the pressing fingers' tip centres (the opposed one's is 0)."""
    link_poses(q, hand.kin, rot, pos)
    total = 0.0
    n = hand.grasp[G_N_ON_FACE]
    for k in range(n):
        f = hand.grasp[G_ON_FACE + k]
        link = hand.finger_index[f, I_TIP]
        centre = hand.fingers[f, F_TIP_CENTRE : F_TIP_CENTRE + 3]
        y = wp[1]
        for i in range(3):
            c_palm = pos[link, i]
            for j in range(3):
                c_palm += rot[link, i, j] * centre[j]
            y += wr[1, i] * c_palm
        total += y
    return total / (n + 1)


@njit(cache=True, nogil=True)
def _score(
    height: float,
    width: float,
    hand: HandArrays,
    decay: FloatArray,
    out: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
    wr: FloatArray,
    wp: FloatArray,
) -> float:
    """Fingertip angles (v), contacts, allowed height and the three quality factors."""
    lim = hand.limits
    inside = True
    q_hand = 1.0
    for j in range(lim.shape[0]):
        angle = out[Q0 + j]
        if hand.scored[j] > 0.5:
            q_hand *= joint_quality(angle, lim[j, 0], lim[j, 1], decay[0])
        if hand.solved[j] > 0.5 and (
            angle < lim[j, 0] - LIMIT_TOL or angle > lim[j, 1] + LIMIT_TOL
        ):
            inside = False
    q_tips = 1.0
    n = np.empty(3)
    for f in range(N_FINGERS):
        k = hand.finger_index[f, I_TIP]
        row = hand.fingers[f]
        sign = 1.0 if f == THUMB else -1.0  # contact normal: +x for the thumb, -x for the others
        frame = row[F_TIP_FRAME : F_TIP_FRAME + 9]  # row-major 3x3
        for c in range(3):  # the normal on the pad, side and tip axis of the fingertip
            acc = 0.0
            for i in range(3):
                col = rot[k, i, 0] * frame[c] + rot[k, i, 1] * frame[3 + c]
                col += rot[k, i, 2] * frame[6 + c]
                acc += wr[0, i] * col
            n[c] = sign * acc
        th11 = math.atan2(n[2], n[0])
        th12 = math.asin(min(1.0, max(-1.0, n[1])))
        out[TANG + 2 * f] = th11
        out[TANG + 2 * f + 1] = th12
        used = hand.grasp[G_USED + f] == 1  # a finger the type leaves out is not scored
        for i, angle in ((0, th11), (1, th12)):
            lo = hand.constants[C_TIP_RANGES + 2 * i]
            hi = hand.constants[C_TIP_RANGES + 2 * i + 1]
            if used:
                q_tips *= tip_quality(angle, lo, hi, decay[1])
                if angle < lo - LIMIT_TOL or angle > hi + LIMIT_TOL:
                    inside = False
        centre = row[F_TIP_CENTRE : F_TIP_CENTRE + 3]
        for i in range(3):
            c_palm = pos[k, i]
            for j in range(3):
                c_palm += rot[k, i, j] * centre[j]
            out[TIPS + 3 * f + i] = c_palm  # palm frame for now, O below
        for i in range(3):
            c = wp[i]
            for j in range(3):
                c += wr[i, j] * out[TIPS + 3 * f + j]
            n[i] = c
        for i in range(3):
            out[TIPS + 3 * f + i] = n[i]
            out[CONT + 3 * f + i] = n[i] + (sign * row[F_TIP_RADIUS] if i == 0 else 0.0)
    h_allow = allowed_height(hand.kin, 0.5 * width, wr, wp, rot, pos)
    q_height = height_quality(h_allow, height, decay[2])
    out[HALLOW] = h_allow
    out[QUAL] = q_hand * q_tips * q_height
    out[QUAL + 1] = q_hand
    out[QUAL + 2] = q_tips
    out[QUAL + 3] = q_height
    out[STATUS] = OK
    out[INLIM] = 1.0 if inside else 0.0
    return out[QUAL]


@njit(cache=True, nogil=True)
def solve_many(
    heights: FloatArray,
    widths: FloatArray,
    tcs: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    out: FloatArray,
) -> None:
    """Batch of :func:`solve_one`: (n,), (n,), (n, 3) → ``out`` (n, Q0 + joints)."""
    rot, pos = pose_scratch(hand.kin)
    for s in range(heights.shape[0]):
        solve_one(heights[s], widths[s], tcs[s], hand, decay, out[s], rot, pos)


__all__ = ["solve_many", "solve_one"]
