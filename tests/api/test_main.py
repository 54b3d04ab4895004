"""``python -m service`` end to end: first start on an empty store, and several workers."""

from __future__ import annotations

import http.client
import json
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import httpx
import pytest

from service.core.hand.roles import GRASP_TYPES
from service.store import db, repository
from tests.api.conftest import FAKE_BUILDER, KERNEL_TIMEOUT, wait_for
from tests.api.test_hot_swap import QUERY, free_port

ROOT = Path(__file__).resolve().parents[2]


class Server(NamedTuple):
    base: str  # http://127.0.0.1:<port>
    port: int
    pid: int  # the ``python -m service`` process


@contextmanager
def service(url: str, log: Path, **env: str) -> Iterator[Server]:
    port = free_port()
    environ = {
        **os.environ,
        "GRASP_DATABASE_URL": url,
        "GRASP_PORT": str(port),
        "GRASP_BUILD_COMMAND": json.dumps([sys.executable, FAKE_BUILDER]),
        "GRASP_TABLE_POLL_SECONDS": "0.1",
        "GRASP_SHIPPED_TABLES": "false",  # these tests are about builds
        "FAKE_BUILD_MODE": "succeed",
        "FAKE_BUILD_SECONDS": "1.0",
        "GRASP_BUILD_TYPES": "planar",  # the fake builder builds the mini planar set only
        **env,
    }
    with log.open("w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service"], cwd=ROOT, env=environ, stderr=err,
            start_new_session=True,
        )  # fmt: skip
    base = f"http://127.0.0.1:{port}"

    def listening() -> bool:
        return _get(base, "/healthz") == 200 or proc.poll() is not None

    try:
        # with GRASP_WORKERS > 1 the server compiles the kernels before it listens
        wait_for(listening, timeout=KERNEL_TIMEOUT)
        assert proc.poll() is None, log.read_text()
        yield Server(base, port, proc.pid)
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
    with service(fresh, log) as server:
        base = server.base
        assert _get(base, "/readyz") == 503
        wait_for(lambda: _get(base, "/readyz") == 200, timeout=90)
        r = httpx.post(f"{base}/grasp", json=QUERY)
        assert r.status_code == 200 and r.json()["table_version"] == 1
    lines = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    messages = {line["msg"] for line in lines}
    assert {"service started", "build started", "table set active"} <= messages


@pytest.mark.parametrize(
    ("loop", "http", "module"), [("auto", "auto", "uvloop"), ("asyncio", "h11", "asyncio")]
)
def test_the_production_http_stack_and_its_pure_python_fallback_serve(
    seeded_url: str, tmp_path: Path, loop: str, http: str, module: str
) -> None:
    log = tmp_path / "server.log"
    with service(seeded_url, log, GRASP_LOOP=loop, GRASP_HTTP=http) as server:
        wait_for(lambda: _get(server.base, "/readyz") == 200, timeout=120)
        r = httpx.post(f"{server.base}/grasp", json=QUERY)
        assert r.status_code == 200 and r.json()["valid"], r.text
    lines = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    (used,) = [line["loop"] for line in lines if line["msg"] == "event loop"]
    assert used.split(".")[0] == module, used


def _children(pid: int) -> list[int]:
    """The child processes of ``pid``, from Linux's /proc/<pid>/task/<tid>/children."""
    return [
        int(child)
        for task in Path(f"/proc/{pid}/task").iterdir()
        for child in (task / "children").read_text().split()
    ]


def _workers(pid: int) -> list[int]:
    """The uvicorn workers of the server ``pid``: its children started by multiprocessing's
    spawn (its other child, if any, is multiprocessing's resource tracker)."""
    return [
        child
        for child in _children(pid)
        if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes()
    ]


def _socket_inodes(pid: int) -> set[int]:
    """The inodes of the sockets process ``pid`` holds open."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[len("socket:[") : -1]))
    return inodes


def _accepted_inode(port: int, client_port: int) -> int:
    """The inode of the server's end of the loopback TCP connection from ``client_port``."""
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        local, remote = fields[1], fields[2]
        if int(local.split(":")[1], 16) == port and int(remote.split(":")[1], 16) == client_port:
            return int(fields[9])
    raise AssertionError(f"no connection from port {client_port} to {port} in /proc/net/tcp")


def _answering_process(server: Server, candidates: list[int]) -> int:
    """POST /grasp on a new connection; which of ``candidates`` holds the server's end of it
    (the process that accepted it, and answered: the connection stays open till it is read)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    try:
        conn.request("POST", "/grasp", json.dumps(QUERY), {"content-type": "application/json"})
        response = conn.getresponse()
        answer = json.loads(response.read())
        assert response.status == 200 and answer["valid"], answer
        assert conn.sock is not None
        inode = _accepted_inode(server.port, conn.sock.getsockname()[1])
        owners = [pid for pid in candidates if inode in _socket_inodes(pid)]
        assert len(owners) == 1, (owners, candidates)
        return owners[0]
    finally:
        conn.close()


def test_several_workers(seeded_url: str, tmp_path: Path) -> None:
    """GRASP_WORKERS=2: the server runs two worker processes, and both answer requests (each
    request's connection is held by one of them, found through /proc)."""
    with service(seeded_url, tmp_path / "server.log", GRASP_WORKERS="2") as server:
        wait_for(lambda: _get(server.base, "/readyz") == 200, timeout=120)
        workers = _workers(server.pid)
        assert len(workers) == 2, (workers, _children(server.pid))
        assert server.pid not in workers
        # The kernel hands each new connection to whichever worker accepts first, often the
        # same one many times over: ask until both have answered.
        answered: Counter[int] = Counter()
        deadline = time.monotonic() + 60
        while len(answered) < 2 and time.monotonic() < deadline:
            answered[_answering_process(server, [server.pid, *workers])] += 1
        assert set(answered) == set(workers), answered


def test_several_workers_on_an_empty_store_start_exactly_one_first_build(tmp_path: Path) -> None:
    fresh = f"sqlite:///{tmp_path / 'fresh' / 'grasp.db'}"
    with service(fresh, tmp_path / "server.log", GRASP_WORKERS="2") as server:
        wait_for(lambda: _get(server.base, "/readyz") == 200, timeout=120)
    engine = db.make_engine(fresh)
    with db.make_session_factory(engine)() as session:
        jobs = repository.recent_jobs(session, "allegro_right", 10)
    engine.dispose()
    assert [j.state for j in jobs] == ["succeeded"], [(j.state, j.error) for j in jobs]


def test_several_workers_on_an_empty_store_import_the_shipped_set_once(tmp_path: Path) -> None:
    """GRASP_WORKERS=2 with the shipped tables: the parent imports the default hand's sets
    before the workers start; both serve them, and nothing is built."""
    fresh = f"sqlite:///{tmp_path / 'fresh' / 'grasp.db'}"
    log = tmp_path / "server.log"
    with service(fresh, log, GRASP_WORKERS="2", GRASP_SHIPPED_TABLES="true") as server:
        wait_for(lambda: _get(server.base, "/readyz") == 200, timeout=120)
    engine = db.make_engine(fresh)
    with db.make_session_factory(engine)() as session:
        sets = repository.list_table_sets(session, "allegro_right")
        jobs = repository.recent_jobs(session, "allegro_right", 10)
    engine.dispose()
    # one set of each grasp type, each imported once
    kinds = sorted(s.grasp_type for s in sets)
    assert kinds == sorted(GRASP_TYPES), log.read_text()[-3000:]
    assert {(s.status, s.job_id) for s in sets} == {("ready", None)}
    assert jobs == []
    assert "imported the shipped table set" in log.read_text()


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
