"""What the browser tests share: a live uvicorn server in a thread, and Debian's Chromium.

The browser tests skip without Chromium: set ``GRASP_TEST_CHROMIUM`` or put ``chromium`` on
PATH (``scripts/ensure-chromium.sh`` installs Debian's as root).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator

import pytest
import uvicorn
from fastapi import FastAPI


@contextlib.contextmanager
def live_server(app: FastAPI) -> Iterator[str]:
    """Serve ``app`` with uvicorn on a free loopback port in a thread; yield its base URL."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 60
        while not server.started:
            assert thread.is_alive(), "the server stopped while starting"
            assert time.monotonic() < deadline, "the server did not start within 60 s"
            time.sleep(0.02)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()


@pytest.fixture(scope="session")
def chromium() -> str:
    configured = os.environ.get("GRASP_TEST_CHROMIUM")
    if configured:
        path = shutil.which(configured)
        if path is None:
            pytest.fail(f"GRASP_TEST_CHROMIUM={configured!r} is not an executable")
        return path
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(
        "no Chromium: set GRASP_TEST_CHROMIUM or install one (scripts/ensure-chromium.sh "
        "installs Debian's chromium as root)"
    )
