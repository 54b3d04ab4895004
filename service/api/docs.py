"""``/docs`` (Swagger UI) and ``/redoc`` (ReDoc) served without internet.

FastAPI's own pages load their JavaScript, CSS and favicon from a CDN (and ReDoc its fonts from
Google Fonts), so without internet they render blank. Here the same pages, built by FastAPI's
``get_*_html`` helpers, point at copies vendored in ``static/docs`` (versions, licences and how
to update them: ``static/docs/README.md``), served under :data:`STATIC_URL`. Swagger UI's
online validator badge (an image from validator.swagger.io) is switched off, and both pages
carry a Content-Security-Policy that lets them load nothing from elsewhere: ReDoc's sidebar
always asks for its logo from cdn.redoc.ly, which the policy blocks (the image hides itself).

The app must be created with ``docs_url=None, redoc_url=None``; then ``install_docs(app)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

STATIC_DIR = Path(__file__).with_name("static") / "docs"
STATIC_URL = "/static/docs"
DOCS_URL = "/docs"
REDOC_URL = "/redoc"

SWAGGER_JS = "swagger-ui/swagger-ui-bundle.js"
SWAGGER_CSS = "swagger-ui/swagger-ui.css"
REDOC_JS = "redoc/redoc.standalone.js"
FAVICON = "swagger-ui/favicon-32x32.png"

# validatorUrl None: no badge image fetched from validator.swagger.io for a public spec URL.
SWAGGER_UI_PARAMETERS: dict[str, Any] = {"validatorUrl": None}

# Everything from this origin only. Inline script: Swagger UI's start-up call; inline style:
# ReDoc's page style and its styled-components; data: images: Swagger UI's CSS icons; blob:
# workers: ReDoc's search index.
CONTENT_SECURITY_POLICY = "; ".join(
    (
        "default-src 'self'",
        "script-src 'self' 'unsafe-inline'",
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data:",
        "worker-src 'self' blob:",
        "object-src 'none'",
        "base-uri 'self'",
    )
)


def _root_path(request: Request) -> str:
    """The proxy prefix the app is served under, as FastAPI's own docs routes read it."""
    root_path: str = request.scope.get("root_path", "")
    return root_path.rstrip("/")


def _local_only(response: HTMLResponse) -> HTMLResponse:
    response.headers["Content-Security-Policy"] = CONTENT_SECURITY_POLICY
    return response


def install_docs(app: FastAPI) -> None:
    """Add ``/docs``, its OAuth2 redirect page, ``/redoc`` and their local assets to ``app``."""
    if app.docs_url is not None or app.redoc_url is not None:
        raise ValueError(
            "create the app with docs_url=None, redoc_url=None: FastAPI's own CDN-loading "
            "docs routes would shadow these"
        )
    openapi_url = app.openapi_url
    if openapi_url is None:
        return  # no schema, nothing to document
    oauth2_redirect_url = app.swagger_ui_oauth2_redirect_url
    swagger_ui_parameters = {**SWAGGER_UI_PARAMETERS, **(app.swagger_ui_parameters or {})}

    app.mount(STATIC_URL, StaticFiles(directory=STATIC_DIR), name="docs-static")

    async def swagger_ui_html(request: Request) -> HTMLResponse:
        root = _root_path(request)
        static = root + STATIC_URL
        html = get_swagger_ui_html(
            openapi_url=root + openapi_url,
            title=f"{app.title} - Swagger UI",
            swagger_js_url=f"{static}/{SWAGGER_JS}",
            swagger_css_url=f"{static}/{SWAGGER_CSS}",
            swagger_favicon_url=f"{static}/{FAVICON}",
            oauth2_redirect_url=root + oauth2_redirect_url if oauth2_redirect_url else None,
            init_oauth=app.swagger_ui_init_oauth,
            swagger_ui_parameters=swagger_ui_parameters,
        )
        return _local_only(html)

    async def redoc_html(request: Request) -> HTMLResponse:
        root = _root_path(request)
        static = root + STATIC_URL
        html = get_redoc_html(
            openapi_url=root + openapi_url,
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{static}/{REDOC_JS}",
            redoc_favicon_url=f"{static}/{FAVICON}",
            with_google_fonts=False,
        )
        return _local_only(html)

    async def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    # FastAPI routes (not Starlette's add_route): the metrics label them by their path.
    app.get(DOCS_URL, include_in_schema=False)(swagger_ui_html)
    if oauth2_redirect_url:
        app.get(oauth2_redirect_url, include_in_schema=False)(swagger_ui_redirect)
    app.get(REDOC_URL, include_in_schema=False)(redoc_html)
