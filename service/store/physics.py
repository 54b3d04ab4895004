"""Physics-check rows of a table set: one per grasp the build checked in MuJoCo.

Written with the set's samples and regions while it is ``building`` (a crash leaves them with
the unfinished set, never with a served one); the summary the answers quote lives on the set
itself (``table_sets.physics``), written by ``finish_table_set``. Nothing here commits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from service.store import convert
from service.store.models import PhysicsCheck, TableSet
from service.store.samples import require_building

PHYSICS_KEYS = frozenset(
    {"i", "j", "height", "width", "region", "held", "static_ok", "directions", "penetration",
     "reason"}
)  # fmt: skip


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def insert_physics_checks(
    session: Session,
    version: int,
    checks: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any] | None,
) -> int:
    """Insert the physics checks of a ``building`` set (keys :data:`PHYSICS_KEYS`) and their
    summary (``table_sets.physics``; written before the publish gate, so that a set the gate
    refuses keeps why); the number inserted."""
    require_building(session, version)
    table_set = session.get(TableSet, version)
    assert table_set is not None  # require_building found it
    table_set.physics = convert.to_jsonable(summary)
    rows = []
    for check in checks:
        if set(check) != PHYSICS_KEYS:
            raise ValueError(
                f"physics check keys {sorted(check)} differ from {sorted(PHYSICS_KEYS)}"
            )
        rows.append(
            {
                "table_set_version": version,
                "i": int(check["i"]),
                "j": int(check["j"]),
                "height": float(check["height"]),
                "width": float(check["width"]),
                "region": None if check["region"] is None else int(check["region"]),
                "held": bool(check["held"]),
                "static_ok": bool(check["static_ok"]),
                "directions": convert.to_jsonable(check["directions"]),
                "penetration": _finite_or_none(check["penetration"]),
                "reason": None if check["reason"] is None else str(check["reason"]),
            }
        )
    if rows:
        session.execute(insert(PhysicsCheck), rows)
    return len(rows)


def load_physics_checks(session: Session, version: int) -> list[PhysicsCheck]:
    """The physics checks of ``version``, ordered by (i, j)."""
    query = (
        select(PhysicsCheck)
        .where(PhysicsCheck.table_set_version == version)
        .order_by(PhysicsCheck.i, PhysicsCheck.j)
    )
    return list(session.scalars(query))
