"""The table store: versioned, immutable table sets and the per-hand pointer to the served one.

Why a package of its own: the server and the offline builder share one schema and one set of
lifecycle rules (write while building, finish, then flip the pointer). ``db`` opens databases
and runs the migrations, ``models`` maps the tables, ``repository`` holds the queries and rules
(build jobs in ``jobs``), ``errors`` the domain exceptions. Typical use::

    from service.store import db, repository

    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:  # commits on success, rolls back on error
        version = repository.active_version(session, "allegro_right")
"""

from service.store.db import (
    downgrade,
    make_engine,
    make_session_factory,
    upgrade_to_head,
)

__all__ = ["downgrade", "make_engine", "make_session_factory", "upgrade_to_head"]
