"""``/docs`` and ``/redoc`` work without internet: their assets come from the server itself.

Swagger UI and ReDoc build the page in the browser from ``/openapi.json``, so the HTML the
server sends proves little; a real (headless) Chromium shows whether the operations render and,
through its net log, every request the page made. The browser tests skip without Chromium: set
``GRASP_TEST_CHROMIUM`` or put ``chromium`` on PATH (``scripts/ensure-chromium.sh`` installs
Debian's as root). Non-local host names do not resolve in that browser, as offline.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.docs import CONTENT_SECURITY_POLICY, STATIC_DIR
from tests.api.browser import chromium, live_server
from tests.api.conftest import make_settings, sqlite_url

__all__ = ["chromium"]  # a fixture: pytest finds it by name in this module

LOCAL_HOSTS = {"127.0.0.1", "localhost"}
IGNORED_SCHEMES = {"data", "blob", "about", "chrome"}
BROWSER_TIMEOUT = 60.0  # s
# ReDoc's sidebar always asks cdn.redoc.ly for its logo; the pages' CSP blocks it.
REDOC_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"


# --- the server ---------------------------------------------------------------------------


def service_app(tmp_path: Path) -> FastAPI:
    """The real app on a fresh SQLite store (migrated at start; /docs needs no table)."""
    settings = make_settings(sqlite_url(tmp_path / "grasp.db"), kernel_wait_seconds=0.0)
    return create_app(settings)


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, FastAPI]]:
    app = service_app(tmp_path_factory.mktemp("docs-server"))
    with live_server(app) as base:
        yield base, app


# --- the browser --------------------------------------------------------------------------


@dataclass
class Rendered:
    dom: str
    page_urls: set[str]  # what the page requested (from the net log)
    browser_urls: set[str]  # what Chromium requested on its own (update checks, sign-in, ...)
    blocked: list[str]  # the Content-Security-Policy violations it logged

    def external(self) -> set[str]:
        return {url for url in self.page_urls if not is_local(url)}


def is_local(url: str) -> bool:
    parts = urlsplit(url)
    return parts.scheme in IGNORED_SCHEMES or parts.hostname in LOCAL_HOSTS


def render(chromium: str, url: str, workdir: Path) -> Rendered:
    """Load ``url`` in headless Chromium; the DOM once the page settled, and its requests."""
    workdir.mkdir(parents=True, exist_ok=True)
    netlog = workdir / "net.json"
    command = [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        f"--user-data-dir={workdir / 'profile'}",
        "--virtual-time-budget=10000",
        f"--log-net-log={netlog}",
        "--enable-logging=stderr",
        "--v=0",
        "--dump-dom",
        url,
    ]
    proc = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        dom, log = proc.communicate(timeout=BROWSER_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"Chromium did not finish {url} within {BROWSER_TIMEOUT} s")
    assert proc.returncode == 0, f"Chromium exited {proc.returncode}:\n{log[-3000:]}"
    page_urls, browser_urls = split_requests(json.loads(netlog.read_text()), url)
    blocked = [line for line in log.splitlines() if "Content Security Policy" in line]
    return Rendered(dom, page_urls, browser_urls, blocked)


def split_requests(netlog: dict[str, Any], page_url: str) -> tuple[set[str], set[str]]:
    """Every URL in the net log, split into the page's and the browser's own.

    A request is the browser's own when Chromium started it with no initiating origin and not
    as a frame navigation (the page loads URLs with the page's origin as initiator); every
    other URL-bearing event (connections, preconnects, ...) counts as the page's unless it is
    for a host the browser contacted on its own.
    """
    start_job = netlog["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    origin = "{0.scheme}://{0.netloc}".format(urlsplit(page_url))
    page: set[str] = set()
    browser: set[str] = set()
    other: set[str] = set()
    for event in netlog["events"]:
        params = event.get("params") or {}
        url = params.get("url")
        if not isinstance(url, str):
            continue
        if event["type"] != start_job:
            other.add(url)
        elif params.get("initiator") == origin or params.get("request_type") in (
            "main frame",
            "sub frame",
        ):
            page.add(url)
        else:
            browser.add(url)
    browser_hosts = {urlsplit(url).hostname for url in browser}
    page |= {url for url in other if urlsplit(url).hostname not in browser_hosts}
    return page, browser


# --- in the browser -----------------------------------------------------------------------


def operations(app: FastAPI) -> list[tuple[str, str]]:
    """(path, operationId) of every documented operation."""
    schema = app.openapi()
    return [
        (path, op["operationId"]) for path, ops in schema["paths"].items() for op in ops.values()
    ]


def test_swagger_ui_renders_the_operations_from_local_assets(
    chromium: str, service: tuple[str, FastAPI], tmp_path: Path
) -> None:
    base, app = service
    page = render(chromium, f"{base}/docs", tmp_path)
    paths = {path for path, _ in operations(app)}
    assert {"/grasp", "/grasp/batch"} <= paths
    assert 'class="opblock ' in page.dom
    rendered = set(re.findall(r'class="opblock-summary-path" data-path="([^"]+)"', page.dom))
    assert rendered == paths, "operations missing from Swagger UI"
    assert "Failed to load API definition" not in page.dom
    # Sanity of the net log's split: the page's own requests are there.
    assert f"{base}/openapi.json" in page.page_urls
    assert f"{base}/static/docs/swagger-ui/swagger-ui-bundle.js" in page.page_urls
    assert page.external() == set(), "Swagger UI requested URLs outside the server"
    assert page.blocked == [], "Swagger UI tried to load something its CSP blocks"


def test_redoc_renders_the_operations_from_local_assets(
    chromium: str, service: tuple[str, FastAPI], tmp_path: Path
) -> None:
    base, app = service
    page = render(chromium, f"{base}/redoc", tmp_path)
    for _, operation_id in operations(app):
        assert f'id="operation/{operation_id}"' in page.dom, f"{operation_id} missing from ReDoc"
    assert f"{base}/static/docs/redoc/redoc.standalone.js" in page.page_urls
    assert page.external() == set(), "ReDoc requested URLs outside the server"
    unexpected = [line for line in page.blocked if REDOC_LOGO not in line]
    assert unexpected == [], "ReDoc tried to load something its CSP blocks"


def test_the_net_log_check_catches_fastapis_cdn_page(chromium: str, tmp_path: Path) -> None:
    """The check above can fail: FastAPI's own /docs loads Swagger UI from a CDN."""
    app = FastAPI()

    @app.get("/ping")
    def ping() -> str:
        return "pong"

    with live_server(app) as base:
        page = render(chromium, f"{base}/docs", tmp_path)
    # Swagger UI's script and CSS (the favicon from fastapi.tiangolo.com may come too late).
    assert "cdn.jsdelivr.net" in {urlsplit(url).hostname for url in page.external()}
    assert 'class="opblock ' not in page.dom  # nothing renders offline


# --- over plain HTTP ----------------------------------------------------------------------

CONTENT_TYPES = {".js": "javascript", ".css": "text/css", ".png": "image/png"}


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    # No lifespan: the pages and their assets need no store.
    yield TestClient(service_app(tmp_path_factory.mktemp("docs-http")))


def asset_urls(html: str) -> list[str]:
    return re.findall(r'<(?:script|link)\b[^>]*?\b(?:src|href)="([^"]*)"', html)


@pytest.mark.parametrize(
    ("page", "expected"),
    [
        ("/docs", {"swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png"}),
        ("/redoc", {"redoc.standalone.js", "favicon-32x32.png"}),
    ],
)
def test_pages_reference_only_local_assets(http: TestClient, page: str, expected: set[str]) -> None:
    response = http.get(page)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    assert response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
    html = response.text
    assert "https://" not in html and "http://" not in html
    assets = asset_urls(html)
    assert {Path(url).name for url in assets} == expected
    for url in assets:
        assert url.startswith("/static/docs/"), url
        answer = http.get(url)
        assert answer.status_code == 200, url
        assert CONTENT_TYPES[Path(url).suffix] in answer.headers["content-type"], url
        vendored = STATIC_DIR / url.removeprefix("/static/docs/")
        assert answer.content == vendored.read_bytes(), url


def test_swagger_ui_uses_no_online_validator(http: TestClient) -> None:
    assert '"validatorUrl": null' in http.get("/docs").text


def test_oauth2_redirect_page(http: TestClient) -> None:
    response = http.get("/docs/oauth2-redirect")
    assert response.status_code == 200
    assert "oauth2" in response.text.lower()


def test_pages_respect_the_proxy_prefix(tmp_path: Path) -> None:
    client = TestClient(service_app(tmp_path), root_path="/grasp-api")
    html = client.get("/docs").text
    assert "url: '/grasp-api/openapi.json'" in html
    assert "'/grasp-api/docs/oauth2-redirect'" in html
    assets = asset_urls(html) + asset_urls(client.get("/redoc").text)
    assert assets and all(url.startswith("/grasp-api/static/docs/") for url in assets)
    assert 'spec-url="/grasp-api/openapi.json"' in client.get("/redoc").text


def test_static_files_are_the_vendored_ones() -> None:
    """The licences ship next to the bundles (package data, see pyproject.toml)."""
    for name in ("swagger-ui/LICENSE", "swagger-ui/NOTICE", "redoc/LICENSE", "README.md"):
        assert (STATIC_DIR / name).is_file(), name
