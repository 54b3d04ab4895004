"""Hands in the table store: the shipped ones written from the package, imported ones kept.

Why: a hand is data (its URDF plus a mapping file, docs/hands.md), and every process (server,
builder, CLI) must see the same hands. The ``hands`` table holds each one's model document (what
the solver reads), the two files it was made from, unchanged, and whether it is shipped. The
shipped hands are written from ``service/hands/<name>/`` whenever a server or a build starts
(:func:`sync_shipped_hands`), so the table always has them, as this code ships them; an imported
hand may not take a shipped hand's name. Replacing an imported hand with a changed model is
allowed: its earlier table sets keep their own model, no longer match, and are not served
(``repository.check_hand_model``). As in ``repository``, nothing here commits.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from pathlib import PurePath

from sqlalchemy import Engine, select, update
from sqlalchemy.orm import Session

from service.core.hand.model import HandModel, available_hands, shipped_file
from service.store.errors import HandNameTaken, HandNotFound
from service.store.models import HAND_NAME_LENGTH, Hand, utcnow
from service.store.upsert import upsert

# A hand's name is a path segment of the API and part of exported file names.
HAND_NAME = re.compile(rf"[A-Za-z0-9][A-Za-z0-9_.-]{{0,{HAND_NAME_LENGTH - 1}}}")
SHIPPED_MAPPING = "mapping.json"  # the mapping file in a shipped hand's folder
MODEL_FILE = "model.json"

__all__ = [
    "HAND_NAME",
    "HandFiles",
    "check_hand_name",
    "exported_files",
    "hand_model",
    "hand_stamps",
    "load_stored_hand",
    "model_from_json",
    "shipped_hand_files",
    "store_hand",
    "stored_hand_names",
    "sync_shipped_hands",
]


@dataclass(frozen=True)
class HandFiles:
    """A hand's two source files: the URDF's file name (the mapping's ``"urdf"``) and texts."""

    urdf_file: str
    urdf: str
    mapping: str


def check_hand_name(name: str) -> None:
    """``ValueError`` unless ``name`` is 1–64 letters, digits, ``_``, ``.`` or ``-``, starting
    with a letter or digit."""
    if not HAND_NAME.fullmatch(name):
        raise ValueError(
            f"hand name {name!r} must be 1 to {HAND_NAME_LENGTH} letters, digits, '_', '.' or "
            "'-', starting with a letter or a digit"
        )


def urdf_file_name(mapping: str, name: str) -> str:
    """The URDF's file name a mapping names in its ``"urdf"`` field (``<name>.urdf`` if it names
    none), without any folder: exports write it beside the mapping."""
    try:
        data = json.loads(mapping)
    except ValueError:
        data = None
    field = data.get("urdf") if isinstance(data, dict) else None
    if isinstance(field, str) and PurePath(field).name not in ("", ".", ".."):
        return PurePath(field).name
    return f"{name}.urdf"


@lru_cache(maxsize=64)
def model_from_json(model_json: str) -> HandModel:
    """The model of a stored document, parsed once per distinct text (models are frozen)."""
    return HandModel.from_json(model_json)


def hand_model(row: Hand) -> HandModel:
    """The model of a stored hand; ``ValueError`` for a document this code cannot read (a row
    written by an older version: import the hand again)."""
    return model_from_json(row.model_json)


def store_hand(
    session: Session,
    name: str,
    model: HandModel,
    urdf: str,
    mapping: str,
    *,
    shipped: bool = False,
) -> bool:
    """Store the hand ``name`` (its model and the URDF and mapping texts it was made from), or
    replace the stored one; False when the row already holds exactly this (nothing written).

    An imported hand (``shipped`` false) may not take a shipped hand's name
    (``HandNameTaken``); ``ValueError`` for a bad name or a model named otherwise.
    """
    check_hand_name(name)
    if model.name != name:
        raise ValueError(f"the model is named {model.name!r}, not {name!r}")
    current = session.get(Hand, name, populate_existing=True)
    if not shipped and (name in available_hands() or (current is not None and current.shipped)):
        raise HandNameTaken(name)
    model_json = model.to_json()
    if (
        current is not None
        and current.model_json == model_json
        and current.urdf == urdf
        and current.mapping == mapping
        and current.shipped == shipped
    ):
        return False
    now = utcnow()
    values = {
        "name": name,
        "model_json": model_json,
        "urdf": urdf,
        "mapping": mapping,
        "shipped": shipped,
        "created_at": now,
        "updated_at": now,
    }
    changing = ("model_json", "urdf", "mapping", "shipped", "updated_at")
    upsert(session, Hand, values, key=("name",), changing=changing)
    return True


def shipped_hand_files(name: str) -> HandFiles:
    """The URDF and mapping shipped with hand ``name`` (``KeyError`` if none is)."""
    mapping = shipped_file(name, SHIPPED_MAPPING)
    urdf_file = urdf_file_name(mapping, name)
    return HandFiles(urdf_file, shipped_file(name, urdf_file), mapping)


def sync_shipped_hands(session: Session) -> list[str]:
    """Write every hand shipped with the service into the store, as shipped; the names whose
    row changed. A row marked shipped that the package no longer has becomes an imported one.
    Called when a server starts and when a build starts."""
    names = available_hands()
    changed = []
    for name in names:
        files = shipped_hand_files(name)
        model = HandModel.from_json(shipped_file(name, MODEL_FILE))
        if store_hand(session, name, model, files.urdf, files.mapping, shipped=True):
            changed.append(name)
    session.execute(
        update(Hand).where(Hand.shipped.is_(True), Hand.name.not_in(names)).values(shipped=False)
    )
    return changed


def stored_hand_names(session: Session) -> list[str]:
    return list(session.scalars(select(Hand.name).order_by(Hand.name)))


def hand_stamps(session: Session) -> dict[str, datetime]:
    """Every stored hand's ``updated_at``: what a reader compares to see a hand changed."""
    return {name: stamp for name, stamp in session.execute(select(Hand.name, Hand.updated_at))}


def _row(session: Session, name: str) -> Hand:
    row = session.get(Hand, name, populate_existing=True)
    if row is None:
        raise HandNotFound(name, stored_hand_names(session))
    return row


def load_stored_hand(session_or_url: Session | Engine | str, name: str) -> HandModel:
    """The model of the stored hand ``name``, after writing the shipped hands into the store.

    Given a URL (or an engine) the store is migrated and this runs in a transaction of its own;
    given a session, in the caller's. ``HandNotFound`` (listing the stored hands) for an
    unknown name, ``ValueError`` for a stored model this code cannot read.
    """
    if isinstance(session_or_url, Session):
        sync_shipped_hands(session_or_url)
        return hand_model(_row(session_or_url, name))
    from service.store import db  # db imports nothing of this module; keep it lazy anyway

    if isinstance(session_or_url, str):
        db.upgrade_to_head(session_or_url)
        engine = db.make_engine(session_or_url)
    else:
        engine = session_or_url
    try:
        with db.make_session_factory(engine).begin() as session:
            return load_stored_hand(session, name)
    finally:
        if isinstance(session_or_url, str):
            engine.dispose()


def exported_files(session: Session, name: str) -> dict[str, str]:
    """The files ``hand export`` writes: the URDF under the name its mapping gives and the
    mapping as ``<name>.mapping.json``. A shipped hand's come from the package."""
    if name in available_hands():
        files = shipped_hand_files(name)
    else:
        row = _row(session, name)
        if row.urdf is None or row.mapping is None:
            raise ValueError(
                f"hand {name!r} was stored before hands kept their URDF and mapping; "
                "import it again"
            )
        files = HandFiles(urdf_file_name(row.mapping, name), row.urdf, row.mapping)
    return {files.urdf_file: files.urdf, f"{name}.mapping.json": files.mapping}
