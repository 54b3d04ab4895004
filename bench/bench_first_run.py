"""Time to ready of the README's run command, as a newcomer meets it, and for a restart.

Each run clones this repository's HEAD into a new folder (so no .venv, no database and no
compiled-kernel cache), runs ``scripts/serve.sh`` there with an empty ``NUMBA_CACHE_DIR`` and
no other help, and waits for ``GET /readyz`` to answer 200; then it stops the server (SIGTERM)
and starts it again in the same folder (the restart: no install, kernels cached, table set
stored). Nothing but the clock is measured; pip may use its own download cache.

    .venv/bin/python bench/bench_first_run.py [--runs 3] [--timeout 1800]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import perf_record

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get(url: str) -> tuple[int | None, dict[str, object] | None]:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")
    except (OSError, ValueError):
        return None, None


def serve_until_ready(folder: Path, cache: Path, timeout: float) -> dict[str, object]:
    """Start scripts/serve.sh in ``folder``; seconds to /healthz and to /readyz, then stop."""
    port = _free_port()
    env = {**os.environ, "GRASP_PORT": str(port), "NUMBA_CACHE_DIR": str(cache)}
    env.pop("GRASP_DATABASE_URL", None)
    log = (folder / f"serve-{time.time_ns()}.log").open("w")
    start = time.monotonic()
    proc = subprocess.Popen(
        ["scripts/serve.sh"], cwd=folder, env=env, stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    alive = ready = None
    last: object = None
    try:
        while time.monotonic() - start < timeout and proc.poll() is None:
            status, body = _get(base + "/readyz")
            if status is not None and alive is None:
                alive = time.monotonic() - start
            if status == 200:
                ready = time.monotonic() - start
                break
            last = body
            time.sleep(0.5)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
        log.close()
    return {"listening_s": alive, "ready_s": ready, "last_not_ready": None if ready else last}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=1800.0)
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
        check=True,
    ).stdout.strip()  # fmt: skip
    results = []
    for run in range(1, args.runs + 1):
        with tempfile.TemporaryDirectory(prefix="grasp-first-run-") as tmp:
            folder = Path(tmp) / "clone"
            subprocess.run(["git", "clone", "--quiet", str(ROOT), str(folder)], check=True)
            cache = Path(tmp) / "numba-cache"
            cache.mkdir()
            first = serve_until_ready(folder, cache, args.timeout)
            again = serve_until_ready(folder, cache, args.timeout)
            results.append({"run": run, "first": first, "restart": again})
            print(json.dumps(results[-1]), flush=True)
    firsts = [r["first"]["ready_s"] for r in results]
    restarts = [r["restart"]["ready_s"] for r in results]
    print(json.dumps({"commit": head, "cpus": os.cpu_count(), "first_ready_s": firsts,
                      "restart_ready_s": restarts}))  # fmt: skip


if __name__ == "__main__":
    perf_record.run("bench_first_run", main)
