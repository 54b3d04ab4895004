"""Compiled steps (ii)–(vii) of the paper for one reference point P_T-C.

Object frame O (docs/geometry.md): x from the thumb's face to the fingers' face, z into the hand,
grasp plane z = 0. Fingertip-centre targets: thumb (-w/2 - r, 0, 0), middle (w/2 + r, 0, 0),
index and ring on the line x = w/2 + r, z = 0. The rules fixing what the paper leaves open
are in docs/geometry.md; each function below names the one it applies.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from service.core.hand.arrays import (
    C_SCAN,
    C_THUMB_AXIS,
    C_TURN_AXIS,
    C_TURN_POS,
    C_TURN_ROT,
    F_CENTRE,
    F_FRAME,
    F_ORIGIN,
    F_SIGN,
    F_VEC,
    F_Y0,
    I_COUNT,
    I_Q,
    MAX_FLEX,
    FloatArray,
    HandArrays,
    IntArray,
)
from service.core.hand.canonical import RANGE_MARGIN, THUMB_SCAN
from service.core.hand.roles import THUMB
from service.core.solve.quality import joint_quality

# Status codes, stored with every sample of a table set (so their values stay): 0 solved,
# else the step that failed.
OK = 0
OPPOSED_UNREACHABLE = 1  # step (ii): the finger the thumb opposes
NO_WRIST_ORIENTATION = 2  # step (iii)
THUMB_UNREACHABLE = 3  # step (iv)
ON_FACE_UNREACHABLE = (4, 5)  # step (vii), one per finger of roles.ON_FACE
BAD_INPUT = 6
PRUNED = 7  # offline: not searched, lower heights of its width were already infeasible
NO_REGION = 8  # online: no fitted region of the table holds the size
LIMIT_TOL = 1e-9  # rad: round-off allowance when testing a value against its range
HEIGHT_TOL = 1e-12  # m: round-off allowance on "allowed height >= desired height"


@njit(cache=True, nogil=True)
def is_valid(status: Any, in_limits: Any, allowed: Any, height: Any) -> Any:
    """The one definition of a valid configuration: solved, every joint and fingertip angle
    within its range, and the desired height free inside the hand. From a row's STATUS, INLIM
    and HALLOW and the desired height; scalars (compiled callers, one answer) or arrays (a
    batch) alike."""
    return (status == OK) & (in_limits > 0.5) & (allowed >= height - HEIGHT_TOL)


@njit(cache=True, nogil=True)
def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# The helpers called many times per configuration take a finger's arrays, not the whole
# HandArrays: numba passes that tuple (every one of its arrays) by value, and copying it at
# every call of a small helper cost more than the helper itself.


@njit(cache=True, nogil=True, inline="always")
def _flex_sum_cs(
    vec: FloatArray, count: int, c1: float, s1: float
) -> tuple[float, float, float, float]:
    """Equal-flexion tip (x, z) in a finger's canonical frame and its derivative in phi, from
    phi's cosine and sine; ``vec`` (2K,) its links' (x, z), ``count`` how many. Link k (from flexion
    joint k to the next, or to the tip centre) turns by k·phi."""
    ck = 1.0
    sk = 0.0
    x = 0.0
    z = 0.0
    dx = 0.0
    dz = 0.0
    for k in range(count):
        ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1  # angle addition: cos, sin of (k+1)·phi
        lx = vec[2 * k]
        lz = vec[2 * k + 1]
        px = lx * ck + lz * sk
        pz = lz * ck - lx * sk
        x += px
        z += pz
        dx += (k + 1) * pz
        dz -= (k + 1) * px
    return x, z, dx, dz


@njit(cache=True, nogil=True, inline="always")
def _flex_sum(vec: FloatArray, count: int, phi: float) -> tuple[float, float, float, float]:
    """:func:`_flex_sum_cs` at the angle phi."""
    return _flex_sum_cs(vec, count, math.cos(phi), math.sin(phi))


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
    lo = 0
    hi = n - 1
    while hi - lo > 1:  # bisection: numba's searchsorted costs more per call here
        mid = (lo + hi) // 2
        if table_d[mid] <= distance:
            lo = mid
        else:
            hi = mid
    i = lo
    t = (distance - table_d[i]) / (table_d[i + 1] - table_d[i])
    phi = table_phi[i] + t * (table_phi[i + 1] - table_phi[i])
    c = hand.fingers[f, F_CENTRE : F_CENTRE + 3]
    vec = hand.fingers[f, F_VEC : F_VEC + 2 * MAX_FLEX]
    count = hand.finger_index[f, I_COUNT]
    oy = hand.fingers[f, F_Y0] - c[1]
    off = oy * oy
    for _ in range(2):  # from ~1e-6 rad: 1e-12 after one step, round-off after two
        x, z, dx, dz = _flex_sum(vec, count, phi)
        ox = x - c[0]
        oz = z - c[2]
        g = ox * ox + off + oz * oz - distance * distance
        dg = 2.0 * ((x - c[0]) * dx + (z - c[2]) * dz)
        if dg == 0.0:
            break
        phi -= g / dg
    return True, phi


@njit(cache=True, nogil=True, inline="always")
def set_flexion(
    fq: IntArray, sign: FloatArray, count: int, first: float, phi: float, q: FloatArray
) -> None:
    """A finger's URDF flexion angles (joint indices ``fq``, signs, ``count`` of them): the
    first joint at ``first``, the others at phi."""
    q[fq[0]] = sign[0] * first
    for k in range(1, count):
        q[fq[k]] = sign[k] * phi


@njit(cache=True, nogil=True)
def flex_point(hand: HandArrays, f: int, phi: float, out: FloatArray) -> None:
    """Finger ``f``'s tip centre at equal flexion phi, in its chain's frame (root or thumb)."""
    chain = _chain(hand, f)
    flex_point_cs(chain, math.cos(phi), math.sin(phi), out)


@njit(cache=True, nogil=True, inline="always")
def flex_point_cs(chain: Any, c1: float, s1: float, out: FloatArray) -> None:
    """:func:`flex_point` from the flexion angle's cosine and sine; ``chain`` is a finger's
    (flex_vec, flex_count, flex_y0, flex_origin, flex_frame)."""
    vec, count, y, o, m = chain
    x, z, _, _ = _flex_sum_cs(vec, count, c1, s1)
    for i in range(3):
        out[i] = o[i] + m[3 * i] * x + m[3 * i + 1] * y + m[3 * i + 2] * z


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
    """R = Ry(Θ_H-4)·Rx(Θ_H-5)·R0, R0 = ``base`` (the palm's axes in O at zero angles, a
    row-major 3x3 as 9 floats)."""
    c4, s4 = math.cos(th4), math.sin(th4)
    c5, s5 = math.cos(th5), math.sin(th5)
    m = ((c4, s4 * s5, s4 * c5), (0.0, c5, -s5), (-s4, c4 * s5, c4 * c5))
    for i in range(3):
        for j in range(3):
            out[i, j] = m[i][0] * base[j] + m[i][1] * base[3 + j] + m[i][2] * base[6 + j]


@njit(cache=True, nogil=True, inline="always")
def _dot(a: FloatArray, b: FloatArray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, nogil=True, inline="always")
def _chain(hand: HandArrays, f: int) -> Any:
    """Finger ``f``'s flexion chain, as :func:`flex_point_cs` reads it."""
    row = hand.fingers[f]
    return (
        row[F_VEC : F_VEC + 2 * MAX_FLEX],
        hand.finger_index[f, I_COUNT],
        row[F_Y0],
        row[F_ORIGIN : F_ORIGIN + 3],
        row[F_FRAME : F_FRAME + 9],
    )


@njit(cache=True, nogil=True, inline="always")
def _thumb_residuals(
    chain: Any, a: FloatArray, cp: float, sp: float, c: FloatArray, g: FloatArray
) -> tuple[bool, float, float, float, float, float, float]:
    """The thumb's equation at flexion phi (cosine ``cp``, sine ``sp``) on both branches of
    the rotation joint.

    The reference joint keeps the tip's coordinate along its axis and its distance from
    P_T-C. The first fixes the rotation joint: A·cos θ + B·sin θ = d, two branches
    θ = atan2(B, A) ± acos(d / √(A² + B²)); the second is the residual F = |u|² - |t|² of the
    tip u, in closed form in cos θ and sin θ (no trigonometry past phi's). ``c`` holds the
    constants of one target (see :func:`thumb_ik`); ``g`` is scratch for the tip in the
    rotation joint's frame; ``chain`` the thumb's flexion chain (:func:`flex_point_cs`) and
    ``a`` the rotation joint's axis. Returns ok, F for σ = +1 and -1, then A, B, d, √(r² - d²).
    """
    flex_point_cs(chain, cp, sp, g)
    ag = _dot(a, g)
    cx = a[1] * g[2] - a[2] * g[1]
    cy = a[2] * g[0] - a[0] * g[2]
    cz = a[0] * g[1] - a[1] * g[0]
    big_a = c[0] * g[0] + c[1] * g[1] + c[2] * g[2] - ag * c[6]
    big_b = c[0] * cx + c[1] * cy + c[2] * cz
    d = c[8] - ag * c[6]
    r2 = big_a * big_a + big_b * big_b
    s2 = r2 - d * d
    if r2 < 1e-30 or s2 < 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    root = math.sqrt(s2)
    e1 = c[3] * g[0] + c[4] * g[1] + c[5] * g[2] - ag * c[7]
    e2 = c[3] * cx + c[4] * cy + c[5] * cz
    const = c[9] + _dot(g, g) + 2.0 * ag * c[7]
    cos_p = (big_a * d - big_b * root) / r2
    sin_p = (big_b * d + big_a * root) / r2
    cos_m = (big_a * d + big_b * root) / r2
    sin_m = (big_b * d - big_a * root) / r2
    f_plus = const + 2.0 * (e1 * cos_p + e2 * sin_p)
    f_minus = const + 2.0 * (e1 * cos_m + e2 * sin_m)
    return True, f_plus, f_minus, big_a, big_b, d, root


@njit(cache=True, nogil=True, inline="always")
def _thumb_branch(
    chain: Any, a: FloatArray, phi: float, sigma: float, c: FloatArray, g: FloatArray
) -> tuple[bool, float]:
    cp, sp = math.cos(phi), math.sin(phi)
    ok, f_plus, f_minus, _, _, _, _ = _thumb_residuals(chain, a, cp, sp, c, g)
    return ok, f_plus if sigma > 0.0 else f_minus


@njit(cache=True, nogil=True)
def _thumb_root(
    chain: Any, a: FloatArray, xa: float, fa: float, xb: float, fb: float, sigma: float,
    c: FloatArray, g: FloatArray,
) -> tuple[bool, float]:  # fmt: skip
    """Refine a sign change of branch ``sigma`` between xa and xb (Illinois)."""
    side = 0
    x = xb
    for _ in range(40):
        if fb == fa:
            break
        x = xb - fb * (xb - xa) / (fb - fa)
        okx, fx = _thumb_branch(chain, a, x, sigma, c, g)
        if not okx:
            x = 0.5 * (xa + xb)
            okx, fx = _thumb_branch(chain, a, x, sigma, c, g)
            if not okx:
                return False, x
        if abs(fx) < 1e-15 or abs(xb - xa) < 1e-13:
            break
        if fx * fb < 0.0:
            xa, fa = xb, fb
            side = 0
        else:
            fa = fa * 0.5 if side == 1 else fa
            side = 1
        xb, fb = x, fx
    okx, fx = _thumb_branch(chain, a, x, sigma, c, g)
    return okx and abs(fx) < 1e-10, x


@njit(cache=True, nogil=True)
def _thumb_angles(
    hand: HandArrays, phi: float, sigma: float, c: FloatArray, target: FloatArray,
    g: FloatArray,
) -> tuple[float, float]:  # fmt: skip
    """The reference and rotation joints' angles at a root phi of branch ``sigma``."""
    chain = _chain(hand, THUMB)
    a = hand.constants[C_TURN_AXIS : C_TURN_AXIS + 3]
    _, _, _, big_a, big_b, d, root = _thumb_residuals(chain, a, math.cos(phi), math.sin(phi), c, g)
    r2 = big_a * big_a + big_b * big_b
    cos_t = (big_a * d - sigma * big_b * root) / r2
    sin_t = (big_b * d + sigma * big_a * root) / r2
    turn = math.atan2(sin_t, cos_t)
    ag = _dot(a, g)
    cx = a[1] * g[2] - a[2] * g[1]
    cy = a[2] * g[0] - a[0] * g[2]
    cz = a[0] * g[1] - a[1] * g[0]
    w0 = g[0] * cos_t + cx * sin_t + a[0] * ag * (1.0 - cos_t)
    w1 = g[1] * cos_t + cy * sin_t + a[1] * ag * (1.0 - cos_t)
    w2 = g[2] * cos_t + cz * sin_t + a[2] * ag * (1.0 - cos_t)
    rot = hand.constants[C_TURN_ROT : C_TURN_ROT + 9]
    p = hand.constants[C_TURN_POS : C_TURN_POS + 3]
    u0 = p[0] + rot[0] * w0 + rot[1] * w1 + rot[2] * w2
    u1 = p[1] + rot[3] * w0 + rot[4] * w1 + rot[5] * w2
    u2 = p[2] + rot[6] * w0 + rot[7] * w1 + rot[8] * w2
    # the reference joint turns u onto the target about its axis
    ax = hand.constants[C_THUMB_AXIS : C_THUMB_AXIS + 3]
    along = (ax[0] * u0 + ax[1] * u1 + ax[2] * u2) * _dot(ax, target)
    kx = u1 * target[2] - u2 * target[1]
    ky = u2 * target[0] - u0 * target[2]
    kz = u0 * target[1] - u1 * target[0]
    base = math.atan2(
        ax[0] * kx + ax[1] * ky + ax[2] * kz,
        u0 * target[0] + u1 * target[1] + u2 * target[2] - along,
    )
    return base, turn


@njit(cache=True, nogil=True)
def thumb_ik(hand: HandArrays, target: FloatArray, decay: float, q: FloatArray) -> bool:
    """Step (iv): thumb angles reaching ``target`` (reference joint's origin frame, 3).

    Rule: the flexion joints are equal (the paper's equal-flexion relation). The reference
    joint turns about an axis through P_T-C, so it keeps the target's coordinate along that
    axis and its distance from P_T-C; the rotation joint (two branches, closed form) and the
    flexion must produce both: a one-dimensional equation in the flexion angle per branch.
    It is scanned for sign changes and each root refined (Illinois); the root whose angles
    score best in the quality measure is kept. Writes the thumb's angles into ``q``.
    """
    lim = hand.limits
    ax = hand.constants[C_THUMB_AXIS : C_THUMB_AXIS + 3]
    rot = hand.constants[C_TURN_ROT : C_TURN_ROT + 9]
    p = hand.constants[C_TURN_POS : C_TURN_POS + 3]
    c = np.empty(10)
    for i in range(3):  # the reference axis b and the rotation joint's offset e, in its frame
        c[i] = rot[i] * ax[0] + rot[3 + i] * ax[1] + rot[6 + i] * ax[2]
        c[3 + i] = rot[i] * p[0] + rot[3 + i] * p[1] + rot[6 + i] * p[2]
    a = hand.constants[C_TURN_AXIS : C_TURN_AXIS + 3]
    c[6] = a[0] * c[0] + a[1] * c[1] + a[2] * c[2]
    c[7] = a[0] * c[3] + a[1] * c[4] + a[2] * c[5]
    c[8] = _dot(ax, target) - _dot(ax, p)  # what the rotation joint must give along the axis
    c[9] = _dot(p, p) - _dot(target, target)
    g = np.empty(3)
    chain = _chain(hand, THUMB)
    turn_axis = a
    lo, hi = hand.constants[C_SCAN], hand.constants[C_SCAN + 1]
    step = (hi - lo) / THUMB_SCAN
    tq = hand.thumb_q
    fq = hand.finger_index[THUMB, I_Q : I_Q + MAX_FLEX]
    fs = hand.fingers[THUMB, F_SIGN : F_SIGN + MAX_FLEX]
    n_flex = hand.finger_index[THUMB, I_COUNT]
    best_q = -1.0
    best_base = 0.0
    best_turn = 0.0
    best_phi = 0.0
    # the scan steps cos/sin by angle addition: one rotation instead of two calls per cell
    sd = math.sin(step)
    cd = math.cos(step)
    sp = math.sin(lo)
    cp = math.cos(lo)
    turn_lo = lim[tq[1], 0] - RANGE_MARGIN
    turn_hi = lim[tq[1], 1] + RANGE_MARGIN
    ok_prev, fp_prev, fm_prev, a_prev, b_prev, d_prev, r_prev = _thumb_residuals(
        chain, turn_axis, cp, sp, c, g
    )
    for i in range(1, THUMB_SCAN + 1):
        x1 = lo + i * step
        cp, sp = cp * cd - sp * sd, sp * cd + cp * sd
        ok1, fp1, fm1, a1, b1, d1, r1 = _thumb_residuals(chain, turn_axis, cp, sp, c, g)
        if ok_prev and ok1:
            for sigma in (1.0, -1.0):
                fa = fp_prev if sigma > 0.0 else fm_prev
                fb = fp1 if sigma > 0.0 else fm1
                if fa * fb > 0.0:
                    continue
                # a branch whose rotation angle lies past its range (and the margin the
                # search climbs back from) at both ends of the cell holds no usable root
                t0 = math.atan2(
                    b_prev * d_prev + sigma * a_prev * r_prev,
                    a_prev * d_prev - sigma * b_prev * r_prev,
                )
                t1 = math.atan2(b1 * d1 + sigma * a1 * r1, a1 * d1 - sigma * b1 * r1)
                if not (turn_lo <= t0 <= turn_hi or turn_lo <= t1 <= turn_hi):
                    continue
                found, x = _thumb_root(chain, turn_axis, x1 - step, fa, x1, fb, sigma, c, g)
                if not found:
                    continue
                base, turn = _thumb_angles(hand, x, sigma, c, target, g)
                score = joint_quality(base, lim[tq[0], 0], lim[tq[0], 1], decay)
                score *= joint_quality(turn, lim[tq[1], 0], lim[tq[1], 1], decay)
                for k in range(n_flex):
                    j = fq[k]
                    score *= joint_quality(fs[k] * x, lim[j, 0], lim[j, 1], decay)
                if score > best_q:
                    best_q = score
                    best_base, best_turn, best_phi = base, turn, x
        ok_prev, fp_prev, fm_prev = ok1, fp1, fm1
        a_prev, b_prev, d_prev, r_prev = a1, b1, d1, r1
    if best_q < 0.0:
        return False
    q[tq[0]] = best_base
    q[tq[1]] = best_turn
    set_flexion(fq, fs, n_flex, best_phi, best_phi, q)
    return True


@njit(cache=True, nogil=True, inline="always")
def _rotate(m: FloatArray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """m @ (x, y, z) for a 3x3 ``m``, as scalars."""
    return (
        m[0, 0] * x + m[0, 1] * y + m[0, 2] * z,
        m[1, 0] * x + m[1, 1] * y + m[1, 2] * z,
        m[2, 0] * x + m[2, 1] * y + m[2, 2] * z,
    )


@njit(cache=True, nogil=True)
def finger_on_face(
    hand: HandArrays,
    f: int,
    face_x: float,
    wrist_rot: FloatArray,
    wrist_pos: FloatArray,
    q: FloatArray,
) -> bool:
    """Step (vii) for index or ring: abduction at rest, contact on the face x = face_x.

    Rule: with its abduction at rest the finger moves in one plane (its flexion axes are
    parallel); the fingertip target is where that plane, shifted by the tip's offset off it,
    cuts the line x = w/2 + r, z = 0. The equal-flexion relation on the in-plane distance from
    the first flexion joint gives the flexion φ; the first flexion joint then turns the whole
    finger onto the target (Θ8 = φ + Δ, Θ9 = Θ10 = φ).
    """
    row = hand.fingers[f]
    o = row[F_ORIGIN : F_ORIGIN + 3]
    m = row[F_FRAME : F_FRAME + 9]  # row-major: column k is m[k], m[3 + k], m[6 + k]
    # the canonical frame's origin in O, and its axes x, y, z in O (scalars: numba allocates
    # every small array, and a few allocations cost as much as this whole step)
    ob0 = wrist_pos[0] + wrist_rot[0, 0] * o[0] + wrist_rot[0, 1] * o[1] + wrist_rot[0, 2] * o[2]
    ob1 = wrist_pos[1] + wrist_rot[1, 0] * o[0] + wrist_rot[1, 1] * o[1] + wrist_rot[1, 2] * o[2]
    ob2 = wrist_pos[2] + wrist_rot[2, 0] * o[0] + wrist_rot[2, 1] * o[1] + wrist_rot[2, 2] * o[2]
    ex0, ex1, ex2 = _rotate(wrist_rot, m[0], m[3], m[6])
    ey0, ey1, ey2 = _rotate(wrist_rot, m[1], m[4], m[7])
    ez0, ez1, ez2 = _rotate(wrist_rot, m[2], m[5], m[8])
    if abs(ey1) < 1e-9:
        return False
    # (target - ob)·ey = y0 with target = (face_x, y, 0)
    y = ob1 + (row[F_Y0] - ey0 * (face_x - ob0) - ey2 * (0.0 - ob2)) / ey1
    d0 = face_x - ob0
    d1 = y - ob1
    d2 = 0.0 - ob2
    ux = ex0 * d0 + ex1 * d1 + ex2 * d2
    uz = ez0 * d0 + ez1 * d1 + ez2 * d2
    ok, phi = flex_from_distance(hand, f, math.hypot(ux, uz))
    if not ok:
        return False
    count = hand.finger_index[f, I_COUNT]
    x, z, _, _ = _flex_sum(row[F_VEC : F_VEC + 2 * MAX_FLEX], count, phi)
    first = _wrap(phi + math.atan2(ux, uz) - math.atan2(x, z))
    fq = hand.finger_index[f, I_Q : I_Q + MAX_FLEX]
    set_flexion(fq, row[F_SIGN : F_SIGN + MAX_FLEX], count, first, phi, q)
    return True
