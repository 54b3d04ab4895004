"""A box's whole compiled search in one call (:func:`box_search`): its sizes, their table
rows, the fingertips-on-faces test, the ranking, the support-plane check and the postures of
the chosen candidates. :mod:`service.core.box.grasps` states the method; this is its arithmetic.

Why one call: the same search as six compiled calls with NumPy glue between them cost far more,
more again with a support plane, mostly in Python and array hand-overs; in one call it costs
much less (``bench/bench_box.py`` times it against one table answer: docs/performance.md).
The table's arrays come packed as for one table answer (:mod:`service.core.table.path`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from service.core.hand.arrays import F_TIP_RADIUS, G_USED, FloatArray
from service.core.hand.roles import N_FINGERS
from service.core.kinematics.tree import link_poses, lowest_along
from service.core.postures.compute import P_PREGRASP, P_WRIST, postures_one
from service.core.solve.ik import is_valid
from service.core.solve.layout import CONT, HALLOW, INLIM, Q0, QUAL, STATUS, WPOS, WROT
from service.core.table.lookup import table_solve_one

AXES = "xyz"
DEPTHS = 8  # depths tried per (width axis, approach axis)
Q_TIE = 1e-3  # Q values closer than this rank by the tie-breaks
# A candidate every contact of which keeps a fingertip radius from its face's edges ranks
# above every one that does not (a contact at an edge rolls off it): its Q rank gets this.
MARGIN_RANK = 10 * round(1.0 / Q_TIE)
# A grasp of two contacts (a pinch) resists a turn about their line by the pads' torsional
# friction only: one whose line passes within BALANCE_LEVER of the box's centre, measured
# square to the support's normal (the weight's lever about the line), ranks above every one
# whose line does not, the edge margin's class included (a lift turns those out of the hand:
# bench/bench_box_types.py).
BALANCE_LEVER = 0.005  # m
BALANCE_RANK = 2 * MARGIN_RANK
SLIDE_TOL = 1e-9  # m: a slide that clears the support by round-off only still clears
CLEARANCE_TIE = 1e-9  # m: support clearances are compared rounded to this (then enumeration)

# What box_search found.
FOUND = 0
TOO_THIN = 1  # no face leaves min_below under a grasp plane at the grid's lowest height
NONE_VALID = 2  # no size of the box has a valid table row
NONE_ON_FACES = 3  # every valid one puts a fingertip beyond the box's edge
NONE_CLEAR = 4  # every one on the faces takes the hand through the support plane

NOT_TRIED = -9  # a size's code where its depth does not exist


def _frames() -> list[tuple[int, int, int, int, np.ndarray]]:
    """(width axis, approach axis, approach sign, thumb sign, O's axes in the box frame as
    columns) for the 24 frames."""
    out = []
    eye = np.eye(3)
    for i in range(3):
        for j in range(3):
            if j == i:
                continue
            for sz in (1, -1):
                for sx in (-1, 1):  # the thumb's face is -x of O: -sx along box axis i
                    x, z = sx * eye[i], sz * eye[j]
                    out.append((i, j, sz, sx, np.column_stack([x, np.cross(z, x), z])))
    return out


FRAMES = _frames()
N_FRAMES = len(FRAMES)
# The six (width axis, approach axis) pairs; the four frames of a pair share their sizes.
PAIRS = tuple((i, j) for i in range(3) for j in range(3) if j != i)
PAIR_WIDTH = np.array([i for i, _ in PAIRS])
PAIR_APPROACH = np.array([j for _, j in PAIRS])
PAIR_ALONG = 3 - PAIR_WIDTH - PAIR_APPROACH  # the third axis: O's y
FRAME_PAIR = np.array([PAIRS.index((f[0], f[1])) for f in FRAMES])
FRAME_AXES = np.stack([f[4] for f in FRAMES])  # O's axes in the box frame, (24, 3, 3)
N_SIZES = len(PAIRS) * DEPTHS
N_CANDIDATES = N_FRAMES * DEPTHS


@njit(cache=True, nogil=True)
def _sizes(
    size: FloatArray, h0: float, h1: float, min_below: float
) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Size k = pair · DEPTHS + d: the ``DEPTHS`` depths from the grid's lowest height to the
    box's extent along the approach less ``min_below``, the width, and which exist (none
    where that range is empty, one where it is a point)."""
    h = np.empty(N_SIZES)
    w = np.empty(N_SIZES)
    exists = np.zeros(N_SIZES, dtype=np.bool_)
    for pair in range(PAIR_WIDTH.shape[0]):
        top = min(size[PAIR_APPROACH[pair]] - min_below, h1)
        span = top - h0
        stop = max(top, h0)
        step = (stop - h0) / (DEPTHS - 1)
        for d in range(DEPTHS):
            k = pair * DEPTHS + d
            h[k] = stop if d == DEPTHS - 1 else d * step + h0
            w[k] = size[PAIR_WIDTH[pair]]
            exists[k] = span >= 0.0 and (span > 0.0 or d == 0)
        # the inner depth nearest the box's middle moves onto it: a side grasp whose plane
        # holds the centre (a pinch's balance, BALANCE_LEVER)
        middle = 0.5 * size[PAIR_APPROACH[pair]]
        if span > 0.0 and h0 < middle < top:
            d = min(max(int(np.rint((middle - h0) / step)), 1), DEPTHS - 2)
            h[pair * DEPTHS + d] = middle
    return h, w, exists


@njit(cache=True, nogil=True)
def _placement(
    box_rot: FloatArray,
    centre: FloatArray,
    size: FloatArray,
    frame: int,
    depth: float,
    rot: FloatArray,
    pos: FloatArray,
) -> None:
    """World from O of ``frame`` at ``depth`` into ``rot`` (3, 3), ``pos`` (3,): O's origin
    on the box's axis, the depth below the approached face (O's +z in the box)."""
    axes = FRAME_AXES[frame]
    for i in range(3):
        for j in range(3):
            # 0.0 first: a sum of three -0.0 products is -0.0, which JSON would write
            rot[i, j] = (
                0.0
                + box_rot[i, 0] * axes[0, j]
                + box_rot[i, 1] * axes[1, j]
                + box_rot[i, 2] * axes[2, j]
            )
    below_face = 0.5 * size[PAIR_APPROACH[FRAME_PAIR[frame]]] - depth
    for i in range(3):
        pos[i] = centre[i] + rot[i, 2] * below_face


@njit(cache=True, nogil=True)
def _slid(pos: FloatArray, rot: FloatArray, slide: float) -> None:
    """O moved by ``slide`` along its y (the fingers' line) in ``pos``."""
    for i in range(3):
        pos[i] += rot[i, 1] * slide


@njit(cache=True, nogil=True)
def _slide_range(hand: Any, row: FloatArray, half: float, keep_margin: bool) -> tuple[float, float]:
    """The slides along O's y that keep every contact of the grasp type on the face
    (``half`` its half extent there), with ``keep_margin`` a fingertip radius from its
    edges; lo > hi where none does."""
    lo, hi = -np.inf, np.inf
    for f in range(N_FINGERS):
        if hand.grasp[G_USED + f] == 1:
            margin = hand.fingers[f, F_TIP_RADIUS] if keep_margin else 0.0
            y = row[CONT + 3 * f + 1]
            lo = max(lo, -half + margin - y)
            hi = min(hi, half - margin - y)
    return lo, hi


@njit(cache=True, nogil=True)
def _edge_margin(hand: Any, row: FloatArray, size: FloatArray, k: int, depth: float) -> bool:
    """Whether every contact of size ``k``, centred on its face, keeps a fingertip radius
    from the face's edges: along the approach (the grasp plane ``depth`` below the face and
    the box's far edge) and along the fingers' line."""
    pair = k // DEPTHS
    extent = size[PAIR_APPROACH[pair]]
    half = 0.5 * size[PAIR_ALONG[pair]]
    for f in range(N_FINGERS):
        if hand.grasp[G_USED + f] == 1:
            r = hand.fingers[f, F_TIP_RADIUS]
            y = abs(row[CONT + 3 * f + 1])
            if depth < r or extent - depth < r or half - y < r:
                return False
    return True


@njit(cache=True, nogil=True)
def _plane_in_root(
    row: FloatArray,
    world_rot: FloatArray,
    world_pos: FloatArray,
    normal: FloatArray,
    offset: float,
    n_obj: FloatArray,
    n_root: FloatArray,
) -> float:
    """The plane ``normal · p = offset`` (world) in O (``n_obj``) and in the hand's root-link
    frame (``n_root``), where the compiled geometry is placed; returns its offset there."""
    for i in range(3):
        n_obj[i] = (
            world_rot[0, i] * normal[0] + world_rot[1, i] * normal[1] + world_rot[2, i] * normal[2]
        )
    off_root = offset - (
        world_pos[0] * normal[0] + world_pos[1] * normal[1] + world_pos[2] * normal[2]
    )
    wr = row[WROT : WROT + 9]
    for i in range(3):
        n_root[i] = wr[i] * n_obj[0] + wr[3 + i] * n_obj[1] + wr[6 + i] * n_obj[2]
    return off_root - (n_obj[0] * row[WPOS] + n_obj[1] * row[WPOS + 1] + n_obj[2] * row[WPOS + 2])


@njit(cache=True, nogil=True)
def _lowest(
    kin: Any, joints: FloatArray, n_root: FloatArray, q: FloatArray, rot: Any, pos: Any
) -> float:
    """The hand's least height along ``n_root`` (root-link frame) at ``joints``."""
    q[:] = joints
    link_poses(q, kin, rot, pos)
    return lowest_along(kin, rot, pos, n_root[0], n_root[1], n_root[2])


@njit(cache=True, nogil=True)
def _pregrasp_clearance(
    kin: Any,
    row: FloatArray,
    postures: FloatArray,
    grasp: float,
    n_obj: FloatArray,
    n_root: FloatArray,
    off_root: float,
    q: FloatArray,
    rot: Any,
    pos: Any,
) -> float:
    """The clearance of a candidate whose grasp posture clears the plane by ``grasp``: the
    least of that and the pre-grasp posture's at both ends of the approach (the distance to a
    plane is linear along it, and the approach moves the pre-grasp hand rigidly: its far end
    is the near end's distance plus the plane normal's share of the move)."""
    n = q.shape[0]
    moved = 0.0
    for i in range(3):
        moved += n_obj[i] * (postures[P_WRIST + i] - row[WPOS + i])
    pregrasp = _lowest(kin, postures[P_PREGRASP : P_PREGRASP + n], n_root, q, rot, pos) - off_root
    return min(min(grasp, pregrasp), pregrasp + moved)


@njit(cache=True, nogil=True)
def _before(a_q: int, a_h: float, a_c: int, b_q: int, b_h: float, b_c: int) -> bool:
    """Rank order: the higher Q (to Q_TIE), then the deeper grasp, then the enumeration."""
    if a_q != b_q:
        return a_q > b_q
    if a_h != b_h:
        return a_h > b_h
    return a_c < b_c


@njit(cache=True, nogil=True)
def _pinch_fingers(hand: Any) -> tuple[int, int]:
    """The two fingers of a two-contact grasp type, or (-1, -1) for a grasp of more."""
    a, b, used = -1, -1, 0
    for f in range(N_FINGERS):
        if hand.grasp[G_USED + f] == 1:
            if used == 0:
                a = f
            else:
                b = f
            used += 1
    return (a, b) if used == 2 else (-1, -1)


@njit(cache=True, nogil=True)
def _balanced(
    row: FloatArray, fa: int, fb: int, size: FloatArray, frame: int, depth: float, down: FloatArray
) -> bool:
    """Whether the line of the contacts of fingers ``fa`` and ``fb`` passes within
    BALANCE_LEVER of the box's centre, square to ``down`` (O's frame ``frame`` in the box;
    ``down`` in the box frame)."""
    a = row[CONT + 3 * fa : CONT + 3 * fa + 3]
    u = row[CONT + 3 * fb : CONT + 3 * fb + 3] - a
    u = u / np.sqrt(u @ u)
    g = FRAME_AXES[frame].T @ down  # the weight's direction in O
    r = -a  # from contact a to the centre, at (0, 0, -(extent/2 - depth)) in O
    r[2] -= 0.5 * size[PAIR_APPROACH[FRAME_PAIR[frame]]] - depth
    return abs(u @ np.cross(r, g)) <= BALANCE_LEVER


@njit(cache=True, nogil=True)
def _ranked(
    hand: Any,
    size: FloatArray,
    rows: FloatArray,
    h: FloatArray,
    on_faces: np.ndarray,
    down: FloatArray,
    has_down: bool,
) -> tuple[Any, Any, Any]:
    """The candidates c = frame · DEPTHS + d whose size is on the faces, in rank order, with
    their sizes k and ranks: with a support (``down``: its inward normal in the box frame), a
    two-contact grasp's balance (:func:`_balanced`) first; the contacts' edge margin
    (:func:`_edge_margin`); then Q (to Q_TIE)."""
    n = 0
    cand = np.empty(N_CANDIDATES, dtype=np.int64)
    for c in range(N_CANDIDATES):
        if on_faces[FRAME_PAIR[c // DEPTHS] * DEPTHS + c % DEPTHS]:
            cand[n] = c
            n += 1
    cand = cand[:n]
    k_of = np.empty(n, dtype=np.int64)
    q_rank = np.empty(n, dtype=np.int64)
    fa, fb = _pinch_fingers(hand)
    balance = has_down and fa >= 0  # a grasp of three or more contacts is not on one line
    for m in range(n):
        k_of[m] = FRAME_PAIR[cand[m] // DEPTHS] * DEPTHS + cand[m] % DEPTHS
        q_rank[m] = np.int64(np.rint(rows[k_of[m], QUAL] / Q_TIE))
        if _edge_margin(hand, rows[k_of[m]], size, k_of[m], h[k_of[m]]):
            q_rank[m] += MARGIN_RANK
        if balance and _balanced(rows[k_of[m]], fa, fb, size, cand[m] // DEPTHS, h[k_of[m]], down):
            q_rank[m] += BALANCE_RANK
    # insertion sort: at most N_CANDIDATES, and numba's argsort takes no compound key
    for m in range(1, n):
        c, k, r = cand[m], k_of[m], q_rank[m]
        j = m - 1
        while j >= 0 and _before(r, h[k], c, q_rank[j], h[k_of[j]], cand[j]):
            cand[j + 1], k_of[j + 1], q_rank[j + 1] = cand[j], k_of[j], q_rank[j]
            j -= 1
        cand[j + 1], k_of[j + 1], q_rank[j + 1] = c, k, r
    return cand, k_of, q_rank


@njit(cache=True, nogil=True)
def box_search(
    packed: Any,
    size: FloatArray,
    box_rot: FloatArray,
    centre: FloatArray,
    h0: float,
    h1: float,
    min_below: float,
    has_support: bool,
    normal: FloatArray,
    offset: float,
    max_candidates: int,
    dedupe: bool,
    pregrasp_clearance: float,
    force: float,
    stiffness: float,
) -> tuple[Any, ...]:
    """The ranked grasps of a box (``size`` (3,), world from box ``box_rot``, ``centre``) by
    the table of ``packed`` (:func:`service.core.table.path.pack`), at most
    ``max_candidates``: one per frame, or per (width axis, approach axis) with ``dedupe``;
    with ``has_support``, only those above the plane ``normal · p = offset``.

    ``pregrasp_clearance``, ``force``, ``stiffness``: the execution's (``Execution``).

    Returns (status: FOUND or why none, the sizes' h, w, codes (region, a negative refusal
    or NOT_TRIED) and rows, then per grasp found in rank order: its size k, frame, support
    clearance (inf without a support), postures row, world-from-O rotation and position; for
    NONE_CLEAR the best support clearance of any candidate; and each grasp's slide along the
    fingers' line from the face's middle)."""
    t, hand, decay, kin, fa = packed[0]
    n = hand.limits.shape[0]
    h, w, exists = _sizes(size, h0, h1, min_below)
    codes = np.full(N_SIZES, NOT_TRIED, dtype=np.int64)
    rows = np.full((N_SIZES, Q0 + n), np.nan)
    found = (
        np.empty(max_candidates, dtype=np.int64),  # size k
        np.empty(max_candidates, dtype=np.int64),  # frame
        np.empty(max_candidates),  # support clearance
        np.empty((max_candidates, P_PREGRASP + 2 * n)),  # postures
        np.empty((max_candidates, 3, 3)),  # world from O
        np.empty((max_candidates, 3)),
        np.empty(max_candidates),  # slide along the fingers' line
    )
    status, count, best = TOO_THIN, 0, -np.inf
    if exists.any():
        any_valid, on_faces = _solve_sizes(t, hand, decay, size, h, w, exists, codes, rows)
        status = NONE_ON_FACES if any_valid else NONE_VALID
        if on_faces.any():
            down = -(box_rot.T @ normal)  # the weight's direction in the box frame
            cand, k_of, q_rank = _ranked(hand, size, rows, h, on_faces, down, has_support)
            ctx = (kin, fa, hand, rows, h, w, pregrasp_clearance, force, stiffness)
            placed = (size, box_rot, centre)
            if has_support:
                count, best = _first_clear_per_key(
                    ctx, placed, normal, offset, cand, k_of, q_rank, dedupe, found
                )
                status = FOUND if count else NONE_CLEAR
            else:
                count, status = _first_per_key(ctx, placed, cand, k_of, dedupe, found), FOUND
    k, frame, gap, posture, rot, pos, slide = found
    return (
        status, h, w, codes, rows, k[:count], frame[:count], gap[:count], posture[:count],
        rot[:count], pos[:count], best, slide[:count],
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _solve_sizes(
    t: Any,
    hand: Any,
    decay: FloatArray,
    size: FloatArray,
    h: FloatArray,
    w: FloatArray,
    exists: np.ndarray,
    codes: np.ndarray,
    rows: FloatArray,
) -> tuple[bool, np.ndarray]:
    """The table's row of every existing size into ``rows`` (its code into ``codes``):
    whether any is valid, and which are valid with the contacts on the faces (their O y
    within the box's third edge)."""
    on_faces = np.zeros(N_SIZES, dtype=np.bool_)
    any_valid = False
    for k in range(N_SIZES):
        if not exists[k]:
            continue
        codes[k] = table_solve_one(t, h[k], w[k], hand, decay, rows[k])
        r = rows[k]
        if codes[k] < 0 or not is_valid(r[STATUS], r[INLIM], r[HALLOW], h[k]):
            continue
        any_valid = True
        half = 0.5 * size[PAIR_ALONG[k // DEPTHS]] + 1e-12
        on_faces[k] = True
        for f in range(N_FINGERS):  # the fingers the grasp type touches the box with
            if hand.grasp[G_USED + f] == 1 and not abs(r[CONT + 3 * f + 1]) <= half:
                on_faces[k] = False
    return any_valid, on_faces


@njit(cache=True, nogil=True)
def _keep(
    k: int,
    frame: int,
    gap: float,
    postures: FloatArray,
    world_rot: FloatArray,
    world_pos: FloatArray,
    slide: float,
    found: Any,
    count: int,
) -> None:
    """Grasp ``count`` of ``found`` (:func:`box_search`'s arrays)."""
    found_k, found_frame, found_clear, found_post, found_rot, found_pos, found_slide = found
    found_k[count], found_frame[count], found_clear[count] = k, frame, gap
    found_post[count] = postures
    found_rot[count] = world_rot
    found_pos[count] = world_pos
    found_slide[count] = slide


@njit(cache=True, nogil=True)
def _slide_for(hand: Any, row: FloatArray, half: float, wanted: float) -> float:
    """The slide nearest ``wanted`` that keeps the contacts a fingertip radius from the
    face's edges, or, where that falls short of it, on the face at all."""
    lo, hi = _slide_range(hand, row, half, True)
    if lo <= hi:
        slide = min(max(wanted, lo), hi)
        if slide == wanted:
            return slide
    lo, hi = _slide_range(hand, row, half, False)
    return min(max(wanted, lo), hi)


@njit(cache=True, nogil=True)
def _first_per_key(ctx: Any, placed: Any, cand: Any, k_of: Any, dedupe: bool, found: Any) -> int:
    """Without a support every candidate clears: the first of each key (frame, or pair
    with ``dedupe``) in rank order is its grasp. Returns how many ``found`` holds."""
    kin, fa, _, rows, h, w, pregrasp_clearance, force, stiffness = ctx
    size, box_rot, centre = placed
    postures = np.empty(found[3].shape[1])
    world_rot = np.empty((3, 3))
    world_pos = np.empty(3)
    done = np.zeros(N_FRAMES, dtype=np.bool_)
    count = 0
    for p in range(cand.shape[0]):
        if count == found[0].shape[0]:
            break
        frame = cand[p] // DEPTHS
        key = FRAME_PAIR[frame] if dedupe else frame
        if done[key]:
            continue
        done[key] = True
        k = k_of[p]
        postures_one(kin, fa, rows[k], h[k], w[k], pregrasp_clearance, force, stiffness, postures)
        _placement(box_rot, centre, size, frame, h[k], world_rot, world_pos)
        _keep(k, frame, np.inf, postures, world_rot, world_pos, 0.0, found, count)
        count += 1
    return count


@njit(cache=True, nogil=True)
def _first_clear_per_key(
    ctx: Any,
    placed: Any,
    normal: FloatArray,
    offset: float,
    cand: Any,
    k_of: Any,
    q_rank: Any,
    dedupe: bool,
    found: Any,
) -> tuple[int, float]:
    """With a support: in rank order, a group of equal (rank, depth) at a time, the
    clearances of its members whose key has no grasp yet (their postures only where the
    grasp posture clears the plane), which break the group's ties, then the enumeration
    order; the first of each key that clears is its grasp. A candidate whose hand crosses
    the plane centred on the face is slid along the fingers' line away from it (the hand is
    rigid in O: its clearance grows linearly with the slide), as far as that clears it and
    the contacts keep a fingertip radius from the face's edges, or stay on the face at all
    (:func:`_slide_for`). Returns (how many ``found`` holds, the best clearance of all
    evaluated)."""
    kin, fa, hand, rows, h, w, pregrasp_clearance, force, stiffness = ctx
    size, box_rot, centre = placed
    m = cand.shape[0]
    n = kin.limits.shape[0]
    n_links = kin.link_parent.shape[0]
    q, rot, pos = np.empty(n), np.empty((n_links, 3, 3)), np.empty((n_links, 3))
    gaps = np.full(m, -np.inf)
    posture_rows = np.empty((m, found[3].shape[1]))
    world_rot, world_pos = np.empty((m, 3, 3)), np.empty((m, 3))
    n_obj, n_root, off_root = np.empty((m, 3)), np.empty((m, 3)), np.empty(m)
    slides = np.zeros(m)
    pending = np.zeros(m, dtype=np.bool_)  # gaps holds the grasp posture's (< 0) alone
    done = np.zeros(N_FRAMES, dtype=np.bool_)
    count, best, start = 0, -np.inf, 0
    while start < m and count < found[0].shape[0]:
        stop = start + 1
        while stop < m and q_rank[stop] == q_rank[start] and h[k_of[stop]] == h[k_of[start]]:
            stop += 1
        for p in range(start, stop):
            frame = cand[p] // DEPTHS
            if done[FRAME_PAIR[frame] if dedupe else frame]:
                continue
            k = k_of[p]
            half = 0.5 * size[PAIR_ALONG[FRAME_PAIR[frame]]]
            _placement(box_rot, centre, size, frame, h[k], world_rot[p], world_pos[p])
            off_root[p] = _plane_in_root(
                rows[k], world_rot[p], world_pos[p], normal, offset, n_obj[p], n_root[p]
            )
            gaps[p] = _lowest(kin, rows[k, Q0 : Q0 + n], n_root[p], q, rot, pos) - off_root[p]
            along = n_obj[p, 1]  # the clearance gained per metre of slide
            if gaps[p] < 0.0 and abs(along) > 1e-9:
                slides[p] = _slide_for(hand, rows[k], half, (SLIDE_TOL - gaps[p]) / along)
                gaps[p] += slides[p] * along
                off_root[p] -= slides[p] * along
                _slid(world_pos[p], world_rot[p], slides[p])
            if gaps[p] < 0.0:  # through the plane already: its pre-grasp cannot change that
                pending[p] = True
                continue
            postures_one(kin, fa, rows[k], h[k], w[k], pregrasp_clearance, force, stiffness,
                         posture_rows[p])  # fmt: skip
            gaps[p] = _pregrasp_clearance(kin, rows[k], posture_rows[p], gaps[p], n_obj[p],
                                          n_root[p], off_root[p], q, rot, pos)  # fmt: skip
            if gaps[p] < 0.0 and abs(along) > 1e-9:  # the pre-grasp crosses: slide on
                more = _slide_for(hand, rows[k], half, slides[p] + (SLIDE_TOL - gaps[p]) / along)
                gaps[p] += (more - slides[p]) * along
                off_root[p] -= (more - slides[p]) * along
                _slid(world_pos[p], world_rot[p], more - slides[p])
                slides[p] = more
            best = max(best, gaps[p])
        # mirrored frames clear the plane equally but for round-off: that must not decide
        tie = np.rint(gaps[start:stop] / CLEARANCE_TIE)
        for p in start + np.argsort(-tie, kind="mergesort"):
            frame = cand[p] // DEPTHS
            key = FRAME_PAIR[frame] if dedupe else frame
            if done[key] or not gaps[p] >= 0.0 or count == found[0].shape[0]:
                continue
            done[key] = True
            _keep(k_of[p], frame, gaps[p], posture_rows[p], world_rot[p], world_pos[p],
                  slides[p], found, count)  # fmt: skip
            count += 1
        start = stop
    if count == 0:  # nothing passed: the refusal names the best whole clearance
        for j in np.flatnonzero(pending):
            k = k_of[j]
            postures_one(kin, fa, rows[k], h[k], w[k], pregrasp_clearance, force, stiffness,
                         posture_rows[j])  # fmt: skip
            best = max(best, _pregrasp_clearance(kin, rows[k], posture_rows[j], gaps[j],
                                                 n_obj[j], n_root[j], off_root[j], q, rot,
                                                 pos))  # fmt: skip
    return count, best


__all__ = [
    "AXES",
    "DEPTHS",
    "FOUND",
    "FRAMES",
    "NONE_CLEAR",
    "NONE_ON_FACES",
    "NONE_VALID",
    "NOT_TRIED",
    "TOO_THIN",
    "box_search",
]
