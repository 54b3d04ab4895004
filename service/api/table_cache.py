"""The in-memory active table sets, one per hand and grasp type, swapped atomically when the
store changes.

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
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.table.grasp_table import GraspTable
from service.store import repository
from service.store.errors import HandModelMismatch

log = logging.getLogger("service.tables")


Key = tuple[str, str]  # (hand, grasp type)


class TableCache:
    def __init__(
        self, factory: sessionmaker[Session], hands: HandRegistry, metrics: Metrics
    ) -> None:
        self._factory = factory
        self._hands = hands
        self._metrics = metrics
        self._served: dict[Key, ServedTable] = {}
        self._refresh_lock = threading.Lock()
        # (hand, type) → (version, stored model, why) of an active set that cannot be served
        # with that model (reported once, checked again when either changes)
        self._broken: dict[Key, tuple[int, HandModel, str]] = {}

    @property
    def hands(self) -> HandRegistry:
        return self._hands

    def get(self, hand: str, kind: str = DEFAULT_GRASP_TYPE) -> ServedTable | None:
        return self._served.get((hand, kind))

    def kinds(self, hand: str) -> dict[str, ServedTable]:
        """The served set of every grasp type of ``hand`` that has one."""
        return {kind: served for (name, kind), served in self._served.items() if name == hand}

    def versions(self) -> dict[str, int]:
        """The served version of each hand's default grasp type (the paper's)."""
        return {
            hand: served.version
            for (hand, kind), served in self._served.items()
            if kind == DEFAULT_GRASP_TYPE
        }

    def refresh_hands(self) -> None:
        """Read the store's hands only (what the kernels' warm-up needs), not their sets."""
        with self._refresh_lock, self._factory() as session:
            self._hands.refresh(session)

    def refresh(self) -> list[str]:
        """Read the store's hands, then load every hand's newly active sets; the hands whose
        served sets changed (loaded, or dropped because its hand's model changed)."""
        with self._refresh_lock, self._factory() as session:
            self._hands.refresh(session)
            known = self._hands.hands()
            changed = []
            for key in [k for k in self._served if k[0] not in known]:
                self._drop(key, "the hand is no longer stored")
                changed.append(key[0])
            for hand, entry in sorted(known.items()):
                active = repository.active_versions(session, hand)
                for kind, version in sorted(active.items()):
                    if self._refresh_one(session, (hand, kind), version, entry):
                        changed.append(hand)
            return sorted(set(changed))

    def _refresh_one(self, session: Session, key: Key, version: int, entry: KnownHand) -> bool:
        hand, kind = key
        current = self._served.get(key)
        same_model = current is not None and current.hand.model == entry.model
        if current is not None and current.version == version and same_model:
            return False
        broken = self._broken.get(key)
        if broken is not None and broken[0] == version and broken[1] == entry.model:
            return False
        served = self._load(session, key, version, entry)
        if served is None:
            if current is not None and not same_model:  # its model is no longer the stored one
                self._drop(key, self.refused(hand, kind) or "its hand's model changed")
                return True
            return False
        self._served = {**self._served, key: served}  # the atomic swap
        self._broken.pop(key, None)
        self._metrics.active_version.labels(hand, kind).set(version)
        self._metrics.table_swaps.labels(hand, kind).inc()
        previous = None if current is None else current.version
        log.info(
            "table set active",
            extra={"hand": hand, "grasp_type": kind, "version": version, "previous": previous},
        )
        return True

    def _drop(self, key: Key, why: str) -> None:
        current = self._served.get(key)
        self._served = {k: s for k, s in self._served.items() if k != key}
        with contextlib.suppress(KeyError):
            self._metrics.active_version.remove(*key)
        if current is not None:
            log.warning(
                "table set no longer served",
                extra={
                    "hand": key[0], "grasp_type": key[1], "version": current.version,
                    "reason": why,
                },
            )  # fmt: skip

    def refused(self, hand: str, kind: str = DEFAULT_GRASP_TYPE) -> str | None:
        """Why the active set of ``hand`` and ``kind`` is not served, while it is not; else
        None."""
        broken = self._broken.get((hand, kind))
        if broken is not None:
            return broken[2]
        return self._hands.unusable(hand)

    def _load(
        self, session: Session, key: Key, version: int, entry: KnownHand
    ) -> ServedTable | None:
        hand, kind = key
        where = {"hand": hand, "grasp_type": kind, "version": version}
        try:
            table_set = repository.get_table_set(session, version)
            # Answers are solved with the stored model: a set fitted for another is refused.
            repository.check_hand_model(table_set, entry.model.to_json())
            regions = repository.load_regions(session, version)
            table = GraspTable.from_store(table_set, regions, entry.model.execution)
            return ServedTable.from_table(table, entry.context)
        except HandModelMismatch as exc:
            log.warning("table set not served", extra={**where, "reason": str(exc)})
            self._broken[key] = (version, entry.model, str(exc))
        except Exception as exc:
            # Keep serving the previous set; a broken set is reported once, not every poll.
            log.exception("cannot load table set", extra=where)
            self._broken[key] = (
                version,
                entry.model,
                f"table set {version} cannot be loaded: {exc}",
            )
        return None
