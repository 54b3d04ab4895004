"""Record the OpenAPI answer examples: ``python -m service.api.record_examples DATABASE_URL``.

Runs the app on the store at ``DATABASE_URL`` (its default hand's table set active) and writes
the answers and error bodies it gives into :data:`service.api.examples.EXAMPLES_FILE`, which
the OpenAPI document quotes. A module of its own: it imports the app, and the app imports
:mod:`service.api.examples`, so the recorder cannot live there without an import cycle.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from importlib import resources
from typing import Any

from service.api.app import create_app
from service.api.examples import EXAMPLES_FILE, REQUESTS
from service.settings import Settings


def record(url: str) -> dict[str, Any]:
    """Answers and errors of the service on the store at ``url`` (its default hand active)."""
    from fastapi.testclient import TestClient  # needs httpx, a dev dependency

    app = create_app(Settings(database_url=url, build_on_start=False))
    errors: dict[str, Any] = {}
    with TestClient(app) as client:
        ask = client.post
        while ask("/grasp", json={"height": 0.05, "width": 0.06}).status_code == 503:
            time.sleep(0.5)
        answer = ask("/grasp", json=REQUESTS["GraspRequest"]["table"]["value"]).json()
        batch = ask("/grasp/batch", json=REQUESTS["GraspBatchRequest"]["three"]["value"]).json()
        for body in (
            {"height": -0.01, "width": 0.06},
            {"width": 0.06},
            {"height": 0.3, "width": 0.06},
            {"height": 0.2, "width": 0.2},
            {"height": 0.05, "width": 0.06, "hand": "shadow_hand"},
        ):
            r = ask("/grasp", json=body)
            errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
        r = ask("/grasp", content=b"{height: 1}", headers={"Content-Type": "application/json"})
        errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
    with tempfile.TemporaryDirectory() as empty:  # a store without tables: no_table
        app = create_app(
            Settings(
                database_url=f"sqlite:///{empty}/x.db", build_on_start=False, shipped_tables=False
            )
        )
        with TestClient(app) as client:
            r = client.post("/grasp", json={"height": 0.05, "width": 0.06})
            errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
    return {"answer": answer, "batch": batch, "errors": errors}


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m service.api.record_examples DATABASE_URL", file=sys.stderr)
        return 2
    target = resources.files("service.api").joinpath(EXAMPLES_FILE)
    with resources.as_file(target) as path:
        path.write_text(json.dumps(record(argv[0]), indent=1) + "\n")
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
