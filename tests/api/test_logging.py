"""One log format for the server and the builder it starts: the formatters, what
``configure_logging`` routes through them, and no traceback for an expected 4xx."""

from __future__ import annotations

import io
import json
import logging
import os
import re
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from service.api.errors import ApiError, install_handlers
from service.api.jobs import BuildRunner
from service.logs import JsonFormatter, PlainFormatter, configure_logging
from tests.api.conftest import make_settings, wait_for
from tests.api.test_hot_swap import free_port

ROOT = Path(__file__).resolve().parents[2]
PLAIN_TS = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z ")


def _record(msg: str = "build %s", *args: object, **extra: object) -> logging.LogRecord:
    record = logging.LogRecord("service.jobs", logging.INFO, __file__, 1, msg, args, None)
    record.created = 1797439200.125  # 2026-12-16T16:40:00.125Z (exact in binary)
    record.__dict__.update(extra)
    return record


def _failed(record: logging.LogRecord) -> logging.LogRecord:
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        record.exc_info = sys.exc_info()
    return record


def test_json_lines_carry_the_extra_fields_and_the_traceback_inside() -> None:
    line = JsonFormatter().format(_record("build %s", "x", job="abc", stats={"n": 3}))
    assert json.loads(line) == {
        "ts": "2026-12-16T16:40:00.125Z",
        "level": "info",
        "logger": "service.jobs",
        "msg": "build x",
        "job": "abc",
        "stats": {"n": 3},
    }
    failed = JsonFormatter().format(_failed(_record()))
    assert "\n" not in failed and "RuntimeError: boom" in json.loads(failed)["exc"]


def test_plain_lines_for_people() -> None:
    fields = {"job": "abc", "reason": "stopped by SIGTERM", "progress": 0.5, "none": None}
    assert PlainFormatter().format(_record("build\ncancelled", **fields)) == (
        "2026-12-16T16:40:00.125Z info service.jobs build cancelled "
        'job=abc reason="stopped by SIGTERM" progress=0.5 none=null'
    )
    short, long = {"n": 1}, {"numbers": list(range(50))}
    line = PlainFormatter().format(_record("x", short=short, long=long))
    assert line.endswith('x short={"n":1} long=…')
    first, *rest = PlainFormatter().format(_failed(_record("failed"))).splitlines()
    assert first == "2026-12-16T16:40:00.125Z info service.jobs failed"
    assert rest and all(row.startswith("    ") for row in rest) and "boom" in rest[-1]


@pytest.fixture
def log_stream() -> Iterator[io.StringIO]:
    """What ``configure_logging`` writes, with the process's logging restored after."""
    root = logging.getLogger()
    handlers, level, show = root.handlers[:], root.level, warnings.showwarning
    stream = io.StringIO()
    try:
        yield stream
    finally:
        root.handlers[:] = handlers
        root.setLevel(level)
        warnings.showwarning = show


def test_the_format_comes_from_the_environment_when_not_given(
    log_stream: io.StringIO, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("GRASP_LOG_FORMAT", "plain")
    configure_logging("info", stream=log_stream)  # as service.api.app calls it
    logging.getLogger("service").info("hello", extra={"n": 1})
    assert PLAIN_TS.match(log_stream.getvalue()) and log_stream.getvalue().endswith(" n=1\n")
    monkeypatch.setenv("GRASP_LOG_FORMAT", "yaml")
    configure_logging(stream=log_stream)
    (said,) = [json.loads(line) for line in log_stream.getvalue().splitlines()[1:]]
    assert said["level"] == "warning" and said["requested"] == "yaml"


def test_warnings_and_uvicorn_come_out_as_records(log_stream: io.StringIO) -> None:
    configure_logging("info", "json", stream=log_stream)
    warnings.warn_explicit("old API", DeprecationWarning, "lib.py", 7)
    # A warning: a uvicorn started in-process earlier (log_level="warning") leaves its level.
    logging.getLogger("uvicorn.error").warning("Invalid HTTP request received.")
    logging.getLogger("alembic.runtime.plugins").info("setup plugin alembic.autogenerate.x")
    records = [json.loads(line) for line in log_stream.getvalue().splitlines()]
    assert [(r["logger"], r["msg"]) for r in records] == [
        ("py.warnings", "old API"),
        ("uvicorn.error", "Invalid HTTP request received."),
    ]
    assert records[0]["category"] == "DeprecationWarning" and records[0]["where"] == "lib.py:7"


def test_an_exception_logged_again_keeps_one_traceback(log_stream: io.StringIO) -> None:
    configure_logging("info", "json", stream=log_stream)
    try:
        raise RuntimeError("boom")
    except RuntimeError as exc:
        logging.getLogger("service.api").error("unhandled error", exc_info=exc)
        logging.getLogger("uvicorn.error").error("Exception in ASGI application\n", exc_info=exc)
    ours, uvicorns = (json.loads(line) for line in log_stream.getvalue().splitlines())
    assert "RuntimeError: boom" in ours["exc"]
    assert uvicorns["msg"] == "Exception in ASGI application" and "exc" not in uvicorns


def test_an_expected_4xx_logs_no_traceback_and_a_500_logs_one(
    log_stream: io.StringIO,
) -> None:
    configure_logging("warning", "json", stream=log_stream)  # not the test client's requests
    app = FastAPI()
    install_handlers(app)

    @app.get("/refused")
    def refused() -> None:
        raise ApiError(422, "invalid_value", "width must be > 0")

    @app.get("/typed")
    def typed(width: float) -> float:
        return width

    @app.get("/bug")
    def bug() -> None:
        raise RuntimeError("a bug")

    client = TestClient(app, raise_server_exceptions=False)
    assert client.get("/refused").status_code == 422
    assert client.get("/typed", params={"width": "wide"}).status_code == 422
    assert client.get("/nowhere").status_code == 404
    assert log_stream.getvalue() == ""
    assert client.get("/bug").status_code == 500
    (record,) = [json.loads(line) for line in log_stream.getvalue().splitlines()]
    assert record["msg"] == "unhandled error" and "RuntimeError: a bug" in record["exc"]


def test_the_builder_gets_the_servers_log_settings_even_when_given_in_code(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("GRASP_LOG_FORMAT", raising=False)
    settings = make_settings("sqlite://", log_format="plain", log_level="debug")
    env = BuildRunner(settings, factory=None, metrics=None).environment()  # type: ignore[arg-type]
    assert (env["GRASP_LOG_FORMAT"], env["GRASP_LOG_LEVEL"]) == ("plain", "debug")


def test_the_server_and_its_builder_log_one_format(tmp_path: Path) -> None:
    """``python -m service`` on an empty store runs the real builder on a 10 mm grid: every
    line on its stderr is a JSON record, the builder's progress among them; stdout stays
    empty."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRASP_")}
    env |= {
        "GRASP_DATABASE_URL": f"sqlite:///{tmp_path / 'grasp.db'}",
        "GRASP_PORT": str(port),
        "GRASP_BUILD_RESOLUTION": "0.01",
        "GRASP_BUILD_WORKERS": "1",
        "GRASP_SHIPPED_TABLES": "false",  # the builder's log is the point
        "GRASP_TABLE_POLL_SECONDS": "0.1",
    }
    out, err = tmp_path / "server.out", tmp_path / "server.err"
    with out.open("w") as stdout, err.open("w") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], cwd=ROOT, env=env, stdout=stdout, stderr=stderr,
            start_new_session=True,
        )  # fmt: skip
    try:
        wait_for(lambda: _ready(port) or proc.poll() is not None, timeout=120)
        assert proc.poll() is None, err.read_text()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    assert out.read_text() == ""
    records = [json.loads(line) for line in err.read_text().splitlines()]
    by_logger = {r["logger"] for r in records}
    assert {"service", "service.jobs", "offline.build", "uvicorn.error"} <= by_logger
    assert any(r["msg"] == "build progress" for r in records)
    assert sum("timings" in r for r in records) == 1
    assert not any("setup plugin" in r["msg"] for r in records)


def _ready(port: int) -> bool:
    try:
        return httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=5).status_code == 200
    except httpx.HTTPError:
        return False
