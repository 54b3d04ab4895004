"""Sample and region rows of a table set: bulk insert from arrays, counting, paged and
columnar reads.

Why separate from the table-set lifecycle: these functions move the bulk of the data (40,000
samples per build) and are written for that, one executemany from whole-array conversions in
and plain column selects out, while the lifecycle rules stay readable in ``repository``. Rows
can be added only while their set is ``building``. Nothing here commits.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from sqlalchemy import Table, func, insert, select
from sqlalchemy.orm import Session

from service.store import convert
from service.store.errors import TableSetImmutable, TableSetNotFound
from service.store.models import Region, Sample, TableSet, TableSetStatus

# How each sample column is converted, and whether it may hold NULL. The others (``region``,
# ``ref_*``, ``allowed_height``, ``joints``, ``q_table``, ``table_valid``) may be omitted.
_Converter = Callable[[str, Any, int, bool], list[Any]]
_SAMPLE_SCALARS: dict[str, tuple[_Converter, bool]] = {
    "i": (convert.int_column, False),
    "j": (convert.int_column, False),
    "height": (convert.float_column, False),
    "width": (convert.float_column, False),
    "feasible": (convert.bool_column, False),
    "status": (convert.int_column, False),
    "region": (convert.int_column, True),
    "ref_x": (convert.float_column, True),
    "ref_y": (convert.float_column, True),
    "ref_z": (convert.float_column, True),
    "q": (convert.float_column, False),
    "q_hand": (convert.float_column, False),
    "q_fingertips": (convert.float_column, False),
    "q_height": (convert.float_column, False),
    "allowed_height": (convert.float_column, True),
    "q_table": (convert.float_column, True),
    "table_valid": (convert.bool_column, True),
}
SAMPLE_COLUMNS: tuple[str, ...] = (*_SAMPLE_SCALARS, "joints")
_REGION_KEYS = frozenset(
    ("index", "bounds", "coef_x", "coef_y", "coef_z", "max_error", "rms_error", "n_samples")
)
_N_COEFFICIENTS = 6  # the paper's second-order surface: h², w², h·w, h, w, 1


def require_building(session: Session, version: int) -> None:
    """Raise unless ``version`` exists and is ``building``."""
    status = session.scalar(select(TableSet.status).where(TableSet.version == version))
    if status is None:
        raise TableSetNotFound(version)
    if status != TableSetStatus.BUILDING:
        raise TableSetImmutable(version, status)


def insert_samples(session: Session, version: int, columns: Mapping[str, Any]) -> int:
    """Insert samples into a ``building`` set from equal-length columns; the number inserted.

    ``columns`` maps names of ``SAMPLE_COLUMNS`` to numpy arrays or sequences; ``joints`` is
    ``(n, joints)``. Required: i, j, height, width, feasible, status, q, q_hand, q_fingertips,
    q_height; omitted optional columns are NULL, as are NaN/inf and None values in them.
    One executemany (40,000 rows on SQLite: ``bench/bench_store.py``, docs/performance.md).
    """
    unknown = set(columns) - set(SAMPLE_COLUMNS)
    if unknown:
        raise ValueError(f"unknown sample columns {sorted(unknown)}")
    require_building(session, version)
    n = convert.column_length(columns)
    if n == 0:
        return 0
    values: dict[str, list[Any]] = {"table_set_version": [version] * n}
    for name, (to_list, nullable) in _SAMPLE_SCALARS.items():
        if name in columns:
            values[name] = to_list(name, columns[name], n, nullable)
        elif not nullable:
            raise ValueError(f"sample column {name!r} is required")
    if "joints" in columns:
        values["joints"] = convert.vector_column("joints", columns["joints"], n)
    keys = list(values)
    rows = [dict(zip(keys, row, strict=True)) for row in zip(*values.values(), strict=True)]
    # Core executemany on the table: the ORM's per-row bookkeeping would double the time.
    session.execute(insert(cast(Table, Sample.__table__)), rows)
    return n


def insert_regions(session: Session, version: int, regions: Sequence[Mapping[str, Any]]) -> int:
    """Insert the regions of a ``building`` set; the number inserted.

    Each region has exactly the keys ``index``, ``bounds`` (opaque JSON), ``coef_x``,
    ``coef_y``, ``coef_z`` (6 coefficients each, the paper's order h², w², h·w, h, w, 1),
    ``max_error``, ``rms_error`` (``{"x", "y", "z"}`` in metres) and ``n_samples``.
    """
    require_building(session, version)
    rows = []
    for region in regions:
        if set(region) != _REGION_KEYS:
            raise ValueError(f"region keys {sorted(region)} differ from {sorted(_REGION_KEYS)}")
        row = {key: convert.to_jsonable(value) for key, value in region.items()}
        for key in ("coef_x", "coef_y", "coef_z"):
            coefficients = np.asarray(region[key], dtype=np.float64)
            if coefficients.shape != (_N_COEFFICIENTS,) or not np.isfinite(coefficients).all():
                raise ValueError(f"region {region['index']}: {key} must be 6 finite numbers")
            row[key] = coefficients.tolist()
        row["index"], row["n_samples"] = int(region["index"]), int(region["n_samples"])
        rows.append({"table_set_version": version, **row})
    if rows:
        session.execute(insert(Region), rows)
    return len(rows)


def count_samples(session: Session, version: int, *, feasible: bool | None = None) -> int:
    """The number of samples of ``version`` (only feasible or infeasible ones, if given)."""
    query = select(func.count()).select_from(Sample).where(Sample.table_set_version == version)
    if feasible is not None:
        query = query.where(Sample.feasible.is_(feasible))
    return session.scalar(query) or 0


def count_regions(session: Session, version: int) -> int:
    """The number of regions of ``version``."""
    query = select(func.count()).select_from(Region).where(Region.table_set_version == version)
    return session.scalar(query) or 0


def load_samples(
    session: Session, version: int, offset: int = 0, limit: int = 1000
) -> list[Sample]:
    """One page of the samples of ``version``, ordered by (i, j): height index, width index.

    An unknown version gives an empty page; check it with ``get_table_set`` first.
    """
    if offset < 0 or limit < 1:
        raise ValueError(f"need offset >= 0 and limit >= 1, got offset={offset}, limit={limit}")
    query = (
        select(Sample)
        .where(Sample.table_set_version == version)
        .order_by(Sample.i, Sample.j)
        .offset(offset)
        .limit(limit)
    )
    return list(session.scalars(query))


def load_sample_columns(
    session: Session, version: int, names: Sequence[str] | None = None
) -> dict[str, npt.NDArray[Any]]:
    """All samples of ``version`` as arrays, ordered by (i, j); for reports and validation.

    Floats are float64 with NaN for NULL; ``joints`` is ``(n, m)``; ``region`` is int64 with
    -1 for NULL; ``table_valid`` is bool with NULL as False.
    """
    names = list(SAMPLE_COLUMNS if names is None else names)
    unknown = set(names) - set(SAMPLE_COLUMNS)
    if unknown:
        raise ValueError(f"unknown sample columns {sorted(unknown)}")
    query = (
        select(*(getattr(Sample, name) for name in names))
        .where(Sample.table_set_version == version)
        .order_by(Sample.i, Sample.j)
    )
    rows = session.execute(query).all()
    columns: list[Sequence[Any]] = list(zip(*rows, strict=True)) if rows else [()] * len(names)
    return {name: _array(name, values) for name, values in zip(names, columns, strict=True)}


def _array(name: str, values: Sequence[Any]) -> npt.NDArray[Any]:
    if name == "joints":
        width = next((len(v) for v in values if v is not None), 0)
        rows = [
            [np.nan] * width if v is None else [np.nan if x is None else x for x in v]
            for v in values
        ]
        return np.asarray(rows, dtype=np.float64).reshape(len(values), width)
    if name == "region":
        return np.asarray([-1 if v is None else v for v in values], dtype=np.int64)
    if name in ("i", "j", "status"):
        return np.asarray(values, dtype=np.int64)
    if name in ("feasible", "table_valid"):
        return np.asarray([bool(v) for v in values], dtype=bool)
    return np.asarray([np.nan if v is None else v for v in values], dtype=np.float64)


def load_regions(session: Session, version: int) -> list[Region]:
    """The regions of ``version``, ordered by index."""
    query = select(Region).where(Region.table_set_version == version).order_by(Region.index)
    return list(session.scalars(query))
