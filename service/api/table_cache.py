"""The in-memory active table sets, one per hand, swapped atomically when the store changes.

Readers call :meth:`TableCache.get` and keep the :class:`ServedTable` they got for the rest of
their request; :meth:`TableCache.refresh` builds a new table completely before replacing the
reference (one dictionary assignment), so no request ever sees a half-loaded set or fails
during a swap. ``refresh`` runs at start-up, on the background poller and right after an
activation through the API; it first reads the store's hands (:class:`HandRegistry`), so a
hand imported meanwhile is known, and a hand whose stored model changed has its set checked
again: a set is served only with the model it was built with, which must be the stored one.
"""

from __future__ import annotations

import contextlib
import logging
import threading

from sqlalchemy.orm import Session, sessionmaker

from service.api.metrics import Metrics
from service.api.served import HandRegistry, KnownHand, ServedTable
from service.core.hand.model import HandModel
from service.core.table.grasp_table import GraspTable
from service.store import repository
from service.store.errors import HandModelMismatch

log = logging.getLogger("service.tables")


class TableCache:
    def __init__(
        self, factory: sessionmaker[Session], hands: HandRegistry, metrics: Metrics
    ) -> None:
        self._factory = factory
        self._hands = hands
        self._metrics = metrics
        self._served: dict[str, ServedTable] = {}
        self._refresh_lock = threading.Lock()
        # hand → (version, stored model, why) of an active set that cannot be served with
        # that model (reported once, checked again when either changes)
        self._broken: dict[str, tuple[int, HandModel, str]] = {}

    @property
    def hands(self) -> HandRegistry:
        return self._hands

    def get(self, hand: str) -> ServedTable | None:
        return self._served.get(hand)

    def versions(self) -> dict[str, int]:
        return {hand: served.version for hand, served in self._served.items()}

    def refresh(self) -> list[str]:
        """Read the store's hands, then load every hand's newly active set; the hands whose
        served set changed (loaded, or dropped because its hand's model changed)."""
        with self._refresh_lock, self._factory() as session:
            self._hands.refresh(session)
            known = self._hands.hands()
            changed = [hand for hand in self._served if hand not in known]
            for hand in changed:
                self._drop(hand, "the hand is no longer stored")
            for hand, entry in sorted(known.items()):
                if self._refresh_hand(session, hand, entry):
                    changed.append(hand)
            return changed

    def _refresh_hand(self, session: Session, hand: str, entry: KnownHand) -> bool:
        version = repository.active_version(session, hand)
        current = self._served.get(hand)
        same_model = current is not None and current.hand.model == entry.model
        if version is None or (current is not None and current.version == version and same_model):
            return False
        broken = self._broken.get(hand)
        if broken is not None and broken[0] == version and broken[1] == entry.model:
            return False
        served = self._load(session, hand, version, entry)
        if served is None:
            if current is not None and not same_model:  # its model is no longer the stored one
                self._drop(hand, self.refused(hand) or "its hand's model changed")
                return True
            return False
        self._served = {**self._served, hand: served}  # the atomic swap
        self._broken.pop(hand, None)
        self._metrics.active_version.labels(hand).set(version)
        self._metrics.table_swaps.labels(hand).inc()
        previous = None if current is None else current.version
        log.info("table set active", extra={"hand": hand, "version": version, "previous": previous})
        return True

    def _drop(self, hand: str, why: str) -> None:
        current = self._served.get(hand)
        self._served = {name: s for name, s in self._served.items() if name != hand}
        with contextlib.suppress(KeyError):
            self._metrics.active_version.remove(hand)
        if current is not None:
            log.warning(
                "table set no longer served",
                extra={"hand": hand, "version": current.version, "reason": why},
            )

    def refused(self, hand: str) -> str | None:
        """Why the active set of ``hand`` is not served, while it is not; else None."""
        broken = self._broken.get(hand)
        if broken is not None:
            return broken[2]
        return self._hands.unusable(hand)

    def _load(
        self, session: Session, hand: str, version: int, entry: KnownHand
    ) -> ServedTable | None:
        try:
            table_set = repository.get_table_set(session, version)
            # Answers are solved with the stored model: a set fitted for another is refused.
            repository.check_hand_model(table_set, entry.model.to_json())
            regions = repository.load_regions(session, version)
            table = GraspTable.from_store(table_set, regions, entry.model.execution)
            return ServedTable.from_table(table, entry.context)
        except HandModelMismatch as exc:
            log.warning(
                "table set not served", extra={"hand": hand, "version": version, "reason": str(exc)}
            )
            self._broken[hand] = (version, entry.model, str(exc))
        except Exception as exc:
            # Keep serving the previous set; a broken set is reported once, not every poll.
            log.exception("cannot load table set", extra={"hand": hand, "version": version})
            self._broken[hand] = (
                version,
                entry.model,
                f"table set {version} cannot be loaded: {exc}",
            )
        return None
