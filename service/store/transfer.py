"""A ready table set as one file, and back: what ``python -m offline export`` writes, what
``python -m offline import`` and a fresh server's first start read.

Why a file: the hard work is done once, offline (the paper's point), so a new store can take
a published set instead of building it again. The file is a compressed NumPy archive
(``numpy.savez_compressed``, read back with ``allow_pickle=False``): every sample column as an
array, NULLs kept apart from values, floats as the float64 the store holds, so an imported set
serves exactly the answers of the exported one; the set's own fields, its regions and its
MuJoCo checks as one JSON document. Importing writes the set ``building``, then marks it
``ready`` (and activates it) in the same transaction: a failure leaves nothing behind.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import select
from sqlalchemy.orm import Session

from service.store.models import PhysicsCheck, Region, Sample, TableSet, TableSetStatus
from service.store.physics import PHYSICS_KEYS, insert_physics_checks
from service.store.repository import (
    activate,
    create_table_set,
    finish_table_set,
    get_hand,
    get_table_set,
    insert_regions,
    insert_samples,
)

FORMAT = "grasp-table-set/1"
# The set's own fields carried over; the version, times and job are the importing store's.
SET_FIELDS = ("hand", "hand_sha256", "hand_model", "params", "stats", "timings", "domain",
              "partition", "physics")  # fmt: skip
FLOAT_COLUMNS = ("height", "width", "ref_x", "ref_y", "ref_z", "q", "q_hand", "q_fingertips",
                 "q_height", "allowed_height", "q_table")  # fmt: skip
INT_COLUMNS = ("i", "j", "status")
BOOL_COLUMNS = ("feasible",)
NULLABLE_COLUMNS = ("region", "table_valid")  # kept with a mask: NULL is neither -1 nor False
REGION_FIELDS = ("index", "bounds", "coef_x", "coef_y", "coef_z", "max_error", "rms_error",
                 "n_samples")  # fmt: skip


class TableSetFileError(ValueError):
    """A file that is not a table set this code can import, and why."""


@dataclass(frozen=True)
class TableSetFile:
    """A table set read from a file: its fields, sample columns, regions and physics checks."""

    meta: dict[str, Any]
    columns: dict[str, Any]
    regions: list[dict[str, Any]]
    checks: list[dict[str, Any]]

    @property
    def hand(self) -> str:
        return str(self.meta["set"]["hand"])

    @property
    def hand_sha256(self) -> str:
        return str(self.meta["set"]["hand_sha256"])

    @property
    def provenance(self) -> dict[str, Any]:
        """What made the set (``export_table_set``'s ``provenance``), e.g. the build digest."""
        return dict(self.meta.get("provenance") or {})


def _sample_arrays(session: Session, version: int) -> dict[str, npt.NDArray[Any]]:
    names = (*INT_COLUMNS, *FLOAT_COLUMNS, *BOOL_COLUMNS, *NULLABLE_COLUMNS, "joints")
    rows = session.execute(
        select(*(getattr(Sample, n) for n in names))
        .where(Sample.table_set_version == version)
        .order_by(Sample.i, Sample.j)
    ).all()
    values = dict(zip(names, zip(*rows, strict=True), strict=True))
    out: dict[str, npt.NDArray[Any]] = {}
    for name in INT_COLUMNS:
        out[name] = np.asarray(values[name], dtype=np.int64)
    for name in FLOAT_COLUMNS:
        out[name] = np.asarray([np.nan if v is None else v for v in values[name]], np.float64)
    out["feasible"] = np.asarray(values["feasible"], dtype=bool)
    for name in NULLABLE_COLUMNS:
        column = values[name]
        out[f"{name}_null"] = np.asarray([v is None for v in column], dtype=bool)
        out[name] = np.asarray([0 if v is None else v for v in column], dtype=np.int64)
    joints = values["joints"]
    width = next((len(v) for v in joints if v is not None), 0)
    out["joints_null"] = np.asarray([v is None for v in joints], dtype=bool)
    vectors: list[list[float]] = [
        [np.nan] * width if v is None else [np.nan if x is None else x for x in v] for v in joints
    ]
    out["joints"] = np.asarray(vectors, dtype=np.float64).reshape(len(joints), width)
    return out


def _set_document(session: Session, table_set: TableSet) -> dict[str, Any]:
    version = table_set.version
    regions = session.scalars(
        select(Region).where(Region.table_set_version == version).order_by(Region.index)
    )
    checks = session.scalars(
        select(PhysicsCheck)
        .where(PhysicsCheck.table_set_version == version)
        .order_by(PhysicsCheck.i, PhysicsCheck.j)
    )
    return {
        "set": {name: getattr(table_set, name) for name in SET_FIELDS},
        "grid": {"heights": table_set.grid_heights, "widths": table_set.grid_widths},
        "regions": [{name: getattr(r, name) for name in REGION_FIELDS} for r in regions],
        "checks": [{name: getattr(c, name) for name in PHYSICS_KEYS} for c in checks],
    }


def export_table_set(
    session: Session, version: int, path: Path, provenance: Mapping[str, Any] | None = None
) -> int:
    """Write the ``ready`` set ``version`` to ``path``; the file's size in bytes.

    ``provenance`` (JSON) is stored with it, for whoever imports it to check (for example the
    digest of the code that built it: ``service.tablesets``)."""
    table_set = get_table_set(session, version)
    if table_set.status != TableSetStatus.READY:
        raise TableSetFileError(f"table set {version} is {table_set.status}, not ready")
    document = _set_document(session, table_set)
    document["format"] = FORMAT
    document["exported_from"] = version
    document["provenance"] = dict(provenance or {})
    meta = np.frombuffer(json.dumps(document, sort_keys=True).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=meta, **_sample_arrays(session, version))  # type: ignore[arg-type]
    data = buffer.getvalue()
    path.write_bytes(data)
    return len(data)


def read_table_set_file(path: Path) -> TableSetFile:
    """The set in ``path``; ``TableSetFileError`` naming what is wrong with the file."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as exc:
        raise TableSetFileError(f"{path}: not a table-set file ({exc})") from exc
    if "meta" not in arrays:
        raise TableSetFileError(f"{path}: not a table-set file (no meta)")
    meta = json.loads(arrays.pop("meta").tobytes())
    if meta.get("format") != FORMAT:
        raise TableSetFileError(f"{path}: format {meta.get('format')!r}, this code reads {FORMAT}")
    columns: dict[str, Any] = {name: arrays[name] for name in (*INT_COLUMNS, *FLOAT_COLUMNS)}
    columns["feasible"] = arrays["feasible"]
    for name in NULLABLE_COLUMNS:
        values: list[Any] = arrays[name].tolist()
        for k in np.flatnonzero(arrays[f"{name}_null"]):
            values[k] = None
        columns[name] = values
    joints: list[Any] = arrays["joints"].tolist()
    for k in np.flatnonzero(arrays["joints_null"]):
        joints[k] = None
    columns["joints"] = joints
    return TableSetFile(meta, columns, meta.pop("regions"), meta.pop("checks"))


def import_table_set(session: Session, data: TableSetFile, *, make_active: bool = True) -> int:
    """Store ``data`` as a new ``ready`` set of its hand (served, with ``make_active``, if it
    was built with the stored hand's model); its version. Nothing is committed here."""
    fields = data.meta["set"]
    grid = data.meta["grid"]
    params = {**fields["params"], "imported": {"from_version": data.meta["exported_from"],
                                               "provenance": data.provenance}}  # fmt: skip
    version = create_table_set(
        session, fields["hand"], params, grid["heights"], grid["widths"],
        hand_model=fields["hand_model"],
    )  # fmt: skip
    insert_samples(session, version, data.columns)
    insert_regions(session, version, data.regions)
    insert_physics_checks(session, version, data.checks, fields["physics"])
    finish_table_set(
        session, version, fields["stats"], fields["timings"], fields["domain"],
        fields["partition"],
    )  # fmt: skip
    if make_active:  # served only with the stored hand's model (check_hand_model)
        stored_model = get_hand(session, fields["hand"]).model_json
        activate(session, fields["hand"], version, hand_model=stored_model)
    return version
