"""The service's log format, kept importable from here: it lives in :mod:`service.logs`, which
the builder (``python -m offline build``) shares without importing the HTTP layer."""

from __future__ import annotations

from service.logs import JsonFormatter, PlainFormatter, configure_logging

__all__ = ["JsonFormatter", "PlainFormatter", "configure_logging"]
