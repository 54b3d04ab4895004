"""The in-memory active table sets, one per hand, swapped atomically when the store changes.

Readers call :meth:`TableCache.get` and keep the :class:`ServedTable` they got for the rest of
their request; :meth:`TableCache.refresh` builds a new table completely before replacing the
reference (one dictionary assignment), so no request ever sees a half-loaded set or fails
during a swap. ``refresh`` runs at start-up, on the background poller and right after an
activation through the API.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from collections.abc import Iterable

from sqlalchemy.orm import Session, sessionmaker

from service.api.metrics import Metrics
from service.api.served import ServedTable
from service.core.tables import GraspTable
from service.store import repository

log = logging.getLogger("service.tables")


class TableCache:
    def __init__(
        self, factory: sessionmaker[Session], hands: Iterable[str], metrics: Metrics
    ) -> None:
        self._factory = factory
        self._hands = tuple(sorted(hands))
        self._metrics = metrics
        self._served: dict[str, ServedTable] = {}
        self._refresh_lock = threading.Lock()
        self._broken: dict[str, int] = {}  # hand → version that failed to load (logged once)

    def get(self, hand: str) -> ServedTable | None:
        return self._served.get(hand)

    def versions(self) -> dict[str, int]:
        return {hand: served.version for hand, served in self._served.items()}

    def refresh(self) -> list[str]:
        """Load every hand's newly active set; the hands whose set changed."""
        with self._refresh_lock, self._factory() as session:
            changed = []
            for hand in self._hands:
                version = repository.active_version(session, hand)
                current = self._served.get(hand)
                if version is None or (current is not None and current.version == version):
                    continue
                if self._broken.get(hand) == version:
                    continue
                served = self._load(session, hand, version)
                if served is None:
                    continue
                self._served = {**self._served, hand: served}  # the atomic swap
                self._metrics.active_version.labels(hand).set(version)
                self._metrics.table_swaps.labels(hand).inc()
                previous = None if current is None else current.version
                log.info(
                    "table set active",
                    extra={"hand": hand, "version": version, "previous": previous},
                )
                changed.append(hand)
            return changed

    def _load(self, session: Session, hand: str, version: int) -> ServedTable | None:
        try:
            table_set = repository.get_table_set(session, version)
            regions = repository.load_regions(session, version)
            served = ServedTable.from_table(GraspTable.from_store(table_set, regions))
            shipped = hashlib.sha256(served.hand.model.to_json().encode()).hexdigest()
            if table_set.hand_sha256 != shipped:
                # Answers are solved with the shipped model: they stay kinematically exact,
                # but the surfaces were fitted for the other one. Rebuild to match.
                log.warning(
                    "table set built for another version of the hand model",
                    extra={"hand": hand, "version": version},
                )
            return served
        except Exception:
            # Keep serving the previous set; a broken set is reported once, not every poll.
            log.exception("cannot load table set", extra={"hand": hand, "version": version})
            self._broken[hand] = version
            return None
