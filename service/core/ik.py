"""Compiled steps (ii)–(vii) of the paper for one reference point P_T-C.

Object frame O (DESIGN.md): x from the thumb's face to the fingers' face, z into the hand,
grasp plane z = 0. Fingertip-centre targets: thumb (-w/2 - r, 0, 0), middle (w/2 + r, 0, 0),
index and ring on the line x = w/2 + r, z = 0. The rules fixing what the paper leaves open
are in docs/geometry.md; each function below names the one it applies.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from service.core.kernels import (
    joint_quality,
)
from service.core.structure import THUMB_SCAN, FloatArray, HandArrays

# Output row layout of solve_one (a flat float64 row keeps the compiled interface small).
Q0 = 0  # 16 joint angles, URDF order
WPOS = 16  # wrist (root link) position in O, 3
WROT = 19  # wrist rotation in O, 3x3 row-major
WANG = 28  # Θ_H-4, Θ_H-5, Θ_H-6
TANG = 31  # Θ_F-11, Θ_F-12 per finger T, I, M, R (8)
TIPS = 39  # fingertip centres in O, 4x3
CONT = 51  # contact points in O, 4x3
QUAL = 63  # q, q_hand, q_fingertips, q_height
HALLOW = 67  # allowed height
STATUS = 68  # 0 ok, else the first step that failed (see STATUS_TEXT)
INLIM = 69  # 1.0 when every joint and fingertip angle is within its range
REF = 70  # the reference point P_T-C used, 3
ROW = 73

OK, MIDDLE_UNREACHABLE, NO_WRIST_ORIENTATION, THUMB_UNREACHABLE = 0, 1, 2, 3
INDEX_UNREACHABLE, RING_UNREACHABLE, BAD_INPUT = 4, 5, 6
PRUNED = 7  # offline: not searched, lower heights of its width were already infeasible
NO_REGION = 8  # online: no fitted region of the table holds the size
LIMIT_TOL = 1e-9  # rad: round-off allowance when testing a value against its range
HEIGHT_TOL = 1e-12  # m: round-off allowance on "allowed height >= desired height"


@njit(cache=True, nogil=True)
def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@njit(cache=True, nogil=True)
def _flex_sum(lengths: FloatArray, phi: float) -> tuple[float, float, float, float]:
    """Equal-flexion tip (x, z) in the first flexion frame and its derivative in phi."""
    s1 = math.sin(phi)
    c1 = math.cos(phi)
    s2 = 2.0 * s1 * c1  # multiple-angle identities: one sin/cos pair per evaluation
    c2 = c1 * c1 - s1 * s1
    s3 = s1 * (3.0 - 4.0 * s1 * s1)
    c3 = c1 * (4.0 * c1 * c1 - 3.0)
    l1, l2, l3 = lengths[1], lengths[2], lengths[3]
    x = l1 * s1 + l2 * s2 + l3 * s3
    z = l1 * c1 + l2 * c2 + l3 * c3
    dx = l1 * c1 + 2.0 * l2 * c2 + 3.0 * l3 * c3
    dz = -(l1 * s1 + 2.0 * l2 * s2 + 3.0 * l3 * s3)
    return x, z, dx, dz


@njit(cache=True, nogil=True)
def flex_from_distance(hand: HandArrays, f: int, distance: float) -> tuple[bool, float]:
    """Step (ii)/(vii): the equal flexion angle whose tip is ``distance`` from the centre.

    The tabulated monotone relation gives a start (the paper's polynomial plays this role);
    Newton's method on the exact relation then makes it exact to round-off.
    """
    table_d = hand.flex_table_d[f]
    table_phi = hand.flex_table_phi[f]
    n = table_d.shape[0]
    if distance < table_d[0] or distance > table_d[n - 1]:
        return False, 0.0
    i = min(max(np.searchsorted(table_d, distance) - 1, 0), n - 2)
    t = (distance - table_d[i]) / (table_d[i + 1] - table_d[i])
    phi = table_phi[i] + t * (table_phi[i + 1] - table_phi[i])
    c = hand.flex_centre[f]
    lengths = hand.finger_len[f]
    for _ in range(2):  # from ~1e-6 rad: 1e-12 after one step, round-off after two
        x, z, dx, dz = _flex_sum(lengths, phi)
        g = (x - c[0]) ** 2 + c[1] ** 2 + (z - c[2]) ** 2 - distance * distance
        dg = 2.0 * ((x - c[0]) * dx + (z - c[2]) * dz)
        if dg == 0.0:
            break
        phi -= g / dg
    return True, phi


@njit(cache=True, nogil=True)
def wrist_angles(v0: FloatArray, v: FloatArray) -> tuple[bool, float, float]:
    """Step (iii): Θ_H-4 (about O's y) and Θ_H-5 (about O's x) with R4·R5·v0 = v.

    Two solutions in general; the one with the smaller |Θ_H-5| (the hand least rolled about
    the thumb–middle line) is taken.
    """
    a, b, c = v0[0], v0[1], v0[2]
    p, q, s = v[0], v[1], v[2]
    k2 = b * b + c * c - q * q
    if k2 < -1e-14:
        return False, 0.0, 0.0
    k = math.sqrt(max(k2, 0.0))
    best4 = 0.0
    best5 = 0.0
    first = True
    for sign in (1.0, -1.0):
        uz = sign * k
        th5 = _wrap(math.atan2(uz, q) - math.atan2(c, b))
        th4 = _wrap(math.atan2(p, s) - math.atan2(a, uz))
        if first or abs(th5) < abs(best5) - 1e-12:
            best4 = th4
            best5 = th5
            first = False
    return True, best4, best5


@njit(cache=True, nogil=True)
def wrist_rotation(th4: float, th5: float, base: FloatArray, out: FloatArray) -> None:
    """R = Ry(Θ_H-4)·Rx(Θ_H-5)·R0, R0 = ``base`` (the palm's axes in O at zero angles)."""
    c4, s4 = math.cos(th4), math.sin(th4)
    c5, s5 = math.cos(th5), math.sin(th5)
    m = ((c4, s4 * s5, s4 * c5), (0.0, c5, -s5), (-s4, c4 * s5, c4 * c5))
    for i in range(3):
        for j in range(3):
            out[i, j] = m[i][0] * base[0, j] + m[i][1] * base[1, j] + m[i][2] * base[2, j]


@njit(cache=True, nogil=True)
def _thumb_residual(
    geom: FloatArray, a: float, rho2: float, s1: float, c1: float
) -> tuple[bool, float, float, float, float]:
    """Thumb equation F and dF/dphi at the flexion with sine s1 and cosine c1.

    Also returns gx·sin Θ13 (s) and the tip's offset along the roll axis (gz).
    """
    l13, l14, l15 = geom[4], geom[5], geom[6]
    s2 = 2.0 * s1 * c1
    c2 = c1 * c1 - s1 * s1
    gx = l14 * s1 + l15 * s2
    gz = l13 + l14 * c1 + l15 * c2
    dgx = l14 * c1 + 2 * l15 * c2
    dgz = -l14 * s1 - 2 * l15 * s2
    r2 = gx * gx - a * a
    if r2 <= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0
    root = math.sqrt(r2)
    s = root if gx >= 0.0 else -root
    ds = gx * dgx / s
    yy = geom[2] + s
    zz = geom[3] + gz
    return True, yy * yy + zz * zz - rho2, 2 * yy * ds + 2 * zz * dgz, s, gz


@njit(cache=True, nogil=True)
def _thumb_at(
    geom: FloatArray, a: float, rho2: float, phi: float
) -> tuple[bool, float, float, float, float]:
    return _thumb_residual(geom, a, rho2, math.sin(phi), math.cos(phi))


@njit(cache=True, nogil=True)
def thumb_ik(
    hand: HandArrays, target: FloatArray, decay: float
) -> tuple[bool, float, float, float]:
    """Step (iv): thumb angles (Θ_T-7, Θ_T-8, flexion) reaching ``target`` (joint-frame, 3).

    Rule: the two flexion joints are equal (the paper's equal-flexion relation). The base joint
    turns about an axis through P_T-C, so it keeps the target's x and its radius about that
    axis; the roll joint and the flexion must produce both, a one-dimensional equation in the
    flexion angle. It is scanned for sign changes and each root refined (Illinois); the root
    whose angles score best in the quality measure is kept.
    """
    geom = hand.thumb_geom
    lim = hand.limits
    tq = hand.finger_q[0]
    a = target[0] - geom[1]
    rho2 = target[1] * target[1] + target[2] * target[2]
    lo, hi = hand.thumb_scan[0], hand.thumb_scan[1]
    step = (hi - lo) / THUMB_SCAN
    best_q = -1.0
    out12 = 0.0
    out13 = 0.0
    outphi = 0.0
    # the scan steps sin/cos by angle addition: one rotation instead of two calls per cell
    sd = math.sin(step)
    cd = math.cos(step)
    sp = math.sin(lo)
    cp = math.cos(lo)
    ok_prev, f_prev, _, _, _ = _thumb_residual(geom, a, rho2, sp, cp)
    for i in range(1, THUMB_SCAN + 1):
        x1 = lo + i * step
        sp, cp = sp * cd + cp * sd, cp * cd - sp * sd
        ok1, f1, _, _, _ = _thumb_residual(geom, a, rho2, sp, cp)
        if ok_prev and ok1 and f_prev * f1 <= 0.0:
            xa, fa, xb, fb = x1 - step, f_prev, x1, f1
            side = 0
            x = xb
            for _ in range(40):
                if fb == fa:
                    break
                x = xb - fb * (xb - xa) / (fb - fa)
                okx, fx, _, _, _ = _thumb_at(geom, a, rho2, x)
                if not okx:
                    x = 0.5 * (xa + xb)
                    okx, fx, _, _, _ = _thumb_at(geom, a, rho2, x)
                    if not okx:
                        break
                if abs(fx) < 1e-15 or abs(xb - xa) < 1e-13:
                    break
                if fx * fb < 0.0:
                    xa, fa = xb, fb
                    side = 0
                else:
                    fa = fa * 0.5 if side == 1 else fa
                    side = 1
                xb, fb = x, fx
            okx, fx, _, s, gz = _thumb_at(geom, a, rho2, x)
            if okx and abs(fx) < 1e-10:
                gx = geom[5] * math.sin(x) + geom[6] * math.sin(2 * x)
                q13 = math.atan2(s / gx, a / gx)
                fy = geom[2] + s
                fz = geom[3] + gz
                q12 = _wrap(geom[0] * (math.atan2(target[2], target[1]) - math.atan2(fz, fy)))
                score = (
                    joint_quality(q12, lim[tq[0], 0], lim[tq[0], 1], decay)
                    * joint_quality(q13, lim[tq[1], 0], lim[tq[1], 1], decay)
                    * joint_quality(x, lim[tq[2], 0], lim[tq[2], 1], decay)
                    * joint_quality(x, lim[tq[3], 0], lim[tq[3], 1], decay)
                )
                if score > best_q:
                    best_q = score
                    out12, out13, outphi = q12, q13, x
        ok_prev, f_prev = ok1, f1
    return best_q >= 0.0, out12, out13, outphi


@njit(cache=True, nogil=True)
def hand_scratch_rot(
    a: FloatArray, b: FloatArray
) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
    """a @ b for 3x3 matrices, as nested tuples (no allocation)."""
    r0 = (
        a[0, 0] * b[0, 0] + a[0, 1] * b[1, 0] + a[0, 2] * b[2, 0],
        a[0, 0] * b[0, 1] + a[0, 1] * b[1, 1] + a[0, 2] * b[2, 1],
        a[0, 0] * b[0, 2] + a[0, 1] * b[1, 2] + a[0, 2] * b[2, 2],
    )
    r1 = (
        a[1, 0] * b[0, 0] + a[1, 1] * b[1, 0] + a[1, 2] * b[2, 0],
        a[1, 0] * b[0, 1] + a[1, 1] * b[1, 1] + a[1, 2] * b[2, 1],
        a[1, 0] * b[0, 2] + a[1, 1] * b[1, 2] + a[1, 2] * b[2, 2],
    )
    r2 = (
        a[2, 0] * b[0, 0] + a[2, 1] * b[1, 0] + a[2, 2] * b[2, 0],
        a[2, 0] * b[0, 1] + a[2, 1] * b[1, 1] + a[2, 2] * b[2, 1],
        a[2, 0] * b[0, 2] + a[2, 1] * b[1, 2] + a[2, 2] * b[2, 2],
    )
    return (r0, r1, r2)


@njit(cache=True, nogil=True)
def finger_on_face(
    hand: HandArrays,
    f: int,
    face_x: float,
    wrist_rot: FloatArray,
    wrist_pos: FloatArray,
    q: FloatArray,
) -> bool:
    """Step (vii) for index or ring: spread 0, contact on the fingers' face x = w/2 + r.

    Rule: with the spread joint at 0 the finger moves in one plane; the fingertip target is
    where that plane cuts the line x = w/2 + r, z = 0. The equal-flexion relation on the
    distance from the first flexion joint gives the flexion φ; the first flexion joint then
    turns the whole finger onto the target (Θ8 = φ + Δ, Θ9 = Θ10 = φ).
    """
    base_rot = hand.finger_base_rot[f]
    base_pos = hand.finger_base_pos[f]
    l0 = hand.finger_len[f, 0]
    rf = hand_scratch_rot(wrist_rot, base_rot)
    pb0 = wrist_pos[0] + wrist_rot[0, 0] * base_pos[0] + wrist_rot[0, 1] * base_pos[1]
    pb0 += wrist_rot[0, 2] * base_pos[2]
    pb1 = wrist_pos[1] + wrist_rot[1, 0] * base_pos[0] + wrist_rot[1, 1] * base_pos[1]
    pb1 += wrist_rot[1, 2] * base_pos[2]
    pb2 = wrist_pos[2] + wrist_rot[2, 0] * base_pos[0] + wrist_rot[2, 1] * base_pos[1]
    pb2 += wrist_rot[2, 2] * base_pos[2]
    pb = (pb0, pb1, pb2)
    ny = rf[1][1]
    if abs(ny) < 1e-9:
        return False
    y = pb[1] - (rf[0][1] * (face_x - pb[0]) + rf[2][1] * (0.0 - pb[2])) / ny
    d0 = face_x - (pb[0] + rf[0][2] * l0)
    d1 = y - (pb[1] + rf[1][2] * l0)
    d2 = 0.0 - (pb[2] + rf[2][2] * l0)
    ux = rf[0][0] * d0 + rf[1][0] * d1 + rf[2][0] * d2
    uz = rf[0][2] * d0 + rf[1][2] * d1 + rf[2][2] * d2
    ok, phi = flex_from_distance(hand, f, math.hypot(ux, uz))
    if not ok:
        return False
    x, z, _, _ = _flex_sum(hand.finger_len[f], phi)
    fq = hand.finger_q[f]
    q[fq[0]] = 0.0
    q[fq[1]] = _wrap(phi + math.atan2(ux, uz) - math.atan2(x, z))
    q[fq[2]] = phi
    q[fq[3]] = phi
    return True
