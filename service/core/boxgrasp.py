"""From a perceived box to the hand's ranked grasps of it, in the caller's world frame.

The paper's grasp holds an object between two parallel faces (the width, O's x), the palm
towards a third face (O's +z points out of it, into the hand) and the grasp plane ``depth``
below that face: the part above the plane is the paper's height, the rest of the box goes on
below it. For a box that leaves these choices:

- which box axis lies along the width (3), which of the other two the palm approaches (2), and
  from which side (2), and which of the two width faces the thumb takes (2): 24 object frames;
- the depth: ``DEPTHS`` values from the grid's lowest height to the box's extent along the
  approach less ``min_below`` (so the contacts are on the faces with box below them).

Every (depth, width) is looked up and solved in one vectorised table pass (the surfaces'
rows: a size they miss is skipped rather than climbed, its frame's other depths remain).
Dropped: frames whose fingertips fall beyond the box's edges along its third axis (O's y), and
those whose hand crosses the support plane in the grasp posture or in the pre-grasp posture
anywhere on the approach (checked at both ends of the straight approach, where the distance to
a plane is extreme). Ranking: Q (to 1e-3), then the deeper grasp (more of the box in the hand),
then the larger clearance above the support plane, then the enumeration order; one depth per
frame. Without a support plane only the answered candidates' postures are computed; with one,
the postures and clearances are evaluated in rank order, a chunk at a time and only for
frames (or symmetry classes) still without a grasp, until enough candidates pass. The box's
180° symmetries map the four sign choices of one (width axis, approach axis) onto each other
(the same Q, mirrored hands): ``dedupe`` keeps the best; clearances within
``CLEARANCE_TIE`` tie, so round-off never picks between mirror images.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from service.core import ik
from service.core.answer import GraspAnswer, Pose
from service.core.grasp import Refusal, invalid_reason, row_answer
from service.core.hand_model import Execution
from service.core.kinematics import lowest_above
from service.core.postures import PostureBatch, Postures, many_postures
from service.core.tables import GraspTable, table_configurations

AXES = "xyz"
DEPTHS = 8  # depths tried per (width axis, approach axis)
MIN_BELOW = 0.01  # m of box below the grasp plane (docs/physics.md: contacts off the edges)
Q_TIE = 1e-3  # Q values closer than this rank by the tie-breaks
CLEARANCE_TIE = 1e-9  # m: support clearances closer than this tie (and rank by enumeration)
CHUNK = 16  # candidates whose postures and support are evaluated together, in rank order


@dataclass(frozen=True)
class Box:
    """An oriented box: edge lengths ``size`` (m) along its axes, the columns of ``rot``
    (world from box), centred at ``centre`` (world)."""

    size: np.ndarray  # (3,)
    rot: np.ndarray  # (3, 3)
    centre: np.ndarray  # (3,)


@dataclass(frozen=True)
class Support:
    """A plane the hand must stay above: points p with normal · p ≥ offset (unit normal)."""

    normal: np.ndarray  # (3,)
    offset: float


@dataclass(frozen=True)
class BoxGrasp:
    """One ranked way of taking the box: which box axes the grasp uses and the full answer."""

    rank: int
    width_axis: str  # the box axis along the width, e.g. "y"
    approach_face: str  # the face the palm approaches, e.g. "+z" (its outward normal)
    thumb_face: str  # the width face the thumb presses on, e.g. "-y"
    depth: float  # m from the approached face to the grasp plane (the paper's height)
    width: float
    support_clearance: float | None  # m, the hand's least distance above the support plane
    answer: GraspAnswer


@dataclass(frozen=True)
class BoxRefusal:
    """No candidate holds the box: ``message`` names the best one's shortfall."""

    message: str


def _face(axis: int, sign: int) -> str:
    return f"{'+' if sign > 0 else '-'}{AXES[axis]}"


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
# The six (width axis, approach axis) pairs; the four frames of a pair share their sizes.
PAIRS = tuple((i, j) for i in range(3) for j in range(3) if j != i)
_PAIR_WIDTH = np.array([i for i, _ in PAIRS])
_PAIR_APPROACH = np.array([j for _, j in PAIRS])
_PAIR_ALONG = 3 - _PAIR_WIDTH - _PAIR_APPROACH  # the third axis: O's y
_FRAME_PAIR = np.array([PAIRS.index((f[0], f[1])) for f in FRAMES])
_FRAME_AXES = np.stack([f[4] for f in FRAMES])  # O's axes in the box frame, (24, 3, 3)


def _depth_grid(table: GraspTable, size: np.ndarray, min_below: float) -> tuple[Any, Any]:
    """Per pair, the ``DEPTHS`` depths from the grid's lowest height to the box's extent
    along the approach less ``min_below`` (6, DEPTHS), and which exist: none where that
    range is empty, one where it is a point."""
    h0, h1, _ = table.grid["height"]
    top = np.minimum(size[_PAIR_APPROACH] - min_below, h1)
    span = top - h0
    # np.linspace(h0, top, DEPTHS) per pair, by its own arithmetic (it is slow on arrays)
    stop = np.maximum(top, h0)
    depth = np.arange(DEPTHS)[None, :] * ((stop - h0) / (DEPTHS - 1))[:, None] + h0
    depth[:, -1] = stop
    exists = (span >= 0.0)[:, None] & ((span > 0.0)[:, None] | (np.arange(DEPTHS) == 0))
    return depth, exists


def _clearance(
    model: Any,
    support: Support,
    rows: np.ndarray,
    postures: PostureBatch,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
) -> np.ndarray:
    """The hand's least height above the support plane per candidate: in the grasp posture,
    and in the pre-grasp posture at both ends of the approach (the distance to a plane is
    linear along it, and the approach moves the pre-grasp hand rigidly: its far end is the
    near end's distance plus the plane normal's share of the move)."""
    n = rows.shape[0]
    normal = np.einsum("nji,j->ni", world_rot, support.normal)  # the plane in each O
    offset = support.offset - world_pos @ support.normal
    wrist_rot = rows[:, ik.WROT : ik.WROT + 9].reshape(n, 3, 3)
    wrist_pos = rows[:, ik.WPOS : ik.WPOS + 3]
    # and in each hand's root-link frame, where the compiled check places the geometry
    root_normal = np.einsum("nji,nj->ni", wrist_rot, normal)
    root_offset = offset - np.einsum("ni,ni->n", normal, wrist_pos)
    low = lowest_above(
        model,
        np.concatenate([postures.grasp, postures.pregrasp]),
        np.concatenate([root_normal, root_normal]),
        np.concatenate([root_offset, root_offset]),
    )
    moved = np.einsum("ni,ni->n", normal, postures.pregrasp_wrist_position - wrist_pos)
    return np.minimum(np.minimum(low[:n], low[n:]), low[n:] + moved)


def _placement(box: Box, frames: np.ndarray, depths: np.ndarray) -> tuple[Any, Any]:
    """World from O for candidates of ``frames`` (N,) at ``depths`` (N,): O's origin on the
    box's axis, the depth below the approached face (O's +z in the box)."""
    world_rot = box.rot @ _FRAME_AXES[frames]
    below_face = 0.5 * box.size[_PAIR_APPROACH[_FRAME_PAIR[frames]]] - depths
    return world_rot, box.centre + world_rot[:, :, 2] * below_face[:, None]


def box_grasps(
    table: GraspTable,
    box: Box,
    *,
    support: Support | None = None,
    max_candidates: int = 5,
    dedupe: bool = True,
    execution: Execution | None = None,
    min_below: float = MIN_BELOW,
) -> list[BoxGrasp] | BoxRefusal:
    """The ranked grasps of ``box`` by ``table`` (module docstring), at most
    ``max_candidates``, each a full answer in the box's world frame."""
    model = table.model
    used = model.execution if execution is None else execution
    # One table pass over every (depth, width) of the six pairs: size k = pair · DEPTHS + d.
    depth, exists = _depth_grid(table, box.size, min_below)
    if not exists.any():
        return BoxRefusal(
            f"the box {_mm(box.size)} is too thin: no face leaves {_m(min_below)} below a "
            f"grasp plane at the table's lowest height {_m(table.grid['height'][0])}",
        )
    h = depth.ravel()
    w = np.repeat(box.size[_PAIR_WIDTH], DEPTHS)
    sel = np.flatnonzero(exists.ravel())
    where = table.locate_many(h[sel], w[sel])
    go = where.in_grid & where.feasible & (where.region >= 0)
    rows = np.full((h.size, table.row_size), np.nan)
    valid = np.zeros(h.size, dtype=bool)
    region = np.full(h.size, -1)
    region[sel] = where.region
    if go.any():
        # The surfaces' rows alone: a size they miss (4% off the grid) costs a climb of up to
        # a millisecond, and the other depths of its frame remain.
        configs, _ = table_configurations(table, h[sel[go]], w[sel[go]], refine=False)
        rows[sel[go]] = configs.rows
        valid[sel[go]] = configs.valid
    if not valid.any():
        return BoxRefusal(_shortfall(model, table, box, rows[sel], h[sel], w[sel], where))
    # Fingertips on the faces: the contacts' O y within the box's third edge.
    along = np.repeat(box.size[_PAIR_ALONG], DEPTHS)
    contact_y = rows[:, ik.CONT + 1 : ik.CONT + 12 : 3]
    on_faces = valid & (np.abs(contact_y) <= 0.5 * along[:, None] + 1e-12).all(axis=1)
    if not on_faces.any():
        why = "every graspable way puts a fingertip beyond the box's edge"
        return BoxRefusal(f"the box {_mm(box.size)} cannot be grasped: {why}")
    # Candidates c = frame · DEPTHS + d (the enumeration order), each of size k; in rank order
    # (Q, then depth; the support clearance breaks ties within those, then c).
    size_of = (_FRAME_PAIR[:, None] * DEPTHS + np.arange(DEPTHS)).ravel()
    cand = np.flatnonzero(on_faces[size_of])
    k_of = size_of[cand]
    q_rank = np.rint(rows[k_of, ik.QUAL] / Q_TIE).astype(np.int64)
    order = np.lexsort((cand, -h[k_of], -q_rank))
    cand, k_of, q_rank = cand[order], k_of[order], q_rank[order]
    frame = cand // DEPTHS
    key = _FRAME_PAIR[frame] if dedupe else frame  # one grasp per symmetry class, or per frame
    found: list[tuple[int, float, Postures]] | BoxRefusal
    if support is None:
        # every candidate clears: the first of each key in rank order is its grasp
        _, first = np.unique(key, return_index=True)
        picked = np.sort(first)[:max_candidates]
        clearance = np.full(picked.size, np.inf)
        postures = many_postures(model, rows[k_of[picked]], h[k_of[picked]], w[k_of[picked]], used)
        found = [(p, float(clearance[n]), postures[n]) for n, p in enumerate(picked.tolist())]
    else:
        found = _cleared(model, support, box, rows, h, w, used, k_of, q_rank, frame, key,
                         max_candidates)  # fmt: skip
        if isinstance(found, BoxRefusal):
            return found
    found = found[:max_candidates]
    at = np.array([p for p, _, _ in found])
    world_rot, world_pos = _placement(box, frame[at], h[k_of[at]])
    out = []
    for rank, (p, gap, posture) in enumerate(found, start=1):
        k, f = int(k_of[p]), int(frame[p])
        i, j, sz, sx, _ = FRAMES[f]
        rot, pos = world_rot[rank - 1].ravel().tolist(), world_pos[rank - 1].tolist()
        pose = Pose(tuple(rot), tuple(pos))  # type: ignore[arg-type]
        answer = row_answer(
            model, rows[k].tolist(), float(h[k]), float(w[k]), method="table",
            table_version=table.version, region=int(region[k]), pose=pose, execution=used,
            physics=table.region_physics(int(region[k]), used), postures=posture,
        )  # fmt: skip
        assert not isinstance(answer, Refusal)  # the row is valid
        out.append(
            BoxGrasp(
                rank=rank, width_axis=AXES[i], approach_face=_face(j, sz),
                thumb_face=_face(i, -sx), depth=float(h[k]), width=float(w[k]),
                support_clearance=None if support is None else float(gap), answer=answer,
            )
        )  # fmt: skip
    return out


def _cleared(
    model: Any,
    support: Support,
    box: Box,
    rows: np.ndarray,
    h: np.ndarray,
    w: np.ndarray,
    used: Execution,
    k_of: np.ndarray,
    q_rank: np.ndarray,
    frame: np.ndarray,
    key: np.ndarray,
    max_candidates: int,
) -> list[tuple[int, float, Postures]] | BoxRefusal:
    """The first candidate of each key (in rank order) whose hand stays above ``support``:
    (position in rank order, clearance, postures). Ties of Q and depth rank by clearance.
    The postures and clearances are evaluated a chunk of (Q, depth) groups at a time, only
    for keys still without a grasp, until ``max_candidates`` keys have one."""
    change = (q_rank[1:] != q_rank[:-1]) | (h[k_of[1:]] != h[k_of[:-1]])
    group_start = [*np.flatnonzero(np.r_[True, change]).tolist(), k_of.size]
    clearance = np.full(k_of.size, -np.inf)
    postures: dict[int, tuple[PostureBatch, int]] = {}  # made Postures for the grasps only
    done: set[int] = set()
    found: list[tuple[int, float, Postures]] = []
    keys = key.tolist()
    g = 0
    n_groups = len(group_start) - 1
    while g < n_groups and len(found) < max_candidates:
        stop, batch = g, list[int]()
        while stop < n_groups and len(batch) < CHUNK:
            batch += [p for p in range(group_start[stop], group_start[stop + 1])
                      if keys[p] not in done]  # fmt: skip
            stop += 1
        if batch:
            idx = np.array(batch)
            ks = k_of[idx]
            evaluated = many_postures(model, rows[ks], h[ks], w[ks], used)
            world_rot, world_pos = _placement(box, frame[idx], h[ks])
            clearance[idx] = _clearance(model, support, rows[ks], evaluated, world_rot, world_pos)
            postures.update((p, (evaluated, n)) for n, p in enumerate(batch))
        # mirrored frames clear the plane equally but for round-off: that must not decide
        tie = np.round(clearance / CLEARANCE_TIE)
        for group in range(g, stop):
            members = range(group_start[group], group_start[group + 1])
            for p in sorted(members, key=lambda p: (-tie[p], p)):
                if keys[p] not in done and clearance[p] >= 0.0:
                    done.add(keys[p])
                    evaluated, n = postures[p]
                    found.append((p, float(clearance[p]), evaluated[n]))
        g = stop
    if not found:
        why = (
            "every graspable way takes the hand through the support plane (the best "
            f"clearance is {_m(float(clearance.max()))})"
        )
        return BoxRefusal(f"the box {_mm(box.size)} cannot be grasped: {why}")
    return found


def _m(x: float) -> str:
    return f"{x:.4g} m"


def _mm(size: np.ndarray) -> str:
    return " × ".join(f"{1000 * v:.4g}" for v in size) + " mm"


def _shortfall(
    model: Any,
    table: GraspTable,
    box: Box,
    rows: np.ndarray,
    h: np.ndarray,
    w: np.ndarray,
    where: Any,
) -> str:
    """Why the best-placed candidate fails: the one whose size is in the grid, highest Q."""
    solved = [k for k in range(h.size) if np.isfinite(rows[k, ik.STATUS])]
    if solved:
        k = max(solved, key=lambda k: (rows[k, ik.QUAL], h[k]))
        why = invalid_reason(model, rows[k].tolist(), float(h[k]))
    else:
        k = 0
        why = (
            f"no width of the box is within the table's widths {_m(table.grid['width'][0])} "
            f"to {_m(table.grid['width'][1])}"
            if not where.in_grid.any()
            else "no face and depth lies in the hand's feasible domain"
        )
    return (
        f"the box {_mm(box.size)} cannot be grasped; the best candidate, width {_m(w[k])} "
        f"with the grasp plane {_m(h[k])} deep: {why}"
    )
