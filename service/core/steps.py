"""Compiled: one whole configuration (steps ii–vii) and its quality, for one P_T-C or many."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.ik import (
    BAD_INPUT,
    CONT,
    HALLOW,
    INDEX_UNREACHABLE,
    INLIM,
    LIMIT_TOL,
    MIDDLE_UNREACHABLE,
    NO_WRIST_ORIENTATION,
    OK,
    QUAL,
    REF,
    RING_UNREACHABLE,
    ROW,
    STATUS,
    TANG,
    THUMB_UNREACHABLE,
    TIPS,
    WANG,
    WPOS,
    WROT,
    _flex_sum,
    finger_on_face,
    flex_from_distance,
    thumb_ik,
    wrist_angles,
    wrist_rotation,
)
from service.core.kernels import (
    allowed_height,
    height_quality,
    joint_quality,
    link_poses,
    pose_scratch,
    tip_quality,
)
from service.core.structure import FloatArray, HandArrays


@njit(cache=True, nogil=True)
def sum_row(m: FloatArray, i: int, v: FloatArray) -> float:
    return m[i, 0] * v[0] + m[i, 1] * v[1] + m[i, 2] * v[2]


@njit(cache=True, nogil=True)
def _fail(out: FloatArray, status: int) -> None:
    out[QUAL : QUAL + 4] = 0.0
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
    work: FloatArray,
) -> float:
    """Solve one configuration into ``out`` (ROW,) and return its quality Q (0 if none).

    ``decay`` (3,) holds the joint, fingertip and height decay rates; ``rot``/``pos``/``work``
    are scratch arrays for the link poses.
    """
    out[:] = 0.0
    out[REF : REF + 3] = tc
    if not (height > 0.0 and width > 0.0 and math.isfinite(height) and math.isfinite(width)):
        _fail(out, BAD_INPUT)
        return 0.0
    r = hand.constants[0]
    face = 0.5 * width + r
    q = out[0:16]
    # (ii) middle finger: spread 0, equal flexion matching |P_M-S - P_T-C|
    v = np.empty(3)
    v[0] = face - tc[0]
    v[1] = -tc[1]
    v[2] = -tc[2]
    ok, phi = flex_from_distance(hand, 2, math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
    if not ok:
        _fail(out, MIDDLE_UNREACHABLE)
        return 0.0
    mq = hand.finger_q[2]
    q[mq[0]] = 0.0
    q[mq[1]] = phi
    q[mq[2]] = phi
    q[mq[3]] = phi
    # P_M-S in the palm straight from the equal-flexion sum (no full FK needed yet)
    x, z, _, _ = _flex_sum(hand.finger_len[2], phi)
    l0 = hand.finger_len[2, 0]
    base_rot = hand.finger_base_rot[2]
    d_palm = np.empty(3)
    for i in range(3):
        d_palm[i] = (
            hand.finger_base_pos[2, i]
            + base_rot[i, 0] * x
            + base_rot[i, 2] * (z + l0)
            - hand.thumb_pos[i]
        )
    v0 = np.empty(3)
    for i in range(3):  # R0 @ d_palm, by hand: numba's @ goes through BLAS, slow at 3x3
        v0[i] = sum_row(hand.wrist_base, i, d_palm)
    ok, th4, th5 = wrist_angles(v0, v)
    if not ok:
        _fail(out, NO_WRIST_ORIENTATION)
        return 0.0
    wr = out[WROT : WROT + 9].reshape(3, 3)
    wrist_rotation(th4, th5, hand.wrist_base, wr)
    wp = out[WPOS : WPOS + 3]
    for i in range(3):  # (vi) the root link's position from P_T-C
        wp[i] = tc[i]
        for j in range(3):
            wp[i] -= wr[i, j] * hand.thumb_pos[j]
    out[WANG] = th4
    out[WANG + 1] = th5
    out[WANG + 2] = 0.0
    # (iv) thumb: target in the reference joint's frame
    t_obj = np.empty(3)
    t_obj[0] = -face - wp[0]
    t_obj[1] = -wp[1]
    t_obj[2] = -wp[2]
    t_joint = np.zeros(3)
    for i in range(3):
        t_palm_i = wr[0, i] * t_obj[0] + wr[1, i] * t_obj[1] + wr[2, i] * t_obj[2]
        t_palm_i -= hand.thumb_pos[i]
        for j in range(3):
            t_joint[j] += hand.thumb_rot[i, j] * t_palm_i
    ok, q12, q13, phi_t = thumb_ik(hand, t_joint, decay[0])
    if not ok:
        _fail(out, THUMB_UNREACHABLE)
        return 0.0
    tq = hand.finger_q[0]
    q[tq[0]] = q12
    q[tq[1]] = q13
    q[tq[2]] = phi_t
    q[tq[3]] = phi_t
    # (vii) index and ring
    if not finger_on_face(hand, 1, face, wr, wp, q):
        _fail(out, INDEX_UNREACHABLE)
        return 0.0
    if not finger_on_face(hand, 3, face, wr, wp, q):
        _fail(out, RING_UNREACHABLE)
        return 0.0
    link_poses(q, hand, rot, pos, work)
    return _score(height, width, hand, decay, out, rot, pos, wr, wp)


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
    r = hand.constants[0]
    lim = hand.limits
    inside = True
    q_hand = 1.0
    for j in range(16):
        q_hand *= joint_quality(out[j], lim[j, 0], lim[j, 1], decay[0])
        if out[j] < lim[j, 0] - LIMIT_TOL or out[j] > lim[j, 1] + LIMIT_TOL:
            inside = False
    q_tips = 1.0
    for f in range(4):
        k = hand.tip_link[f]
        sign = 1.0 if f == 0 else -1.0  # contact normal: +x for the thumb, -x for the others
        n0 = sign * (wr[0, 0] * rot[k, 0, 0] + wr[0, 1] * rot[k, 1, 0] + wr[0, 2] * rot[k, 2, 0])
        n1 = sign * (wr[0, 0] * rot[k, 0, 1] + wr[0, 1] * rot[k, 1, 1] + wr[0, 2] * rot[k, 2, 1])
        n2 = sign * (wr[0, 0] * rot[k, 0, 2] + wr[0, 1] * rot[k, 1, 2] + wr[0, 2] * rot[k, 2, 2])
        th11 = math.atan2(n2, n0)
        th12 = math.asin(min(1.0, max(-1.0, n1)))
        out[TANG + 2 * f] = th11
        out[TANG + 2 * f + 1] = th12
        for i, angle in ((0, th11), (1, th12)):
            lo = hand.constants[1 + 2 * i]
            hi = hand.constants[2 + 2 * i]
            q_tips *= tip_quality(angle, lo, hi, decay[1])
            if angle < lo - LIMIT_TOL or angle > hi + LIMIT_TOL:
                inside = False
        for i in range(3):
            c = wp[i]
            for j in range(3):
                c += wr[i, j] * pos[k, j]
            out[TIPS + 3 * f + i] = c
            out[CONT + 3 * f + i] = c + (sign * r if i == 0 else 0.0)
    h_allow = allowed_height(hand, 0.5 * width, wr, wp, rot, pos)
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
    """Batch of :func:`solve_one`: (n,), (n,), (n, 3) → ``out`` (n, ROW)."""
    rot, pos, work = pose_scratch(hand)
    for s in range(heights.shape[0]):
        solve_one(heights[s], widths[s], tcs[s], hand, decay, out[s], rot, pos, work)


__all__ = ["ROW", "solve_many", "solve_one"]
