"""Narrow, typed queries on the table store; each takes the caller's ``Session``.

Why: the lifecycle rules of the design live here, in one place. A table set is written while
``building``, becomes ``ready`` only once every grid point has its sample
(``finish_table_set``), and is served only after ``activate`` flips the hand's pointer in one
statement. A ready set is never changed again, and the active one cannot be deleted, so a
rollback is another flip. Nothing here commits: the caller owns the transaction
(``with factory.begin() as session:``), so whatever raises midway leaves nothing written.

This module is the one to import: the sample and region rows (``service.store.samples``), the
build jobs (``service.store.jobs``) and the hands with their files (``service.store.hands``) are
re-exported here.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.store import convert
from service.store.errors import (
    HandModelMismatch,
    HandNotFound,
    TableSetActive,
    TableSetImmutable,
    TableSetIncomplete,
    TableSetNotFound,
    TableSetNotReady,
)
from service.store.hands import (
    exported_files,
    hand_model,
    hand_stamps,
    load_stored_hand,
    store_hand,
    stored_hand_names,
    sync_shipped_hands,
)
from service.store.jobs import (
    create_job,
    end_job,
    get_job,
    heartbeat,
    mark_stale_jobs_failed,
    recent_jobs,
    running_job,
    start_job,
    update_job,
)
from service.store.models import ActiveTableSet, Hand, TableSet, TableSetStatus, utcnow
from service.store.physics import insert_physics_checks, load_physics_checks
from service.store.samples import (
    SAMPLE_COLUMNS,
    count_regions,
    count_samples,
    insert_regions,
    insert_samples,
    load_regions,
    load_sample_columns,
    load_samples,
)
from service.store.upsert import upsert

__all__ = [
    "SAMPLE_COLUMNS",
    "activate",
    "active_version",
    "active_versions",
    "check_hand_model",
    "count_regions",
    "count_samples",
    "create_job",
    "create_table_set",
    "delete_table_set",
    "end_job",
    "exported_files",
    "fail_table_set",
    "finish_table_set",
    "get_hand",
    "get_job",
    "get_table_set",
    "hand_model",
    "hand_stamps",
    "heartbeat",
    "insert_physics_checks",
    "insert_regions",
    "insert_samples",
    "list_hands",
    "list_table_sets",
    "load_physics_checks",
    "load_regions",
    "load_sample_columns",
    "load_samples",
    "load_stored_hand",
    "mark_stale_jobs_failed",
    "model_sha256",
    "recent_jobs",
    "running_job",
    "start_job",
    "store_hand",
    "stored_hand_names",
    "sync_shipped_hands",
    "update_job",
    "upsert_hand",
]


# --- hands ---------------------------------------------------------------------------------


def upsert_hand(session: Session, name: str, model_json: str) -> bool:
    """Store the hand model ``model_json`` (a JSON document) under ``name``, replacing a
    different one; False when the row already holds exactly this model (nothing is written).

    The row is the newest model registered for the name; a table set keeps its own copy. Low
    level (the document only, not checked as a model): hands are stored with ``store_hand``.
    """
    json.loads(model_json)  # refuse what is not JSON (ValueError) before it is stored
    current = session.get(Hand, name, populate_existing=True)
    if current is not None and current.model_json == model_json:
        return False
    now = utcnow()
    upsert(
        session,
        Hand,
        {"name": name, "model_json": model_json, "created_at": now, "updated_at": now},
        key=("name",),
        changing=("model_json", "updated_at"),
    )
    return True


def get_hand(session: Session, name: str) -> Hand:
    """The stored hand ``name``; ``HandNotFound`` (listing the stored hands) if none is."""
    hand = session.get(Hand, name, populate_existing=True)
    if hand is None:
        raise HandNotFound(name, stored_hand_names(session))
    return hand


def list_hands(session: Session) -> list[Hand]:
    return list(session.scalars(select(Hand).order_by(Hand.name)))


def model_sha256(model_json: str) -> str:
    """The checksum a table set records of its hand model document."""
    return hashlib.sha256(model_json.encode()).hexdigest()


# --- table sets ----------------------------------------------------------------------------


def _grid(name: str, values: Sequence[float] | npt.ArrayLike) -> list[float]:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1 or array.size == 0 or not np.isfinite(array).all():
        raise ValueError(f"{name} must be a non-empty 1-D array of finite values")
    if np.any(np.diff(array) <= 0):
        raise ValueError(f"{name} must be strictly increasing")
    return array.tolist()  # type: ignore[no-any-return]


def create_table_set(
    session: Session,
    hand: str,
    params: Mapping[str, Any],
    grid_heights: Sequence[float] | npt.ArrayLike,
    grid_widths: Sequence[float] | npt.ArrayLike,
    *,
    job_id: str | None = None,
    hand_model: str | None = None,
) -> int:
    """A new, empty set in status ``building`` for ``hand`` on the grid given; its version.

    ``grid_heights``/``grid_widths`` are the grid's coordinates in metres, ascending; a
    sample's ``i``/``j`` index into them. ``hand_model`` is the model document the set is
    built with (default: the hand row's); the set keeps it, unchanged, for good. Its grasp
    type is ``params["grasp_type"]`` (default the paper's, planar).
    """
    hand_row = get_hand(session, hand)
    kind = str(params.get("grasp_type", DEFAULT_GRASP_TYPE))
    if kind not in GRASP_TYPES:
        raise ValueError(f"unknown grasp type {kind!r}: one of {', '.join(GRASP_TYPES)}")
    model = hand_row.model_json if hand_model is None else hand_model
    json.loads(model)
    table_set = TableSet(
        hand=hand,
        grasp_type=kind,
        hand_sha256=model_sha256(model),
        hand_model=model,
        status=TableSetStatus.BUILDING,
        params=convert.to_jsonable(params),
        grid_heights=_grid("grid_heights", grid_heights),
        grid_widths=_grid("grid_widths", grid_widths),
        n_samples=0,
        n_feasible=0,
        n_regions=0,
        job_id=job_id,
    )
    session.add(table_set)
    session.flush()
    return table_set.version


def get_table_set(session: Session, version: int) -> TableSet:
    table_set = session.get(TableSet, version, populate_existing=True)
    if table_set is None:
        raise TableSetNotFound(version)
    return table_set


def list_table_sets(
    session: Session, hand: str | None = None, grasp_type: str | None = None
) -> list[TableSet]:
    """All sets (of ``hand`` and ``grasp_type``, if given), oldest first, in every status."""
    query = select(TableSet).order_by(TableSet.version)
    if hand is not None:
        query = query.where(TableSet.hand == hand)
    if grasp_type is not None:
        query = query.where(TableSet.grasp_type == grasp_type)
    return list(session.scalars(query.execution_options(populate_existing=True)))


def _building(session: Session, version: int) -> TableSet:
    table_set = get_table_set(session, version)
    if table_set.status != TableSetStatus.BUILDING:
        raise TableSetImmutable(version, table_set.status)
    return table_set


def finish_table_set(
    session: Session,
    version: int,
    stats: Mapping[str, Any] | None,
    timings: Mapping[str, Any] | None,
    domain: Mapping[str, Any] | None,
    partition: Mapping[str, Any] | None,
) -> TableSet:
    """Mark a completely written ``building`` set ``ready``; it is immutable from then on.

    ``n_samples``, ``n_feasible`` and ``n_regions`` are counted from the stored rows; a set
    whose grid has a point without a sample is refused (``TableSetIncomplete``).
    """
    table_set = _building(session, version)
    expected = len(table_set.grid_heights) * len(table_set.grid_widths)
    found = count_samples(session, version)
    if found != expected:
        raise TableSetIncomplete(version, expected, found)
    table_set.n_samples = found
    table_set.n_feasible = count_samples(session, version, feasible=True)
    table_set.n_regions = count_regions(session, version)
    table_set.stats = convert.to_jsonable(stats)
    table_set.timings = convert.to_jsonable(timings)
    table_set.domain = convert.to_jsonable(domain)
    table_set.partition = convert.to_jsonable(partition)
    table_set.status = TableSetStatus.READY
    table_set.finished_at = utcnow()
    session.flush()
    return table_set


def fail_table_set(
    session: Session,
    version: int,
    error: str,
    *,
    status: TableSetStatus = TableSetStatus.FAILED,
) -> bool:
    """End a ``building`` set as ``failed`` (or ``cancelled``) with ``error``; it can never be
    served. False if it had already ended so (the first end stays); ``TableSetImmutable`` for
    a ``ready`` set."""
    if status not in (TableSetStatus.FAILED, TableSetStatus.CANCELLED):
        raise ValueError(f"a set ends failed or cancelled, not {status!r}")
    table_set = get_table_set(session, version)
    if table_set.status == TableSetStatus.READY:
        raise TableSetImmutable(version, table_set.status)
    if table_set.status != TableSetStatus.BUILDING:
        return False
    table_set.status = status
    table_set.error = error
    table_set.finished_at = utcnow()
    session.flush()
    return True


# Keys of a hand model document that do not change what a table set holds: ``execution``
# (the defaults of the postures, computed per answer) may change, or be absent in a model
# stored before it existed, and the set is still the hand's.
RUNTIME_MODEL_KEYS = frozenset({"execution"})


def _fitted_part(model_json: str) -> dict[str, Any]:
    return {k: v for k, v in json.loads(model_json).items() if k not in RUNTIME_MODEL_KEYS}


def check_hand_model(table_set: TableSet, model_json: str) -> None:
    """``HandModelMismatch`` unless ``table_set`` was built with the hand model ``model_json``
    (the same JSON document, whatever its formatting, but for :data:`RUNTIME_MODEL_KEYS`)."""
    if table_set.hand_model is None:
        why = "it was built before table sets kept their hand model, so its model is unknown"
        raise HandModelMismatch(table_set.version, table_set.hand, why)
    if _fitted_part(table_set.hand_model) != _fitted_part(model_json):
        why = (
            f"it was built with another {table_set.hand!r} model (sha256 "
            f"{table_set.hand_sha256[:12]}…, this server's is {model_sha256(model_json)[:12]}…)"
        )
        raise HandModelMismatch(table_set.version, table_set.hand, why)


def activate(
    session: Session, hand: str, version: int, *, hand_model: str | None = None
) -> int | None:
    """Serve the ``ready`` set ``version`` for ``hand`` and the set's grasp type; the version
    of that type served before, if any.

    The flip is one INSERT-or-UPDATE of the hand's pointer in the caller's transaction; the
    previous set and its rows are untouched, so rolling back is activating it again. With
    ``hand_model`` (the model the caller solves with) a set built with another is refused.
    """
    table_set = session.scalars(
        select(TableSet)
        .where(TableSet.version == version)
        .with_for_update(read=True)  # PostgreSQL: nobody deletes the set meanwhile
        .execution_options(populate_existing=True)
    ).one_or_none()
    if table_set is None or table_set.hand != hand:
        raise TableSetNotFound(version, hand)
    if table_set.status != TableSetStatus.READY:
        raise TableSetNotReady(version, table_set.status)
    if hand_model is not None:
        check_hand_model(table_set, hand_model)
    kind = table_set.grasp_type
    previous = active_version(session, hand, kind)
    upsert(
        session,
        ActiveTableSet,
        {
            "hand": hand,
            "grasp_type": kind,
            "table_set_version": version,
            "activated_at": utcnow(),
        },
        key=("hand", "grasp_type"),
        changing=("table_set_version", "activated_at"),
    )
    return previous


def active_version(session: Session, hand: str, grasp_type: str = DEFAULT_GRASP_TYPE) -> int | None:
    """The version served for ``hand`` and ``grasp_type``, or None if none was activated."""
    return session.scalar(
        select(ActiveTableSet.table_set_version).where(
            ActiveTableSet.hand == hand, ActiveTableSet.grasp_type == grasp_type
        )
    )


def active_versions(session: Session, hand: str) -> dict[str, int]:
    """The version served for each grasp type of ``hand`` that has one."""
    rows = session.execute(
        select(ActiveTableSet.grasp_type, ActiveTableSet.table_set_version).where(
            ActiveTableSet.hand == hand
        )
    )
    return {str(kind): int(version) for kind, version in rows}


def delete_table_set(session: Session, version: int) -> None:
    """Delete a set with its samples and regions; the active set is refused."""
    table_set = get_table_set(session, version)
    if active_version(session, table_set.hand, table_set.grasp_type) == version:
        raise TableSetActive(version, table_set.hand)
    session.execute(delete(TableSet).where(TableSet.version == version))
