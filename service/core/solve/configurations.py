"""Steps (ii)–(vii) for a batch of objects and reference points: the Python face of the kernels."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from service.core.hand.arrays import FloatArray, HandArrays
from service.core.hand.canonical import arrays_for, arrays_for_model
from service.core.hand.model import HandModel
from service.core.hand.roles import (
    DEFAULT_GRASP_TYPE,
    GRASP_TYPES,
    N_FINGERS,
    THUMB,
    GraspType,
    finger_name,
)
from service.core.solve import ik, layout
from service.core.solve.quality import QualityParams
from service.core.solve.steps import solve_many


@lru_cache(maxsize=64)
def status_texts(kind: GraspType) -> dict[int, str]:
    """What each solver status says for grasp type ``kind`` (its fingers by name)."""
    return {
        ik.OK: "solved",
        ik.OPPOSED_UNREACHABLE: f"the {finger_name(kind.opposed)} cannot reach its contact "
        "from this reference point",
        ik.NO_WRIST_ORIENTATION: f"no wrist orientation brings the {finger_name(kind.opposed)} "
        "onto its contact",
        ik.THUMB_UNREACHABLE: f"the {finger_name(THUMB)} cannot reach its contact",
        **{
            status: f"the {finger_name(f)} cannot reach the fingers' face"
            for f, status in zip(kind.on_face, ik.ON_FACE_UNREACHABLE, strict=False)
        },
        ik.BAD_INPUT: "height and width must be finite and positive",
        ik.PRUNED: "not searched: lower heights of this width were already infeasible",
        ik.NO_REGION: "no fitted region of the table holds this size",
    }


STATUS_TEXT = status_texts(GRASP_TYPES[DEFAULT_GRASP_TYPE])  # the paper's grasp


@dataclass(frozen=True)
class Configurations:
    """Solved hand configurations, leading axis n (one per object).

    Frames: object frame O (docs/geometry.md). Lengths in metres, angles in radians. Finger order in
    the (n, 4, ...) arrays is thumb, index, middle, ring.
    """

    heights: FloatArray  # (n,)
    widths: FloatArray  # (n,)
    rows: FloatArray  # (n, Q0 + joints) the kernels' packed output

    @property
    def n(self) -> int:
        return int(self.rows.shape[0])

    @property
    def joints(self) -> FloatArray:  # (n, joints), URDF joint order
        return self.rows[:, layout.Q0 :]

    @property
    def wrist_position(self) -> FloatArray:  # (n, 3) root link origin in O
        return layout.WRIST_POSITION.of_rows(self.rows)

    @property
    def wrist_rotation(self) -> FloatArray:  # (n, 3, 3) root link axes in O
        return layout.WRIST_ROTATION.of_rows(self.rows).reshape(-1, 3, 3)

    @property
    def wrist_angles(self) -> FloatArray:  # (n, 3) Θ_H-4, Θ_H-5, Θ_H-6
        return layout.WRIST_ANGLES.of_rows(self.rows)

    @property
    def tip_angles(self) -> FloatArray:  # (n, fingers, 2) Θ_F-11, Θ_F-12
        return layout.TIP_ANGLES.of_rows(self.rows).reshape(-1, N_FINGERS, 2)

    @property
    def tip_centres(self) -> FloatArray:  # (n, fingers, 3) fingertip sphere centres in O
        return layout.TIP_CENTRES.of_rows(self.rows).reshape(-1, N_FINGERS, 3)

    @property
    def contacts(self) -> FloatArray:  # (n, fingers, 3) contact points in O
        return layout.CONTACTS.of_rows(self.rows).reshape(-1, N_FINGERS, 3)

    @property
    def quality(self) -> FloatArray:  # (n, 4) q, q_hand, q_fingertips, q_height
        return layout.QUALITY.of_rows(self.rows)

    @property
    def q(self) -> FloatArray:  # (n,)
        return self.rows[:, layout.QUAL]

    @property
    def allowed_height(self) -> FloatArray:  # (n,)
        return self.rows[:, layout.HALLOW]

    @property
    def status(self) -> np.ndarray:  # (n,) int, see STATUS_TEXT
        return self.rows[:, layout.STATUS].astype(np.int64)

    @property
    def within_limits(self) -> np.ndarray:  # (n,) bool: joints and fingertip angles in range
        return self.rows[:, layout.INLIM] > 0.5

    @property
    def reference_points(self) -> FloatArray:  # (n, 3) P_T-C in O
        return layout.REFERENCE.of_rows(self.rows)

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: solved, every angle within its range, and the desired height fits."""
        r = self.rows
        valid = ik.is_valid(
            r[:, layout.STATUS], r[:, layout.INLIM], r[:, layout.HALLOW], self.heights
        )
        return np.asarray(valid, dtype=bool)


def as_hand_arrays(
    hand: HandModel | HandArrays | str, kind: str = DEFAULT_GRASP_TYPE
) -> HandArrays:
    """The kernels' arrays of a hand (a model, a shipped hand's name, or the arrays
    themselves, which carry their grasp type) for grasp type ``kind``."""
    if isinstance(hand, HandArrays):
        return hand
    if isinstance(hand, str):
        return arrays_for(hand, kind)
    return arrays_for_model(hand, kind)


def check_sizes(heights: object, widths: object) -> tuple[FloatArray, FloatArray]:
    """Broadcast heights and widths to two float arrays of shape (n,)."""
    h, w = np.broadcast_arrays(np.asarray(heights, dtype=float), np.asarray(widths, dtype=float))
    return np.ascontiguousarray(h.ravel()), np.ascontiguousarray(w.ravel())


def solve_configurations(
    hand: HandModel | HandArrays | str,
    heights: object,
    widths: object,
    reference_points: object,
    params: QualityParams | None = None,
    kind: str = DEFAULT_GRASP_TYPE,
) -> Configurations:
    """Steps (ii)–(vii) of grasp type ``kind`` for each object (height, width) with its
    P_T-C (n, 3) in O."""
    arrays = as_hand_arrays(hand, kind)
    h, w = check_sizes(heights, widths)
    tc = np.ascontiguousarray(np.asarray(reference_points, dtype=float).reshape(-1, 3))
    if tc.shape[0] != h.shape[0]:
        raise ValueError(f"reference_points must have shape ({h.shape[0]}, 3), got {tc.shape}")
    out = np.empty((h.shape[0], layout.row_size(arrays.limits.shape[0])))
    solve_many(h, w, tc, arrays, (params or QualityParams()).as_array(), out)
    return Configurations(h, w, out)
