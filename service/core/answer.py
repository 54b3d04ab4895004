"""The ``/grasp`` answer, built from one solver row with plain Python floats.

Shared by the HTTP service and ``python -m offline solve`` so both speak one format. Per row
and without numpy or scipy objects it costs a few microseconds (a scipy ``Rotation`` alone is
~30 µs, a tenth of an HTTP request); tests check it against scipy and numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from service.core import ik
from service.core.hand_model import FINGER_ROLES, HandModel
from service.core.solver import STATUS_TEXT, Configurations

Matrix3 = tuple[float, float, float, float, float, float, float, float, float]  # row-major
HEIGHT_TOL = ik.HEIGHT_TOL  # as in Configurations.valid and the compiled table path


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid transform: rotation (row-major 3x3) and translation, metres."""

    rot: Matrix3
    pos: tuple[float, float, float]

    @classmethod
    def from_position_quaternion(cls, position: Sequence[float], quat: Sequence[float]) -> Pose:
        """From a position (3,) and a unit quaternion [x, y, z, w]."""
        x, y, z, w = quat
        rot = (
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        )  # fmt: skip
        return cls(rot, (float(position[0]), float(position[1]), float(position[2])))

    def apply(self, p: Sequence[float]) -> list[float]:
        r = self.rot
        x, y, z = p
        return [
            r[0] * x + r[1] * y + r[2] * z + self.pos[0],
            r[3] * x + r[4] * y + r[5] * z + self.pos[1],
            r[6] * x + r[7] * y + r[8] * z + self.pos[2],
        ]

    def rotate(self, m: Sequence[float]) -> list[float]:
        """``self.rot @ m`` for a row-major 3x3 ``m``."""
        r = self.rot
        return [
            r[3 * i] * m[j] + r[3 * i + 1] * m[3 + j] + r[3 * i + 2] * m[6 + j]
            for i in range(3)
            for j in range(3)
        ]


def quaternion_from_matrix(m: Sequence[float]) -> list[float]:
    """[x, y, z, w] of an orthonormal row-major 3x3 ``m``; scipy's choice of sign.

    The method of ``scipy.spatial.transform.Rotation.from_matrix``: the largest of the
    diagonal and the trace picks the numerically safe formula.
    """
    trace = m[0] + m[4] + m[8]
    decision = (m[0], m[4], m[8], trace)
    choice = max(range(4), key=decision.__getitem__)
    if choice == 3:
        q = [m[7] - m[5], m[2] - m[6], m[3] - m[1], 1 + trace]
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1 - trace + 2 * m[4 * i]
        q[j] = m[3 * j + i] + m[3 * i + j]
        q[k] = m[3 * k + i] + m[3 * i + k]
        q[3] = m[3 * k + j] - m[3 * j + k]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if norm == 0.0:  # an unsolved row carries no rotation: report the identity
        return [0.0, 0.0, 0.0, 1.0]
    return [c / norm for c in q]


def row_valid(row: Sequence[float], height: float) -> bool:
    """``Configurations.valid`` for one row: solved, within limits, the height fits."""
    return (
        int(row[ik.STATUS]) == ik.OK
        and row[ik.INLIM] > 0.5
        and row[ik.HALLOW] >= height - HEIGHT_TOL
    )


def answer_from_row(
    row: Sequence[float],
    height: float,
    width: float,
    *,
    hand: str,
    root_link: str,
    joint_names: list[str],
    method: str,
    table_version: int | None = None,
    region: int | None = None,
    world_from_object: Pose | None = None,
) -> dict[str, Any]:
    """The answer for one solver row (``ik.ROW`` floats); positions in O, or in the world
    frame when ``world_from_object`` is given."""
    rot = row[ik.WROT : ik.WROT + 9]
    pos = list(row[ik.WPOS : ik.WPOS + 3])
    ref = list(row[ik.REF : ik.REF + 3])
    tips = [list(row[ik.TIPS + 3 * f : ik.TIPS + 3 * f + 3]) for f in range(4)]
    contacts = [list(row[ik.CONT + 3 * f : ik.CONT + 3 * f + 3]) for f in range(4)]
    frame = "object"
    if world_from_object is not None:
        rot = world_from_object.rotate(rot)
        pos = world_from_object.apply(pos)
        ref = world_from_object.apply(ref)
        tips = [world_from_object.apply(p) for p in tips]
        contacts = [world_from_object.apply(p) for p in contacts]
        frame = "world"
    ta = row[ik.TANG : ik.TANG + 8]
    status = int(row[ik.STATUS])
    return {
        "hand": hand,
        "table_version": table_version,
        "region": region,
        "method": method,
        "height": height,
        "width": width,
        "wrist": {
            "position": pos,
            "orientation": quaternion_from_matrix(rot),
            "frame": frame,
            "link": root_link,
        },
        "reference_point": ref,
        "joints": {"name": joint_names, "position": list(row[ik.Q0 : ik.Q0 + 16])},
        "virtual_joints": {
            "wrist": {
                "theta_h4": row[ik.WANG],
                "theta_h5": row[ik.WANG + 1],
                "theta_h6": row[ik.WANG + 2],
            },
            "fingertips": {
                role: {"theta_11": ta[2 * f], "theta_12": ta[2 * f + 1]}
                for f, role in enumerate(FINGER_ROLES)
            },
        },
        "contacts": {
            role: {"point": contacts[f], "fingertip_centre": tips[f]}
            for f, role in enumerate(FINGER_ROLES)
        },
        "quality": {
            "q": row[ik.QUAL],
            "hand": row[ik.QUAL + 1],
            "fingertips": row[ik.QUAL + 2],
            "height": row[ik.QUAL + 3],
        },
        "allowed_height": row[ik.HALLOW],
        "within_limits": row[ik.INLIM] > 0.5,
        "valid": row_valid(row, height),
        "status": STATUS_TEXT.get(status, f"status {status}"),
    }


def grasp_answers(
    model: HandModel,
    configs: Configurations,
    *,
    method: str,
    table_version: int | None = None,
    regions: Sequence[int | None] | None = None,
    world_from_object: Pose | None = None,
) -> list[dict[str, Any]]:
    """:func:`answer_from_row` for every configuration of a batch."""
    names = model.actuated_joint_names
    return [
        answer_from_row(
            configs.rows[k].tolist(),
            float(configs.heights[k]),
            float(configs.widths[k]),
            hand=model.name,
            root_link=model.root_link,
            joint_names=names,
            method=method,
            table_version=table_version,
            region=None if regions is None else regions[k],
            world_from_object=world_from_object,
        )
        for k in range(configs.n)
    ]
