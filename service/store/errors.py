"""Domain errors of the table store.

Why: callers (the HTTP layer's one error handler, the builder's CLI) map these to responses and
exit codes; nothing below the router knows about HTTP. Every error carries a sentence fit for
an error body and the identifiers it is about.
"""

from __future__ import annotations

from collections.abc import Sequence


class StoreError(Exception):
    """Base of every table-store domain error."""


class NotFoundError(StoreError):
    """Something asked for by its identifier does not exist."""


class HandNotFound(NotFoundError):
    def __init__(self, hand: str, available: Sequence[str] | None = None) -> None:
        known = "" if available is None else f"; stored hands: {', '.join(available) or 'none'}"
        super().__init__(f"unknown hand {hand!r}{known}")
        self.hand = hand
        self.available = None if available is None else list(available)


class HandNameTaken(StoreError):
    """An imported hand may not replace a shipped one (the server rewrites those at start)."""

    def __init__(self, hand: str) -> None:
        super().__init__(
            f"hand name {hand!r} belongs to a hand shipped with the service; "
            "import it under another name (--name NAME)"
        )
        self.hand = hand


class TableSetNotFound(NotFoundError):
    def __init__(self, version: int, hand: str | None = None) -> None:
        where = f" for hand {hand!r}" if hand is not None else ""
        super().__init__(f"no table set {version}{where}")
        self.version = version
        self.hand = hand


class JobNotFound(NotFoundError):
    def __init__(self, job_id: str) -> None:
        super().__init__(f"no build job {job_id!r}")
        self.job_id = job_id


class TableSetNotReady(StoreError):
    """Only a completely written and validated (``ready``) set can be activated."""

    def __init__(self, version: int, status: str) -> None:
        super().__init__(f"table set {version} is {status!r}, not 'ready'; it cannot be activated")
        self.version = version
        self.status = status


class TableSetImmutable(StoreError):
    """Rows may be added to a set only while it is ``building``."""

    def __init__(self, version: int, status: str) -> None:
        super().__init__(f"table set {version} is {status!r} and can no longer be changed")
        self.version = version
        self.status = status


class HandModelMismatch(StoreError):
    """A table set is served only with the hand model it was built and fitted with."""

    def __init__(self, version: int, hand: str, why: str) -> None:
        super().__init__(
            f"table set {version} cannot be served: {why}; rebuild it for this server's "
            f"{hand!r} model (POST /admin/rebuild or `python -m offline build --hand {hand}`)"
        )
        self.version = version
        self.hand = hand


class TableSetIncomplete(StoreError):
    """A set cannot be finished before every grid point has its sample."""

    def __init__(self, version: int, expected: int, found: int) -> None:
        super().__init__(
            f"table set {version} has {found} samples but its grid has {expected} points"
        )
        self.version = version
        self.expected = expected
        self.found = found


class TableSetActive(StoreError):
    """The set currently served for its hand cannot be deleted."""

    def __init__(self, version: int, hand: str) -> None:
        super().__init__(f"table set {version} is active for hand {hand!r}; activate another first")
        self.version = version
        self.hand = hand


class JobAlreadyRunning(StoreError):
    """One build at a time: a queued or running job blocks a new one."""

    def __init__(self, job_id: str) -> None:
        super().__init__(f"build job {job_id!r} is already queued or running")
        self.job_id = job_id
