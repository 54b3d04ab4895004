"""``python -m service``: migrate the store and serve (uvicorn, ``GRASP_*`` settings).

On an empty store the first start migrates, imports the default hand's shipped table set
(``GRASP_SHIPPED_TABLES``), or where it cannot, starts the default build
(``GRASP_BUILD_ON_START``) and answers 503 until its table set is active. With
``GRASP_WORKERS`` > 1 the store is migrated, the shipped sets imported and the kernels
compiled (into numba's cache) once here, before the workers start; each worker then asks for
the default build, and job creation's lock lets exactly one of them start it.
"""

from __future__ import annotations

import logging

import uvicorn

from service.logs import configure_logging
from service.settings import get_settings


def main() -> None:
    settings = get_settings()
    configure_logging(settings.log_level, settings.log_format)
    common = {
        "host": settings.host,
        "port": settings.port,
        "log_config": None,  # keep the logging configured above
        "access_log": False,  # the app logs requests itself when GRASP_ACCESS_LOG is set
        "log_level": settings.log_level,
        "loop": settings.loop,
        "http": settings.http,
    }
    if settings.workers == 1:
        from service.api.app import create_app

        uvicorn.run(create_app(settings, tune=True), **common)  # type: ignore[arg-type]
        return
    from service.core.warmup import warm_kernels
    from service.store import db

    db.upgrade_to_head(settings.database_url)
    if settings.shipped_tables:  # once here, not by every worker at once
        from service.shipped_tables import import_shipped_sets
        from service.store import repository

        factory = db.make_session_factory(db.make_engine(settings.database_url))
        with factory.begin() as session:
            repository.sync_shipped_hands(session)
        import_shipped_sets(factory, settings.build_order())
    # Compiled into numba's cache once here, so that every worker loads its kernels quickly
    # from it, before it accepts requests, instead of compiling them side by side.
    warm_kernels(settings.default_hand)
    logging.getLogger("service").info("starting workers", extra={"workers": settings.workers})
    uvicorn.run(
        "service.api.app:app_from_environment",
        factory=True,
        workers=settings.workers,
        **common,  # type: ignore[arg-type]
    )


if __name__ == "__main__":
    main()
