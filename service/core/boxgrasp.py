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
frame. The postures and the support are evaluated in that order, a chunk at a time, until
enough candidates pass. The box's 180° symmetries map the four sign choices of one (width
axis, approach axis) onto each other (the same Q, mirrored hands): ``dedupe`` keeps the best.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from service.core import ik
from service.core.answer import GraspAnswer, Pose
from service.core.grasp import Refusal, invalid_reason, row_answer
from service.core.hand_model import Execution
from service.core.kinematics import collision_geometry
from service.core.postures import Postures, many_postures
from service.core.tables import GraspTable, table_configurations

AXES = "xyz"
DEPTHS = 8  # depths tried per (width axis, approach axis)
MIN_BELOW = 0.01  # m of box below the grasp plane (docs/physics.md: contacts off the edges)
Q_TIE = 1e-3  # Q values closer than this rank by the tie-breaks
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


def _q_rank(q: Any) -> int:
    return round(float(q) / Q_TIE)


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


def _depths(table: GraspTable, extent: float, min_below: float) -> np.ndarray:
    h0, h1, _ = table.grid["height"]
    top = min(extent - min_below, h1)
    if top < h0:
        return np.empty(0)
    return np.unique(np.linspace(h0, top, DEPTHS))


def _lowest_above(geometry: Any, normal: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Per joint vector (N), the least signed distance of every collision box and fingertip
    sphere above the plane ``normal · p = offset`` (one plane per vector, in the geometry's
    frame): a box's lowest corner is its centre less Σ |normal · edge| · half edge."""
    box = np.einsum("nj,nbj->nb", normal, geometry.box_centre)
    reach = np.abs(np.einsum("nj,nbje->nbe", normal, geometry.box_rot))
    box = box - (reach * geometry.box_half[None]).sum(axis=2)
    sphere = np.einsum("nj,nsj->ns", normal, geometry.sphere_centre) - geometry.sphere_radius
    return np.minimum(box.min(axis=1), sphere.min(axis=1)) - offset


def _clearance(
    model: Any,
    support: Support,
    rows: np.ndarray,
    postures: Any,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
) -> np.ndarray:
    """The hand's least height above the support plane per candidate: in the grasp posture,
    and in the pre-grasp posture at both ends of the approach (the distance to a plane is
    linear along it)."""
    n = rows.shape[0]
    normal = np.einsum("nji,j->ni", world_rot, support.normal)  # the plane in each O
    offset = support.offset - world_pos @ support.normal
    wrist_rot = rows[:, ik.WROT : ik.WROT + 9].reshape(n, 3, 3)
    wrist_pos = rows[:, ik.WPOS : ik.WPOS + 3]
    low = np.full(n, np.inf)
    for q_joints, at in (
        (postures.grasp, wrist_pos),
        (postures.pregrasp, wrist_pos),
        (postures.pregrasp, postures.pregrasp_wrist_position),
    ):
        geometry = collision_geometry(model, q_joints, wrist_rot, at)
        low = np.minimum(low, _lowest_above(geometry, normal, offset))
    return low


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
    frames = FRAMES
    # One table pass over every (depth, width) of every (width axis, approach axis).
    pairs: dict[tuple[int, int], np.ndarray] = {}
    heights: list[float] = []
    widths: list[float] = []
    for i in range(3):
        for j in range(3):
            if j != i:
                depths = _depths(table, float(box.size[j]), min_below)
                pairs[(i, j)] = np.arange(len(heights), len(heights) + depths.size)
                heights += depths.tolist()
                widths += [float(box.size[i])] * depths.size
    if not heights:
        return BoxRefusal(
            f"the box {_mm(box.size)} is too thin: no face leaves {_m(min_below)} below a "
            f"grasp plane at the table's lowest height {_m(table.grid['height'][0])}",
        )
    h, w = np.asarray(heights), np.asarray(widths)
    where = table.locate_many(h, w)
    go = where.in_grid & where.feasible & (where.region >= 0)
    rows = np.full((h.size, table.row_size), np.nan)
    valid = np.zeros(h.size, dtype=bool)
    if go.any():
        # The surfaces' rows alone: a size they miss (4% off the grid) costs a climb of up to
        # a millisecond, and the other depths of its frame remain.
        configs, _ = table_configurations(table, h[go], w[go], refine=False)
        rows[go] = configs.rows
        valid[go] = configs.valid
    q = np.where(valid, rows[:, ik.QUAL], -1.0)
    # Every valid (frame, depth): the support and the faces decide between depths too (the
    # deepest grasp may take the fingertips through the table).
    chosen: list[tuple[Any, int]] = []
    frame_of: list[int] = []
    for index, f in enumerate(frames):
        for k in pairs[(f[0], f[1])].tolist():
            if valid[k]:
                chosen.append((f, k))
                frame_of.append(index)
    if not chosen:
        return BoxRefusal(_shortfall(model, table, box, rows, h, w, where))
    k_row = np.array([k for _, k in chosen])
    grasp_rows = rows[k_row]
    axes = np.stack([f[4] for f, _ in chosen])  # O in the box frame, (n, 3, 3)
    world_rot = box.rot @ axes  # world from O
    approach = np.array([f[1] for f, _ in chosen])
    # O's origin: on the box's axis, the depth below the approached face (O's +z in the box).
    below_face = 0.5 * box.size[approach] - h[k_row]
    world_pos = box.centre + (world_rot[:, :, 2] * below_face[:, None])
    # Fingertips on the faces: the contacts' O y within the box's third edge.
    along = np.array([box.size[3 - f[0] - f[1]] for f, _ in chosen])
    contact_y = grasp_rows[:, ik.CONT + 1 : ik.CONT + 12 : 3]
    on_faces = (np.abs(contact_y) <= 0.5 * along[:, None] + 1e-12).all(axis=1)
    if not on_faces.any():
        why = "every graspable way puts a fingertip beyond the box's edge"
        return BoxRefusal(f"the box {_mm(box.size)} cannot be grasped: {why}")
    # In rank order (Q, then depth; the support clearance only breaks ties within those), the
    # postures and the support are evaluated a chunk of groups at a time, until enough pass.
    groups: dict[tuple[int, float], list[int]] = {}
    for c in np.flatnonzero(on_faces).tolist():
        groups.setdefault((-_q_rank(q[k_row[c]]), -float(h[k_row[c]])), []).append(c)
    ordered = [groups[key] for key in sorted(groups)]
    clearance = np.full(len(chosen), -np.inf)
    found: dict[int, Postures] = {}
    seen: set[Any] = set()
    ranked: list[int] = []
    start = 0
    while start < len(ordered) and len(ranked) < max_candidates:
        stop = start
        batch: list[int] = []
        while stop < len(ordered) and len(batch) < CHUNK:
            batch += ordered[stop]
            stop += 1
        idx = np.array(batch)
        postures = many_postures(model, grasp_rows[idx], h[k_row[idx]], w[k_row[idx]], used)
        clearance[idx] = (
            np.inf if support is None
            else _clearance(model, support, grasp_rows[idx], postures, world_rot[idx],
                            world_pos[idx])
        )  # fmt: skip
        place = {c: n for n, c in enumerate(batch)}
        for group in ordered[start:stop]:  # one depth per frame, one frame per symmetry class
            for c in sorted(group, key=lambda c: (-clearance[c], c)):
                key = (chosen[c][0][0], chosen[c][0][1]) if dedupe else frame_of[c]
                if clearance[c] >= 0.0 and key not in seen:
                    seen.add(key)
                    ranked.append(c)
                    found[c] = postures[place[c]]
        start = stop
    if not ranked:
        why = (
            "every graspable way takes the hand through the support plane (the best "
            f"clearance is {_m(float(clearance.max()))})"
        )
        return BoxRefusal(f"the box {_mm(box.size)} cannot be grasped: {why}")
    out = []
    for rank, c in enumerate(ranked[:max_candidates], start=1):
        (i, j, sz, sx, _), k = chosen[c]
        pose = Pose(tuple(world_rot[c].ravel().tolist()), tuple(world_pos[c].tolist()))  # type: ignore[arg-type]
        answer = row_answer(
            model, grasp_rows[c].tolist(), float(h[k]), float(w[k]), method="table",
            table_version=table.version, region=int(where.region[k]), pose=pose,
            execution=used, physics=table.region_physics(int(where.region[k]), used),
            postures=found[c],
        )  # fmt: skip
        assert not isinstance(answer, Refusal)  # the row is valid
        out.append(
            BoxGrasp(
                rank=rank, width_axis=AXES[i], approach_face=_face(j, sz),
                thumb_face=_face(i, -sx), depth=float(h[k]), width=float(w[k]),
                support_clearance=None if support is None else float(clearance[c]),
                answer=answer,
            )
        )  # fmt: skip
    return out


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
