"""Time to ready of the README's run command, as a newcomer meets it, and for a restart.

Each run clones this repository's HEAD into a new folder (so no .venv, no database and no
compiled-kernel cache), runs ``scripts/serve.sh`` there with an empty ``NUMBA_CACHE_DIR`` and
no other help, and waits for ``GET /readyz`` to answer 200; then it asks one ``POST /grasp`` and
one ``POST /grasp/box`` (their times, and the server's count of kernels compiled or loaded after
ready, which should stay 0), stops the server (SIGTERM) and starts it again in the same folder
(the restart: no install, kernels cached, table set stored). pip and uv may use their own
download caches (a machine that never installed the locks downloads them as well).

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


GRASP = {"height": 0.03, "width": 0.05}
BOX = {
    "box": {"size": [0.03, 0.1, 0.16],
            "pose": {"position": [0.5, 0, 0.08], "orientation": [0, 0, 0, 1]}},
    "support": {"normal": [0, 0, 1], "offset": 0.0},
    "max_candidates": 3,
}  # fmt: skip


def _post(url: str, body: dict[str, object]) -> tuple[int, float]:
    """POST ``body``; the status and the seconds the answer took."""
    request = urllib.request.Request(
        url, json.dumps(body).encode(), {"content-type": "application/json"}
    )
    start = time.perf_counter()
    try:
        with urllib.request.urlopen(request, timeout=60) as r:
            r.read()
            status = r.status
    except urllib.error.HTTPError as exc:
        status = exc.code
    return status, time.perf_counter() - start


def _kernel_loads_after_ready(base: str) -> float | None:
    with urllib.request.urlopen(base + "/metrics", timeout=5) as r:
        for line in r.read().decode().splitlines():
            if line.startswith("grasp_kernel_loads_after_ready_total"):
                return float(line.split()[1])
    return None


def first_answers(base: str) -> dict[str, object]:
    """The first POST /grasp and POST /grasp/box after ready: status, seconds, and whether
    any kernel was compiled or loaded for them (the server's own counter)."""
    grasp = _post(base + "/grasp", GRASP)
    box = _post(base + "/grasp/box", BOX)
    return {
        "grasp_status": grasp[0],
        "grasp_s": grasp[1],
        "box_status": box[0],
        "box_s": box[1],
        "kernel_loads_after_ready": _kernel_loads_after_ready(base),
    }


def serve_until_ready(folder: Path, cache: Path, timeout: float) -> dict[str, object]:
    """Start scripts/serve.sh in ``folder``; seconds to /healthz and to /readyz and the first
    answers, then stop."""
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
    answers: dict[str, object] | None = None
    last: object = None
    try:
        while time.monotonic() - start < timeout and proc.poll() is None:
            status, body = _get(base + "/readyz")
            if status is not None and alive is None:
                alive = time.monotonic() - start
            if status == 200:
                ready = time.monotonic() - start
                answers = first_answers(base)
                break
            last = body
            time.sleep(0.05)  # the restart's figure is a few seconds: resolve it finely
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=60)
        log.close()
    return {
        "listening_s": alive,
        "ready_s": ready,
        "first_answers": answers,
        "last_not_ready": None if ready else last,
    }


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
