"""compose.yaml: two replicas of the image on one PostgreSQL server serve the same table set.

Runs the repository's compose.yaml as it is with `docker compose` (Docker) or podman-compose (the
dev extra's, with podman), on the image the container tests build. The PostgreSQL image is
GRASP_POSTGRES_IMAGE when set, else a local stand-in built from tests/container/postgres/
(Debian's postgresql on the same base as the service's image), since no image registry may be
reachable; it keeps the official image's interface, so compose.yaml is the same either way.
Skips where no engine can run or no compose tool is installed.
"""

from __future__ import annotations

import json
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path
from typing import Any

import pytest

from service.core.hand.roles import DEFAULT_ORDER
from service.settings import Settings

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[1]
COMPOSE_FILE = REPO_ROOT / "compose.yaml"
READY_TIMEOUT_S = 900.0  # generous: a first start imports the shipped sets, or builds them
DB_TIMEOUT_S = 120.0
DEFAULT_HAND = Settings.model_fields["default_hand"].default


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _one_set_per_type(tables: list[dict[str, Any]]) -> bool:
    """The store holds the default hand's shipped set of each grasp type once, and no other:
    nothing was built or imported twice."""
    kinds = sorted((t["hand"], t["grasp_type"], t["status"]) for t in tables)
    return kinds == sorted((DEFAULT_HAND, kind, "ready") for kind in DEFAULT_ORDER)


def _http(method: str, url: str, body: dict[str, Any] | None = None) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode(errors="replace")


def _compose_command(engine: Any) -> list[str]:
    if engine.name == "docker":
        proc = subprocess.run(["docker", "compose", "version"], capture_output=True, check=False)
        if proc.returncode != 0:
            pytest.skip("docker has no compose plugin (`docker compose version` fails)")
        return ["docker", "compose"]
    beside_python = Path(sys.executable).with_name("podman-compose")
    tool = str(beside_python) if beside_python.exists() else shutil.which("podman-compose")
    if tool is None:
        pytest.skip("podman-compose not installed (it is in the dev extra)")
    return [tool]


@pytest.mark.container
def test_compose_two_replicas_share_one_postgres_store(
    engine: Any, image: str, postgres_image: str
) -> None:
    compose = _compose_command(engine)
    project = f"grasp-compose-test-{uuid.uuid4().hex[:8]}"
    ports = [_free_port(), _free_port()]
    env = {
        **engine.environ(),
        "GRASP_IMAGE": image,
        "GRASP_POSTGRES_IMAGE": postgres_image,
        "GRASP_DB_PASSWORD": secrets.token_hex(8),
        "GRASP_PORT_1": str(ports[0]),
        "GRASP_PORT_2": str(ports[1]),
        "GRASP_BUILD_RESOLUTION": "0.01",  # a small default build: the test is about sharing
    }

    def run(*args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess:
        proc = subprocess.run(
            [*compose, "-f", str(COMPOSE_FILE), "-p", project, *args],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
        if check:
            assert proc.returncode == 0, f"{args}: {proc.stdout[-3000:]}{proc.stderr[-3000:]}"
        return proc

    def logs() -> str:
        proc = run("logs", "--tail", "60", check=False)
        return (proc.stdout + proc.stderr)[-8000:]

    try:
        # The database first, until it accepts connections: podman before 4.6 cannot wait for
        # its health check (compose.yaml's replicas restart on failure there instead).
        run("up", "-d", "--no-build", "db")
        deadline = time.monotonic() + DB_TIMEOUT_S
        while run(
            "exec", "-T", "db", "pg_isready", "-U", "grasp", "-d", "grasp", check=False
        ).returncode:
            assert time.monotonic() < deadline, f"PostgreSQL not ready:\n{logs()}"
            time.sleep(2)
        start = time.monotonic()
        run("up", "-d", "--no-build")
        urls = [f"http://127.0.0.1:{port}" for port in ports]
        waiting = set(urls)
        while waiting:
            assert time.monotonic() - start < READY_TIMEOUT_S, f"not ready: {waiting}\n{logs()}"
            for url in sorted(waiting):
                try:
                    if _http("GET", url + "/readyz")[0] == 200:
                        waiting.discard(url)
                except OSError:  # not listening yet, or restarting
                    pass
            time.sleep(2)
        print(f"both replicas ready after {time.monotonic() - start:.1f} s")

        versions = []
        for url in urls:
            status, answer = _http("POST", url + "/grasp", {"height": 0.05, "width": 0.06})
            assert status == 200, (url, status, answer)
            versions.append(answer["table_version"])
            status, tables = _http("GET", url + "/tables")
            assert status == 200 and _one_set_per_type(tables), f"{url}: not one store: {tables}"
        assert versions[0] == versions[1] is not None, versions
    finally:
        run("down", "-v", "-t", "20", check=False, timeout=300)
