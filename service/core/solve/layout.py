"""The solver row: one flat float64 row per configuration (steps ii–vii), its fields named.

A flat row keeps the compiled interface small: every kernel writes and reads rows, and a
batch is a 2-D array of them. The compiled code indexes it by the integer offsets below
(numba folds them as constants); Python code reads it through the :class:`RowField`
accessors, so that no offset is spelled out elsewhere. Per-finger fields hold one entry per
finger role, in :data:`~service.core.hand.roles.FINGER_ROLES` order; the hand's joint
angles come last, so a row is ``row_size(n)`` floats for a hand of n actuated joints.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple, TypeVar

from service.core.hand.roles import N_FINGERS

S = TypeVar("S", bound=Sequence[Any])


class RowField(NamedTuple):
    """A run of ``size`` floats from ``start`` (``per_finger``: that many per finger)."""

    start: int
    size: int
    per_finger: int = 0

    @property
    def stop(self) -> int:
        return self.start + self.size

    def of(self, row: S) -> S:
        """The field of one row (a list or a 1-D array)."""
        return row[self.start : self.stop]  # type: ignore[return-value]

    def of_rows(self, rows: Any) -> Any:
        """The field of every row of a 2-D array, (n, size)."""
        return rows[:, self.start : self.stop]

    def finger(self, row: S, f: int) -> S:
        """Finger ``f``'s part of a per-finger field of one row."""
        at = self.start + self.per_finger * f
        return row[at : at + self.per_finger]  # type: ignore[return-value]


def _fields() -> dict[str, RowField]:
    sizes = {  # name: (size, per finger)
        "wrist_position": (3, 0),  # the root link's origin in O
        "wrist_rotation": (9, 0),  # the root link's axes in O, 3x3 row-major
        "wrist_angles": (3, 0),  # Θ_H-4, Θ_H-5, Θ_H-6
        "tip_angles": (2 * N_FINGERS, 2),  # Θ_F-11, Θ_F-12 per finger
        "tip_centres": (3 * N_FINGERS, 3),  # fingertip sphere centres in O
        "contacts": (3 * N_FINGERS, 3),  # contact points in O
        "quality": (4, 0),  # q, q_hand, q_fingertips, q_height
        "allowed_height": (1, 0),
        "status": (1, 0),  # 0 solved, else the first step that failed (STATUS_TEXT)
        "in_limits": (1, 0),  # 1.0 when every joint and fingertip angle is in its range
        "reference": (3, 0),  # the reference point P_T-C used, in O
    }
    fields, at = {}, 0
    for name, (size, per_finger) in sizes.items():
        fields[name] = RowField(at, size, per_finger)
        at += size
    return fields


_F = _fields()
WRIST_POSITION = _F["wrist_position"]
WRIST_ROTATION = _F["wrist_rotation"]
WRIST_ANGLES = _F["wrist_angles"]
TIP_ANGLES = _F["tip_angles"]
TIP_CENTRES = _F["tip_centres"]
CONTACTS = _F["contacts"]
QUALITY = _F["quality"]
ALLOWED_HEIGHT = _F["allowed_height"]
STATUS_FIELD = _F["status"]
IN_LIMITS = _F["in_limits"]
REFERENCE = _F["reference"]

# The offsets the compiled code reads.
WPOS = WRIST_POSITION.start
WROT = WRIST_ROTATION.start
WANG = WRIST_ANGLES.start
TANG = TIP_ANGLES.start
TIPS = TIP_CENTRES.start
CONT = CONTACTS.start
QUAL = QUALITY.start
HALLOW = ALLOWED_HEIGHT.start
STATUS = STATUS_FIELD.start
INLIM = IN_LIMITS.start
REF = REFERENCE.start
QEND = QUALITY.stop
Q0 = REFERENCE.stop  # the joint angles, in the model's actuated-joint order


def row_size(n_joints: int) -> int:
    """Length of a solver row for a hand of ``n_joints`` actuated joints."""
    return Q0 + n_joints


def joints(row: S, n_joints: int) -> S:
    """The joint angles of one row."""
    return row[Q0 : Q0 + n_joints]  # type: ignore[return-value]
