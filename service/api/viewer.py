"""``GET /viewer``: the grasp viewer, a static page served by the service itself.

The page (``static/viewer``: ``index.html``, ``viewer.js``, ``viewer.css``) draws with three.js,
vendored with its licence (``static/viewer/README.md``), and does no kinematics of its own: it
asks the public API for everything it draws (``GET /hands``, ``GET /hands/{name}``,
``POST /grasp``, ``POST /hands/{name}/forward_kinematics``, ``GET /tables/{version}/map``).
Its URLs are relative, so it works under a proxy prefix (``root_path``) unchanged. Its
Content-Security-Policy lets it load nothing from elsewhere; the one inline script, the import
map that names three.js's modules, is allowed by its hash.
"""

from __future__ import annotations

import base64
import hashlib
import re
from functools import cache
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

VIEWER_DIR = Path(__file__).with_name("static") / "viewer"
VIEWER_URL = "/viewer"
STATIC_URL = "/static/viewer"
_IMPORT_MAP = re.compile(r'<script type="importmap">(.*?)</script>', re.DOTALL)


def content_security_policy(html: str) -> str:
    """The page's policy: everything from this origin, the import map by its SHA-256."""
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(m.encode()).digest()).decode() + "'"
        for m in _IMPORT_MAP.findall(html)
    )
    return "; ".join(
        (
            "default-src 'self'",
            f"script-src 'self' {hashes}".rstrip(),
            "style-src 'self'",
            "img-src 'self' data: blob:",
            "object-src 'none'",
            "base-uri 'self'",
            "frame-ancestors 'self'",
        )
    )


@cache
def _page() -> tuple[str, str]:
    html = (VIEWER_DIR / "index.html").read_text(encoding="utf-8")
    return html, content_security_policy(html)


def install_viewer(app: FastAPI) -> None:
    """Add ``/viewer`` and its assets under ``/static/viewer`` to ``app``."""
    app.mount(STATIC_URL, StaticFiles(directory=VIEWER_DIR), name="viewer-static")

    async def viewer() -> HTMLResponse:
        html, policy = _page()
        return HTMLResponse(html, headers={"Content-Security-Policy": policy})

    # a FastAPI route (not Starlette's add_route): the metrics label it by its path
    app.get(VIEWER_URL, include_in_schema=False)(viewer)
