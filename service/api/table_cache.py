"""The in-memory active table sets, one per hand, swapped atomically when the store changes.

Readers call :meth:`TableCache.get` and keep the :class:`ServedTable` they got for the rest of
their request; :meth:`TableCache.refresh` builds a new table completely before replacing the
reference (one dictionary assignment), so no request ever sees a half-loaded set or fails
during a swap. ``refresh`` runs at start-up, on the background poller and right after an
activation through the API.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable

from sqlalchemy.orm import Session, sessionmaker

from service.api.metrics import Metrics
from service.api.served import ServedTable, hand_context
from service.core.tables import GraspTable
from service.store import repository
from service.store.errors import HandModelMismatch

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
        # hand → (version, why) of an active set that cannot be served (reported once)
        self._broken: dict[str, tuple[int, str]] = {}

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
                if self._broken.get(hand, (None,))[0] == version:
                    continue
                served = self._load(session, hand, version)
                if served is None:
                    continue
                self._served = {**self._served, hand: served}  # the atomic swap
                self._broken.pop(hand, None)
                self._metrics.active_version.labels(hand).set(version)
                self._metrics.table_swaps.labels(hand).inc()
                previous = None if current is None else current.version
                log.info(
                    "table set active",
                    extra={"hand": hand, "version": version, "previous": previous},
                )
                changed.append(hand)
            return changed

    def refused(self, hand: str) -> str | None:
        """Why the active set of ``hand`` is not served, while it is not; else None."""
        broken = self._broken.get(hand)
        return None if broken is None else broken[1]

    def _load(self, session: Session, hand: str, version: int) -> ServedTable | None:
        try:
            table_set = repository.get_table_set(session, version)
            # Answers are solved with this server's model: a set fitted for another is refused.
            repository.check_hand_model(table_set, hand_context(hand).model.to_json())
            regions = repository.load_regions(session, version)
            return ServedTable.from_table(GraspTable.from_store(table_set, regions))
        except HandModelMismatch as exc:
            log.warning(
                "table set not served", extra={"hand": hand, "version": version, "reason": str(exc)}
            )
            self._broken[hand] = (version, str(exc))
        except Exception as exc:
            # Keep serving the previous set; a broken set is reported once, not every poll.
            log.exception("cannot load table set", extra={"hand": hand, "version": version})
            self._broken[hand] = (version, f"table set {version} cannot be loaded: {exc}")
        return None
