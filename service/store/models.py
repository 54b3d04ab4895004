"""ORM models of the table store: hands, table sets with their samples and regions, build jobs.

Why this shape: a build writes one immutable, numbered table set (``table_sets`` row plus its
``samples`` and ``regions``); what is served is decided only by ``active_table_sets``, one row per
hand, so publishing and rollback are a single-row flip and a failed build cannot touch what is
served. The schema itself is created and changed only by the Alembic migrations in
``migrations/``; these models are what the code reads and writes, and a test checks that the
migrated schema and this metadata agree.

Storage conventions:

- Timestamps are timezone-aware UTC (``UTCDateTime``): SQLite keeps no offset, so values are
  normalised to UTC on the way in and tagged UTC on the way out.
- Lengths in metres, angles in radians; floats are 64-bit (``Double``).
- The grid of a table set is stored as the explicit lists ``grid_heights`` and ``grid_widths``
  (metres, ascending); a sample's ``i``/``j`` index into them. Lists rather than
  min/max/step so that non-uniform grids need no schema change.
- ``params``, ``stats``, ``timings``, ``domain``, ``partition``, ``physics``, a region's
  ``bounds`` and a physics check's ``directions`` are JSON that the store does not interpret;
  they belong to the builder and the service.
"""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    CheckConstraint,
    DateTime,
    Dialect,
    Double,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    false,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from service.core.hand.roles import DEFAULT_GRASP_TYPE

# Stable constraint names, so that migrations (and SQLite batch rebuilds) can address them.
NAMING_CONVENTION: dict[str, str] = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

HAND_NAME_LENGTH = 64
JOB_ID_LENGTH = 32  # uuid4().hex
STATE_LENGTH = 16
GRASP_TYPE_LENGTH = 16


def utcnow() -> datetime:
    """The current time, timezone-aware UTC."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A timezone-aware UTC timestamp on every backend.

    Naive datetimes are refused on the way in (their zone is unknown); values read back from
    backends without zone support (SQLite) are tagged UTC.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: timestamps must be timezone-aware")
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value.astimezone(UTC)


class TableSetStatus(StrEnum):
    BUILDING = "building"
    READY = "ready"
    FAILED = "failed"
    CANCELLED = "cancelled"


class JobState(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


ACTIVE_JOB_STATES: tuple[str, ...] = (JobState.QUEUED, JobState.RUNNING)


def _in_check(column: str, values: type[StrEnum]) -> str:
    return f"{column} IN ({', '.join(repr(v.value) for v in values)})"


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map: ClassVar[dict[Any, Any]] = {
        datetime: UTCDateTime(),
        float: Double(),
        # none_as_null: Python None is SQL NULL, not the JSON text 'null'.
        dict[str, Any]: JSON(none_as_null=True),
        list[float]: JSON(none_as_null=True),
    }


class Hand(Base):
    """A hand, by name: ``model_json`` is the service core's hand-model JSON document, made
    from ``urdf`` and ``mapping`` (the two files as imported, unchanged; NULL in rows written
    before hands kept them). ``shipped`` hands come with the service and are rewritten from
    its files at every start; the others were imported (``python -m offline hand import``)."""

    __tablename__ = "hands"

    name: Mapped[str] = mapped_column(String(HAND_NAME_LENGTH), primary_key=True)
    model_json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    urdf: Mapped[str | None] = mapped_column(Text)
    mapping: Mapped[str | None] = mapped_column(Text)
    shipped: Mapped[bool] = mapped_column(default=False, server_default=false())


class TableSet(Base):
    """One build's result; immutable once ``status`` is ``ready``.

    ``hand_model`` is the hand model document the set was built and fitted with, and
    ``hand_sha256`` its SHA-256: a server serves the set only with that same model. Sets built
    before the model was stored have ``hand_model`` NULL and are not served.
    """

    __tablename__ = "table_sets"
    __table_args__ = (
        CheckConstraint(_in_check("status", TableSetStatus), name="status"),
        # AUTOINCREMENT: a deleted version number is never handed out again.
        {"sqlite_autoincrement": True},
    )

    version: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    hand: Mapped[str] = mapped_column(ForeignKey("hands.name"), index=True)
    # service.core.hand.roles.GRASP_TYPES; sets built before grasp types were data are planar
    grasp_type: Mapped[str] = mapped_column(
        String(GRASP_TYPE_LENGTH), default=DEFAULT_GRASP_TYPE, server_default=DEFAULT_GRASP_TYPE
    )
    hand_sha256: Mapped[str] = mapped_column(String(64))
    hand_model: Mapped[str | None] = mapped_column(Text)
    status: Mapped[str] = mapped_column(String(STATE_LENGTH))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None]
    params: Mapped[dict[str, Any]]
    grid_heights: Mapped[list[float]]
    grid_widths: Mapped[list[float]]
    stats: Mapped[dict[str, Any] | None]
    timings: Mapped[dict[str, Any] | None]
    domain: Mapped[dict[str, Any] | None]
    partition: Mapped[dict[str, Any] | None]
    n_samples: Mapped[int] = mapped_column(default=0)
    n_feasible: Mapped[int] = mapped_column(default=0)
    n_regions: Mapped[int] = mapped_column(default=0)
    job_id: Mapped[str | None] = mapped_column(String(JOB_ID_LENGTH))
    error: Mapped[str | None] = mapped_column(Text)
    physics: Mapped[dict[str, Any] | None]


class Sample(Base):
    """One grid point of a table set: the optimal configuration for one [height, width].

    ``ref_x/y/z`` is P_T-C in the object frame; ``joints`` the hand's joint angles in the URDF's
    order; ``q_table``/``table_valid`` are filled by validation (Q from the fitted surfaces).
    Values a failed solve does not produce are NULL.
    """

    __tablename__ = "samples"

    table_set_version: Mapped[int] = mapped_column(
        ForeignKey("table_sets.version", ondelete="CASCADE"), primary_key=True
    )
    i: Mapped[int] = mapped_column(primary_key=True)
    j: Mapped[int] = mapped_column(primary_key=True)
    height: Mapped[float]
    width: Mapped[float]
    feasible: Mapped[bool]
    status: Mapped[int]
    region: Mapped[int | None]
    ref_x: Mapped[float | None]
    ref_y: Mapped[float | None]
    ref_z: Mapped[float | None]
    q: Mapped[float]
    q_hand: Mapped[float]
    q_fingertips: Mapped[float]
    q_height: Mapped[float]
    allowed_height: Mapped[float | None]
    joints: Mapped[list[float] | None]
    q_table: Mapped[float | None]
    table_valid: Mapped[bool | None]


class Region(Base):
    """One region of a table set's partition with its three fitted surfaces.

    ``coef_x/y/z`` are the six coefficients in the paper's order [a6..a1], i.e. the terms
    h², w², h·w, h, w, 1 (h, w in metres), stored as given. ``max_error``/``rms_error`` are
    ``{"x": m, "y": m, "z": m}``.
    """

    __tablename__ = "regions"

    table_set_version: Mapped[int] = mapped_column(
        ForeignKey("table_sets.version", ondelete="CASCADE"), primary_key=True
    )
    index: Mapped[int] = mapped_column(primary_key=True)
    bounds: Mapped[dict[str, Any]]
    coef_x: Mapped[list[float]]
    coef_y: Mapped[list[float]]
    coef_z: Mapped[list[float]]
    max_error: Mapped[dict[str, Any]]
    rms_error: Mapped[dict[str, Any]]
    n_samples: Mapped[int]


class PhysicsCheck(Base):
    """One grasp of a table set checked in MuJoCo (``offline/physics.py``): the table's answer
    for the sample at (``i``, ``j``), squeezed onto a free box under gravity.

    ``held`` is true when the box held in every direction, ``static_ok`` when no link
    penetrated the box or another finger at the grasp posture; per direction (``+x`` ...
    ``-z`` of the object frame) ``directions`` has ``held``, the box's
    ``displacement`` (m) and ``rotation_deg``; ``penetration`` is the deepest static
    interpenetration found (m, positive), ``reason`` what failed, in words (None: nothing).
    """

    __tablename__ = "physics_checks"

    table_set_version: Mapped[int] = mapped_column(
        ForeignKey("table_sets.version", ondelete="CASCADE"), primary_key=True
    )
    i: Mapped[int] = mapped_column(primary_key=True)
    j: Mapped[int] = mapped_column(primary_key=True)
    height: Mapped[float]
    width: Mapped[float]
    region: Mapped[int | None]
    held: Mapped[bool]
    static_ok: Mapped[bool]
    directions: Mapped[dict[str, Any]]
    penetration: Mapped[float | None]
    reason: Mapped[str | None] = mapped_column(Text)


class BuildJob(Base):
    """A build request and its progress; ``hand`` is a plain name (the hand row may not exist
    until the build writes it)."""

    __tablename__ = "build_jobs"
    __table_args__ = (
        CheckConstraint(_in_check("state", JobState), name="state"),
        CheckConstraint("progress >= 0 AND progress <= 1", name="progress"),
    )

    id: Mapped[str] = mapped_column(String(JOB_ID_LENGTH), primary_key=True)
    hand: Mapped[str] = mapped_column(String(HAND_NAME_LENGTH))
    state: Mapped[str] = mapped_column(String(STATE_LENGTH))
    params: Mapped[dict[str, Any]]
    progress: Mapped[float] = mapped_column(default=0.0)
    message: Mapped[str | None] = mapped_column(Text)
    pid: Mapped[int | None]
    heartbeat_at: Mapped[datetime | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]
    error: Mapped[str | None] = mapped_column(Text)
    table_set_version: Mapped[int | None] = mapped_column(
        ForeignKey("table_sets.version", ondelete="SET NULL")
    )


class ActiveTableSet(Base):
    """The served table set of a hand and grasp type: the one pointer that publishing and
    rollback flip."""

    __tablename__ = "active_table_sets"

    hand: Mapped[str] = mapped_column(ForeignKey("hands.name"), primary_key=True)
    grasp_type: Mapped[str] = mapped_column(
        String(GRASP_TYPE_LENGTH), primary_key=True, server_default=DEFAULT_GRASP_TYPE
    )
    # No cascade: the database refuses to delete the set that is being served.
    table_set_version: Mapped[int] = mapped_column(ForeignKey("table_sets.version"))
    activated_at: Mapped[datetime] = mapped_column(default=utcnow)
