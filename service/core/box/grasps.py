"""From a perceived box to the hand's ranked grasps of it, in the caller's world frame.

The paper's grasp holds an object between two parallel faces (the width, O's x), the palm
towards a third face (O's +z points out of it, into the hand) and the grasp plane ``depth``
below that face: the part above the plane is the paper's height, the rest of the box goes on
below it. For a box that leaves these choices:

- which box axis lies along the width (3), which of the other two the palm approaches (2), and
  from which side (2), and which of the two width faces the thumb takes (2): 24 object frames;
- the depth: ``DEPTHS`` values from the grid's lowest height to the box's extent along the
  approach less ``min_below`` (so the contacts are on the faces with box below them), the
  inner one nearest the box's middle moved onto it (a side pinch through the centre).

Every (depth, width) is looked up and solved in one compiled pass over the table
(:mod:`service.core.box.search`, the whole search in one call; the surfaces' rows: a size
they miss is skipped rather than climbed, its frame's other depths remain).
Dropped: frames whose fingertips (the grasp type's) fall beyond the box's edges along its third
axis (O's y), and those whose hand crosses the support plane in the grasp posture or in the
pre-grasp posture anywhere on the approach (checked at both ends of the straight approach,
where the distance to a plane is extreme), centred on the face or slid along O's y away from
the plane as far as the contacts stay on the face (a fingertip radius from its edges where they
can). Ranking, a robustness order: with a support plane, first whether a two-contact grasp's
line passes within ``search.BALANCE_LEVER`` of the box's centre square to the plane's normal
(else the weight turns the box about the line, which the pads resist by torsional friction
only; a grasp of more contacts counts as balanced); then whether every contact keeps a
fingertip radius from its face's edges (the grasp plane that far below the approached face and
above the box's far edge, the contacts that far inside along O's y: a contact at an edge rolls
off it), then Q (to 1e-3), then the deeper grasp (more of the box in the hand), then the larger
clearance above the support plane, then the enumeration order; one depth per frame. Without a
support plane only the answered candidates' postures are computed; with one, the clearances are
evaluated in rank order, one group of equal (rank, depth) at a time and only for frames (or
symmetry classes) still without a grasp, until enough candidates pass; a candidate's grasp
posture first, its pre-grasp (and postures) only where that clears the plane. The box's 180°
symmetries map the four sign choices of one (width axis, approach axis) onto each other (the
same Q, mirrored hands): ``dedupe`` keeps the best; clearances are compared on a grid of
``box.search.CLEARANCE_TIE``, so that round-off does not pick between mirror images.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from service.core.answer import GraspAnswer, Pose, Refusal, invalid_reason, row_answer
from service.core.box.search import (
    AXES,
    FOUND,
    FRAMES,
    NONE_CLEAR,
    NONE_ON_FACES,
    NONE_VALID,
    NOT_TRIED,
    TOO_THIN,
    box_search,
)
from service.core.hand.model import Execution
from service.core.postures.compute import Postures, execution_values
from service.core.solve import layout
from service.core.table.grasp_table import GraspTable
from service.core.table.lookup import OUTSIDE_GRID

MIN_BELOW = 0.01  # m of box below the grasp plane (docs/physics.md: contacts off the edges)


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
    slide: float  # m along the fingers' line (O's y) from the face's middle
    answer: GraspAnswer


@dataclass(frozen=True)
class BoxRefusal:
    """No candidate holds the box: ``message`` names the best one's shortfall."""

    message: str


def _face(axis: int, sign: int) -> str:
    return f"{'+' if sign > 0 else '-'}{AXES[axis]}"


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
    if max_candidates < 1:
        raise ValueError(f"max_candidates must be at least 1, got {max_candidates}")
    model = table.model
    used = model.execution if execution is None else execution
    clearance, force, stiffness = execution_values(used)
    h0, h1, _ = table.grid["height"]
    plane = (np.zeros(3), 0.0) if support is None else (support.normal, support.offset)
    found = box_search(
        table.packed, np.ascontiguousarray(box.size, dtype=float),
        np.ascontiguousarray(box.rot, dtype=float),
        np.ascontiguousarray(box.centre, dtype=float), float(h0), float(h1),
        float(min_below), support is not None,
        np.ascontiguousarray(plane[0], dtype=float), float(plane[1]),
        min(int(max_candidates), len(FRAMES)),  # never more grasps than frames
        bool(dedupe), clearance, force, stiffness,
    )  # fmt: skip
    status, h, w, codes, rows, ks, frames, gaps, posture_rows, world_rot, world_pos = found[:11]
    best, slides = found[11:]
    if status != FOUND:
        return BoxRefusal(_why_none(status, table, box, h, w, codes, rows, min_below, best))
    n = len(model.actuated_joint_names)
    out = []
    for rank, (k, f, gap, posture, rot, pos, slide) in enumerate(
        zip(ks.tolist(), frames.tolist(), gaps.tolist(), posture_rows.tolist(),
            world_rot.reshape(-1, 9).tolist(), world_pos.tolist(), slides.tolist(),
            strict=True),
        start=1,
    ):  # fmt: skip
        i, j, sz, sx, _ = FRAMES[f]
        row = rows[k].tolist()
        region = int(codes[k])
        answer = row_answer(
            model, row, float(h[k]), float(w[k]), method="table", table_version=table.version,
            region=region, pose=Pose(tuple(rot), tuple(pos)),  # type: ignore[arg-type]
            execution=used, physics=table.region_physics(region, used),
            postures=Postures.from_rows(posture, layout.joints(row, n)), kind=table.grasp_type,
        )  # fmt: skip
        assert not isinstance(answer, Refusal)  # the row is valid
        out.append(
            BoxGrasp(
                rank=rank, width_axis=AXES[i], approach_face=_face(j, sz),
                thumb_face=_face(i, -sx), depth=float(h[k]), width=float(w[k]),
                support_clearance=None if support is None else gap, slide=float(slide),
                answer=answer,
            )
        )  # fmt: skip
    return out


def _why_none(
    status: int,
    table: GraspTable,
    box: Box,
    h: np.ndarray,
    w: np.ndarray,
    codes: np.ndarray,
    rows: np.ndarray,
    min_below: float,
    best: float,
) -> str:
    if status == TOO_THIN:
        return (
            f"the box {_mm(box.size)} is too thin: no face leaves {_m(min_below)} below a "
            f"grasp plane at the table's lowest height {_m(table.grid['height'][0])}"
        )
    if status == NONE_VALID:
        sel = np.flatnonzero(codes != NOT_TRIED)
        return _shortfall(table, box, rows[sel], h[sel], w[sel], codes[sel])
    if status == NONE_ON_FACES:
        why = "every graspable way puts a fingertip beyond the box's edge"
    else:
        assert status == NONE_CLEAR
        why = (
            "every graspable way takes the hand through the support plane (the best "
            f"clearance is {_m(best)})"
        )
    return f"the box {_mm(box.size)} cannot be grasped: {why}"


def _m(x: float) -> str:
    return f"{x:.4g} m"


def _mm(size: np.ndarray) -> str:
    return " × ".join(f"{1000 * v:.4g}" for v in size) + " mm"


def _shortfall(
    table: GraspTable, box: Box, rows: np.ndarray, h: np.ndarray, w: np.ndarray, codes: Any
) -> str:
    """Why the best-placed candidate fails: the one whose size is in the grid, highest Q."""
    solved = [k for k in range(h.size) if np.isfinite(rows[k, layout.STATUS])]
    if solved:
        k = max(solved, key=lambda k: (rows[k, layout.QUAL], h[k]))
        why = invalid_reason(table.model, rows[k].tolist(), float(h[k]), table.grasp_type)
    else:
        k = 0
        why = (
            f"no width of the box is within the table's widths {_m(table.grid['width'][0])} "
            f"to {_m(table.grid['width'][1])}"
            if (codes == OUTSIDE_GRID).all()
            else "no face and depth lies in the hand's feasible domain"
        )
    return (
        f"the box {_mm(box.size)} cannot be grasped; the best candidate, width {_m(w[k])} "
        f"with the grasp plane {_m(h[k])} deep: {why}"
    )
