"""One log format for the server and the builder: one record per line on stderr.

``json`` (the default, for log collectors): one JSON object per line with ``ts``, ``level``,
``logger``, ``msg``, the record's ``extra=`` fields and, for an exception, its traceback as the
string ``exc``. ``plain`` (for people): ``<ts> <level> <logger> <msg> key=value ...``; only a
traceback continues on indented lines. ``GRASP_LOG_FORMAT`` and ``GRASP_LOG_LEVEL`` choose; the
server's settings read the same variables and the builder it starts inherits them.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys
import warnings
from datetime import UTC, datetime
from typing import Any, Literal, TextIO

LogFormat = Literal["json", "plain"]
FORMAT_ENV = "GRASP_LOG_FORMAT"
LEVEL_ENV = "GRASP_LOG_LEVEL"

# Attributes every LogRecord has; anything else on a record came from ``extra=`` and is logged.
_STANDARD = frozenset(logging.LogRecord("", 0, "", 0, "", None, None).__dict__) | {
    "message",
    "asctime",
    "taskName",
    "color_message",  # uvicorn's ANSI-coloured copy of the message
}
# Loggers whose INFO lines say nothing to an operator, each with why.
_QUIET = {
    # Alembic (>= 1.16) logs "setup plugin alembic.autogenerate..." for each of its built-in
    # plugins on every migration: seven start-up banner lines per process.
    "alembic.runtime.plugins": logging.WARNING,
}
PLAIN_VALUE_CHARS = 80  # a longer nested value is left to json mode: plain lines stay short


def timestamp(record: logging.LogRecord) -> str:
    """``2026-12-16T16:40:00.123Z``: UTC, milliseconds, sortable as text."""
    moment = datetime.fromtimestamp(record.created, UTC)
    return moment.strftime("%Y-%m-%dT%H:%M:%S.") + f"{moment.microsecond // 1000:03d}Z"


def extra_fields(record: logging.LogRecord) -> dict[str, Any]:
    """The fields a record was given with ``extra=``."""
    return {
        key: value
        for key, value in record.__dict__.items()
        if key not in _STANDARD and not key.startswith("_")
    }


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "ts": timestamp(record),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage().rstrip(),
            **extra_fields(record),
        }
        if record.exc_info:
            entry["exc"] = self.formatException(record.exc_info)
        elif record.exc_text:
            entry["exc"] = record.exc_text
        if record.stack_info:
            entry["stack"] = record.stack_info
        return json.dumps(entry, default=str)


class PlainFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        message = " ".join(record.getMessage().split("\n")).rstrip()  # one line per record
        parts = [timestamp(record), record.levelname.lower(), record.name, message]
        parts += [f"{key}={_plain_value(value)}" for key, value in extra_fields(record).items()]
        line = " ".join(part for part in parts if part)
        trace = self.formatException(record.exc_info) if record.exc_info else record.exc_text
        for block in (trace, record.stack_info):
            if block:
                line += "".join(f"\n    {row}" for row in block.splitlines())
        return line


def _plain_value(value: Any) -> str:
    if isinstance(value, str):
        if value and not any(c.isspace() or c in "\"'=" for c in value):
            return value
        return json.dumps(value)
    text = json.dumps(value, default=str, separators=(",", ":"))
    if isinstance(value, dict | list | tuple) and len(text) > PLAIN_VALUE_CHARS:
        return "…"
    return text


class OneTracebackPerException(logging.Filter):
    """An exception's traceback is logged once: a later record of the same exception keeps its
    message but not the traceback again.

    Why: Starlette re-raises a 500's exception after the app's handler has logged it (with its
    traceback, see ``service.api.errors``), and uvicorn then logs it once more as "Exception in
    ASGI application". Exceptions take no weak references, so the mark is an attribute.
    """

    MARK = "_grasp_traceback_logged"

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if exc is None:
            return True
        if getattr(exc, self.MARK, False):
            record.exc_info = None
            record.exc_text = None
            record.traceback = "logged before"
        else:
            with contextlib.suppress(AttributeError):  # an exception without a __dict__
                setattr(exc, self.MARK, True)
        return True


class UninterruptedStreamHandler(logging.StreamHandler[TextIO]):
    """A stream handler that lets a cancellation raised during a write go through.

    Why: the builder's SIGTERM handler raises ``BuildCancelled`` wherever the main thread is
    (Python runs signal handlers there, whichever thread the signal reached, so masking the
    signal around the write cannot hold it). Raised inside ``emit``, logging's own error
    handling would swallow it and print a "--- Logging error ---" traceback: the cancel would
    be lost. Exceptions whose class sets ``interrupts_logging`` are re-raised instead, after
    ending the line the write may have left unfinished.
    """

    def handleError(self, record: logging.LogRecord) -> None:
        error = sys.exc_info()[1]
        if getattr(error, "interrupts_logging", False):
            with contextlib.suppress(Exception):
                self.stream.write(self.terminator)
                self.flush()
            raise error  # type: ignore[misc]
        super().handleError(record)


def formatter(fmt: LogFormat) -> logging.Formatter:
    return PlainFormatter() if fmt == "plain" else JsonFormatter()


def format_from_env() -> tuple[LogFormat, str | None]:
    """``GRASP_LOG_FORMAT`` (``json`` when unset), and the value if it was neither format:
    json is used then, and said, since a log setting should not stop a build."""
    value = os.environ.get(FORMAT_ENV, "").strip().lower() or "json"
    if value == "plain":
        return "plain", None
    return "json", None if value == "json" else value


def level_from_env() -> str:
    return os.environ.get(LEVEL_ENV, "info").strip() or "info"


def configure_logging(
    level: str | None = None, fmt: LogFormat | None = None, stream: TextIO | None = None
) -> None:
    """Every record of the process, uvicorn's and Python warnings included, one line each on
    ``stream`` (stderr) in ``fmt``; ``level`` and ``fmt`` default to the environment's."""
    problems: list[tuple[str, str]] = []  # said once the handler is in place
    if fmt is None:
        fmt, unknown = format_from_env()
        if unknown is not None:
            problems.append((f"{FORMAT_ENV} is neither json nor plain; using json", unknown))
    handler = UninterruptedStreamHandler(stream or sys.stderr)
    handler.setFormatter(formatter(fmt))
    handler.addFilter(OneTracebackPerException())
    root = logging.getLogger()
    root.handlers[:] = [handler]
    level = (level or level_from_env()).upper()
    try:
        root.setLevel(level)
    except ValueError:
        root.setLevel(logging.INFO)
        problems.append((f"{LEVEL_ENV} names no level; using info", level))
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logger = logging.getLogger(name)
        logger.handlers[:] = []
        logger.propagate = True
    for name, quiet in _QUIET.items():
        logging.getLogger(name).setLevel(quiet)
    # A warning otherwise goes raw to stderr as two lines (location, source): make it a record.
    warnings.showwarning = _log_warning
    for problem, requested in problems:
        logging.getLogger("service.logs").warning(problem, extra={"requested": requested})


def _log_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    if file is not None:  # an explicit destination, as logging.captureWarnings honours it too
        file.write(warnings.formatwarning(message, category, filename, lineno, line))
        return
    logging.getLogger("py.warnings").warning(
        str(message), extra={"category": category.__name__, "where": f"{filename}:{lineno}"}
    )
