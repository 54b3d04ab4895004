"""Heavy requests run beside light ones: the event loop answers while a batch is solved.

Not a timing assertion: the bounds are relative to the batch's own duration, and generous.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.core.table.grasp_table import GraspTable
from tests.api.conftest import make_settings, serve


def _batch(mini_table: GraspTable, n: int) -> dict[str, Any]:
    (h0, h1, _), (w0, w1, _) = mini_table.grid["height"], mini_table.grid["width"]
    rng = np.random.default_rng(5)
    h = rng.uniform(h0, h1, n)
    w = rng.uniform(w0, w1, n)
    return {"items": [{"height": float(a), "width": float(b)} for a, b in zip(h, w, strict=True)]}


def _during_batch(client: TestClient, body: dict[str, Any], light: Any) -> tuple[float, list]:
    """Send ``body`` to /grasp/batch on a thread; call ``light()`` until it is answered.
    Returns the batch's duration and [(start, end, status)] of every light call."""
    done = threading.Event()
    span: dict[str, float] = {}

    answer: list[Any] = []

    def heavy() -> None:
        try:
            span["start"] = time.perf_counter()
            answer.append(client.post("/grasp/batch", json=body))
            span["end"] = time.perf_counter()
        finally:
            done.set()

    thread = threading.Thread(target=heavy)
    thread.start()
    calls = []
    deadline = time.monotonic() + 120
    while not done.is_set() and time.monotonic() < deadline:
        start = time.perf_counter()
        status = light()
        calls.append((start, time.perf_counter(), status))
    thread.join(timeout=120)
    assert answer and answer[0].status_code == 200, answer and answer[0].text[:300]
    inside = [c for c in calls if span["start"] < c[0] and c[1] < span["end"]]
    return span["end"] - span["start"], inside


@pytest.mark.parametrize("light", ["healthz", "table"])
def test_loop_answers_while_a_large_batch_runs(
    seeded_url: str, mini_table: GraspTable, light: str
) -> None:
    body = _batch(mini_table, 10_000)
    with serve(make_settings(seeded_url, batch_limit=10_000)) as client:
        if light == "healthz":

            def call() -> int:
                return client.get("/healthz").status_code
        else:
            size = {"height": 0.03, "width": 0.04}

            def call() -> int:
                return client.post("/grasp", json=size).status_code

        assert call() == 200
        seconds, inside = _during_batch(client, body, call)
    print(light, seconds, len(inside), max(e - s for s, e, _ in inside) if inside else None)
    # Blocked loop: no light request would start and end while the batch runs.
    assert len(inside) >= 5, (seconds, len(inside))
    assert {status for *_, status in inside} == {200}
    slowest = max(end - start for start, end, _ in inside)
    assert slowest < seconds / 3, (slowest, seconds)
