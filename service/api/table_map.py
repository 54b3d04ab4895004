"""``GET /tables/{version}/map``: every sample of a table set on its [height, width] grid.

A finished table set never changes, so its map is serialised once (by its schema,
:class:`TableMap`) and kept, plain and gzipped, for the last few sets asked for: the viewer
asks again on every change of hand, and reading a 1 mm grid takes far longer than a request
should.
"""

from __future__ import annotations

import gzip
import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from sqlalchemy.orm import Session
from starlette.responses import Response

from service.api.view_schemas import TableMap
from service.store import repository
from service.store.models import TableSet

MAP_COLUMNS = ("i", "j", "height", "width", "feasible", "region", "q", "q_table", "table_valid")
CACHED_MAPS = 4
_cache: OrderedDict[tuple[Any, ...], tuple[bytes, bytes]] = OrderedDict()
_lock = threading.Lock()


def _grid(values: list[Any], i: list[int], j: list[int], shape: tuple[int, int], fill: Any) -> Any:
    """``values`` of the samples at (``i``, ``j``) as rows of a (heights, widths) grid; NaN and
    cells without a sample are ``fill``."""
    cells = [[fill] * shape[1] for _ in range(shape[0])]
    for a, b, v in zip(i, j, values, strict=True):
        cells[a][b] = fill if isinstance(v, float) and not math.isfinite(v) else v
    return cells


def table_map(session: Session, table_set: TableSet) -> dict[str, Any]:
    """The map's body: grids ``[i][j]`` of the samples, and the physics checks."""
    version = table_set.version
    columns = repository.load_sample_columns(session, version, MAP_COLUMNS)
    i, j = columns["i"], columns["j"]
    shape = (int(i.max()) + 1, int(j.max()) + 1) if i.size else (0, 0)
    heights = np.zeros(shape[0])
    widths = np.zeros(shape[1])
    heights[i] = columns["height"]
    widths[j] = columns["width"]
    at = (i.tolist(), j.tolist(), shape)
    regions = [None if r < 0 else r for r in columns["region"].tolist()]
    return {
        "version": version,
        "hand": table_set.hand,
        "heights": heights.tolist(),
        "widths": widths.tolist(),
        "feasible": _grid(columns["feasible"].tolist(), *at, False),
        "region": _grid(regions, *at, None),
        "q": _grid(columns["q"].tolist(), *at, None),
        "q_table": _grid(columns["q_table"].tolist(), *at, None),
        "table_valid": _grid(columns["table_valid"].tolist(), *at, False),
        "physics": [
            {
                "i": c.i,
                "j": c.j,
                "height": c.height,
                "width": c.width,
                "held": c.held and c.static_ok,
                "reason": c.reason,
            }
            for c in repository.load_physics_checks(session, version)
        ],
    }


def map_response(session: Session, table_set: TableSet, gzipped: bool) -> Response:
    """The map as a JSON response, from the cache when the set is finished."""
    store = str(session.get_bind().engine.url)  # one process may serve (or test) several stores
    key = (store, table_set.version, table_set.hand_sha256, table_set.finished_at)
    with _lock:
        hit = _cache.get(key) if table_set.finished_at is not None else None
        if hit is not None:
            _cache.move_to_end(key)
    if hit is None:
        plain = TableMap(**table_map(session, table_set)).model_dump_json().encode()
        hit = (plain, gzip.compress(plain, compresslevel=6))
        if table_set.finished_at is not None:
            with _lock:
                _cache[key] = hit
                while len(_cache) > CACHED_MAPS:
                    _cache.popitem(last=False)
    headers = {"Vary": "Accept-Encoding"}
    if gzipped:
        headers["Content-Encoding"] = "gzip"
    return Response(hit[1] if gzipped else hit[0], media_type="application/json", headers=headers)
