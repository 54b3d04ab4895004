"""Conversion between the builder's arrays and storable values.

Why: the builder hands the store numpy arrays and numpy scalars, which neither the sqlite3
driver (``np.int64``) nor JSON (``np.float32``, ``NaN``) accepts. Converting once, here, with
whole-array operations keeps a 40,000-row insert fast and keeps stored JSON strict (PostgreSQL
refuses ``NaN``). Rule everywhere: a non-finite float is stored as NULL (JSON ``null``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from datetime import datetime
from typing import Any

import numpy as np
import numpy.typing as npt


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON data: numpy to Python, tuples to lists, NaN/inf to None."""
    if value is None or isinstance(value, str | bool | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(key): to_jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(item) for item in value]
    if isinstance(value, datetime):
        return value.isoformat()
    tolist = getattr(value, "tolist", None)  # numpy arrays and numpy scalars
    if callable(tolist):
        return to_jsonable(tolist())
    raise TypeError(f"cannot store a {type(value).__name__} as JSON")


def _nulls(values: list[Any], missing: npt.NDArray[np.bool_]) -> list[Any]:
    if missing.any():
        for k in np.flatnonzero(missing).tolist():
            values[k] = None
    return values


def _refuse_nulls(name: str, missing: npt.NDArray[np.bool_], nullable: bool) -> None:
    if not nullable and missing.any():
        first = int(np.flatnonzero(missing)[0])
        raise ValueError(f"column {name!r} has a missing or non-finite value at row {first}")


def _float_array(column: Any) -> npt.NDArray[np.float64]:
    try:
        return np.asarray(column, dtype=np.float64)
    except TypeError:  # None among the values
        return np.asarray([np.nan if v is None else v for v in column], dtype=np.float64)


def _check_shape(name: str, array: npt.NDArray[Any], n: int) -> None:
    if array.shape != (n,):
        raise ValueError(f"column {name!r} has shape {array.shape}, expected ({n},)")


def float_column(name: str, column: Any, n: int, nullable: bool) -> list[float | None]:
    """A 1-D column of ``n`` floats; NaN, inf and None become None where ``nullable``."""
    array = _float_array(column)
    _check_shape(name, array, n)
    missing = ~np.isfinite(array)
    _refuse_nulls(name, missing, nullable)
    return _nulls(array.tolist(), missing)


def int_column(name: str, column: Any, n: int, nullable: bool) -> list[int | None]:
    """A 1-D column of ``n`` integers; None or NaN become None where ``nullable``."""
    array: npt.NDArray[Any] = np.asarray(column)
    if array.dtype.kind in "iub":
        _check_shape(name, array, n)
        return array.astype(np.int64).tolist()  # type: ignore[no-any-return]
    floats = _float_array(column)
    _check_shape(name, floats, n)
    missing = np.isnan(floats)
    _refuse_nulls(name, missing, nullable)
    filled = np.where(missing, 0.0, floats)
    if not (np.isfinite(filled).all() and np.array_equal(filled, np.round(filled))):
        raise ValueError(f"column {name!r} has non-integer values")
    return _nulls(filled.astype(np.int64).tolist(), missing)


def bool_column(name: str, column: Any, n: int, nullable: bool) -> list[bool | None]:
    """A 1-D column of ``n`` booleans; None becomes None where ``nullable``."""
    array: npt.NDArray[Any] = np.asarray(column)
    if array.dtype != object:
        _check_shape(name, array, n)
        return array.astype(bool).tolist()  # type: ignore[no-any-return]
    values = array.tolist()
    missing = np.array([v is None for v in values], dtype=bool)
    _check_shape(name, missing, n)
    _refuse_nulls(name, missing, nullable)
    return [None if v is None else bool(v) for v in values]


def vector_column(name: str, column: Any, n: int) -> list[list[float | None] | None]:
    """An ``(n, m)`` column of float vectors (e.g. joint angles), one JSON list per row.

    A row given as None is None; a non-finite element is None inside its list.
    """
    absent = [row is None for row in column]
    if any(absent):
        width = next(len(row) for row in column if row is not None)
        column = [[math.nan] * width if row is None else row for row in column]
    array = np.asarray(column, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] != n:
        raise ValueError(f"column {name!r} has shape {array.shape}, expected ({n}, m)")
    values: list[Any] = array.tolist()
    bad = ~np.isfinite(array)
    for k in np.flatnonzero(bad.any(axis=1)).tolist():
        values[k] = (
            None
            if absent[k]
            else [None if b else v for v, b in zip(values[k], bad[k], strict=True)]
        )
    return values


def column_length(columns: Mapping[str, Any]) -> int:
    """The common length of all columns; ValueError if they differ."""
    lengths = {name: len(column) for name, column in columns.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"columns differ in length: {lengths}")
    return next(iter(lengths.values()), 0)
