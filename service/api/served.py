"""What a query needs in memory: the stored hands and the active table set of each hand.

Hands come from the table store (the shipped ones, which every server writes at start, and the
imported ones): each server's :class:`HandRegistry` keeps each one's model and kernels' arrays
and is refreshed with the table cache, so a hand imported while the server runs is known at the
next poll (at once by ``GET /hands`` and ``POST /admin/rebuild``, which read the store again
for a name they do not know). Before its first refresh a registry holds the shipped hands, from
the package.

A :class:`ServedTable` is immutable; swapping the active set replaces the whole object, so a
request that already holds one finishes on it. One object's lookup (grid, feasible domain,
region, surfaces) is the core's compiled ``GraspTable.locate``.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache

from sqlalchemy.orm import Session

from service.core.hand.arrays import HandArrays
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import HandModel, available_hands, load_hand
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import GraspTable, Location
from service.store import repository

log = logging.getLogger("service.tables")


@dataclass(frozen=True)
class HandContext:
    """A hand, its kernels' arrays and the per-answer constants, built once per model."""

    model: HandModel
    arrays: HandArrays
    joint_names: list[str]
    limits: list[tuple[float, float]]

    @property
    def name(self) -> str:
        return self.model.name


@lru_cache(maxsize=32)
def _context_of(model_json: str) -> HandContext:
    model = HandModel.from_json(model_json)
    names = model.actuated_joint_names
    limits = [(model.joint(n).lower, model.joint(n).upper) for n in names]
    return HandContext(model, arrays_for_model(model), names, limits)


def context_for_model(model: HandModel) -> HandContext:
    """The context of ``model`` (cached by its JSON document); ``ValueError`` when its
    kinematics do not fit the solver."""
    return _context_of(model.to_json())


@dataclass(frozen=True)
class KnownHand:
    """A stored hand as the server knows it; ``stamp`` is its row's ``updated_at``. Its
    context (the kernels' arrays, computed by a compiled kernel) is made when first needed:
    a start does not wait for a compile to learn which hands exist."""

    model: HandModel
    shipped: bool
    stamp: datetime | None

    @property
    def context(self) -> HandContext:
        """``ValueError`` when the model's kinematics do not fit the solver (an import checks
        that, so only a hand stored around it can)."""
        return context_for_model(self.model)


class HandRegistry:
    """The hands of the store, by name; replaced as a whole on refresh (readers never lock)."""

    def __init__(self) -> None:
        self._hands: dict[str, KnownHand] | None = None
        self._lock = threading.Lock()
        # name → (stamp, why) of a stored hand this server cannot use (reported once)
        self._unusable: dict[str, tuple[datetime, str]] = {}

    def hands(self) -> dict[str, KnownHand]:
        hands = self._hands
        if hands is None:
            with self._lock:
                if self._hands is None:
                    self._hands = _shipped_only()
                hands = self._hands
        return hands

    def names(self) -> list[str]:
        return sorted(self.hands())

    def get(self, name: str) -> KnownHand | None:
        return self.hands().get(name)

    def context(self, name: str) -> HandContext:
        """The context of a known hand; ``KeyError`` for an unknown one (``ValueError``, see
        :attr:`KnownHand.context`)."""
        known = self.hands().get(name)
        if known is None:
            raise KeyError(f"unknown hand {name!r}; known: {', '.join(self.names())}")
        return known.context

    def unusable(self, name: str) -> str | None:
        """Why a stored hand is not served (its model cannot be read), or None."""
        entry = self._unusable.get(name)
        return None if entry is None else entry[1]

    def refresh(self, session: Session) -> list[str]:
        """Read the store's hands (only the rows changed since the last read); the names that
        were added, changed or removed."""
        with self._lock:
            stamps = repository.hand_stamps(session)
            current = self._hands or {}
            hands: dict[str, KnownHand] = {}
            changed = [name for name in current if name not in stamps]
            for name, stamp in stamps.items():
                known = current.get(name)
                if known is not None and known.stamp == stamp:
                    hands[name] = known
                    continue
                if self._unusable.get(name, (None,))[0] == stamp:
                    continue
                loaded = self._load(session, name, stamp)
                if loaded is not None:
                    hands[name] = loaded
                if loaded is not None or known is not None:
                    changed.append(name)
            self._hands = hands  # the atomic swap
            return sorted(changed)

    def _load(self, session: Session, name: str, stamp: datetime) -> KnownHand | None:
        row = repository.get_hand(session, name)
        try:
            model = repository.hand_model(row)
        except (ValueError, KeyError, TypeError) as exc:
            why = f"its stored model cannot be read ({exc}); import it again"
            log.warning("hand not served", extra={"hand": name, "reason": why})
            self._unusable[name] = (stamp, why)
            return None
        self._unusable.pop(name, None)
        return KnownHand(model, bool(row.shipped), stamp)


def _shipped_only() -> dict[str, KnownHand]:
    return {name: KnownHand(load_hand(name), True, None) for name in available_hands()}


def hand_context(name: str) -> HandContext:
    """The context of a shipped hand, from the package; ``KeyError`` for any other. A server's
    hands, imported ones too, are its registry's (``AppState.hands``)."""
    return context_for_model(load_hand(name))


Lookup = Location  # where one size falls (the core's type)


@dataclass(frozen=True)
class ServedTable:
    """An active table set with its hand, ready for queries."""

    table: GraspTable
    hand: HandContext
    quality: QualityParams
    grid_height: tuple[float, float]
    grid_width: tuple[float, float]

    @property
    def version(self) -> int:
        return self.table.version

    def lookup(self, h: float, w: float) -> Location:
        return self.table.locate(h, w)

    @classmethod
    def from_table(cls, table: GraspTable, hand: HandContext | None = None) -> ServedTable:
        """``hand``: the context of the model ``table`` was built with (default: made from
        the table's own model; the table cache passes the stored hand's, checked the same)."""
        grid = table.grid
        return cls(
            table=table,
            hand=context_for_model(table.model) if hand is None else hand,
            quality=QualityParams.from_dict(table.quality),
            grid_height=(float(grid["height"][0]), float(grid["height"][1])),
            grid_width=(float(grid["width"][0]), float(grid["width"][1])),
        )
