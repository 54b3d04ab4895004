"""``python -m service`` end to end: first start on an empty store, and several workers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

from service.store import db, repository
from tests.api.conftest import FAKE_BUILDER, wait_for
from tests.api.test_hot_swap import QUERY, free_port

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def service(url: str, log: Path, **env: str) -> Iterator[str]:
    port = free_port()
    environ = {
        **os.environ,
        "GRASP_DATABASE_URL": url,
        "GRASP_PORT": str(port),
        "GRASP_BUILD_COMMAND": json.dumps([sys.executable, FAKE_BUILDER]),
        "GRASP_TABLE_POLL_SECONDS": "0.1",
        "FAKE_BUILD_MODE": "succeed",
        "FAKE_BUILD_SECONDS": "1.0",
        **env,
    }
    with log.open("w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], cwd=ROOT, env=environ, stderr=err,
            start_new_session=True,
        )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: _get(base, "/healthz") == 200 or proc.poll() is not None, timeout=60)
        assert proc.poll() is None, log.read_text()
        yield base
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _get(base: str, path: str) -> int | None:
    try:
        return httpx.get(base + path, timeout=5).status_code
    except httpx.HTTPError:
        return None


def test_first_start_migrates_builds_and_serves(empty_url: str, tmp_path: Path) -> None:
    fresh = f"sqlite:///{tmp_path / 'fresh' / 'grasp.db'}"  # not even migrated
    log = tmp_path / "server.log"
    with service(fresh, log) as base:
        assert _get(base, "/readyz") == 503
        wait_for(lambda: _get(base, "/readyz") == 200, timeout=90)
        r = httpx.post(f"{base}/grasp", json=QUERY)
        assert r.status_code == 200 and r.json()["table_version"] == 1
    lines = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    messages = {line["msg"] for line in lines}
    assert {"service started", "build started", "table set active"} <= messages


def test_several_workers(seeded_url: str, tmp_path: Path) -> None:
    with service(seeded_url, tmp_path / "server.log", GRASP_WORKERS="2") as base:
        wait_for(lambda: _get(base, "/readyz") == 200, timeout=60)
        for _ in range(10):
            r = httpx.post(f"{base}/grasp", json=QUERY)
            assert r.status_code == 200


def test_several_workers_on_an_empty_store_start_exactly_one_first_build(tmp_path: Path) -> None:
    fresh = f"sqlite:///{tmp_path / 'fresh' / 'grasp.db'}"
    with service(fresh, tmp_path / "server.log", GRASP_WORKERS="2") as base:
        wait_for(lambda: _get(base, "/readyz") == 200, timeout=120)
    engine = db.make_engine(fresh)
    with db.make_session_factory(engine)() as session:
        jobs = repository.recent_jobs(session, "allegro_right", 10)
    engine.dispose()
    assert [j.state for j in jobs] == ["succeeded"], [(j.state, j.error) for j in jobs]


def test_no_kernel_is_compiled_or_loaded_after_ready(seeded_url: str) -> None:
    """In a fresh process: once /readyz says ready, table, refined, batch, optimal and box
    queries make numba neither compile nor load anything."""
    probe = Path(__file__).with_name("kernel_probe.py")
    out = subprocess.run(
        [sys.executable, str(probe), seeded_url], cwd=ROOT, capture_output=True, text=True,
        timeout=900, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["statuses"] == [200] * len(result["statuses"]), result
    assert result["loads"] == 0 and not result["metric_counted"], result
