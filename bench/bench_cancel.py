"""How fast ``POST /admin/jobs/{id}/cancel`` ends a real build, and whether anything is left.

Starts ``python -m service`` on an empty store (its default 1 mm build starts at once, with the
real builder and two pool workers), waits until the build sweeps, cancels it through the API
and reports: seconds until the job reads ``cancelled``, seconds until the builder process and
its workers are gone, and whether the server's log holds a traceback.

    .venv/bin/python bench/bench_cancel.py [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import perf_record

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "bench"


def _call(method: str, url: str) -> dict[str, object]:
    req = urllib.request.Request(url, method=method, headers={"Authorization": f"Bearer {TOKEN}"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())  # type: ignore[no-any-return]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _children(pid: int) -> list[int]:
    kids = []
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            if int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry))
        except OSError:
            continue
    return kids


def one_run() -> dict[str, object]:
    with tempfile.TemporaryDirectory() as tmp:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        env = {
            **os.environ,
            "GRASP_DATABASE_URL": f"sqlite:///{tmp}/grasp.db",
            "GRASP_PORT": str(port),
            "GRASP_ADMIN_TOKEN": TOKEN,
            "GRASP_BUILD_WORKERS": "2",
        }
        log = Path(tmp) / "server.log"
        with log.open("w") as err:
            server = subprocess.Popen([sys.executable, "-m", "service"], cwd=ROOT, env=env,
                                      stderr=err, start_new_session=True)  # fmt: skip
        base = f"http://127.0.0.1:{port}"
        try:
            job = None
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                try:
                    ready = json.loads(urllib.request.urlopen(base + "/readyz", timeout=5).read())
                    raise RuntimeError(f"ready before the build could be cancelled: {ready}")
                except urllib.error.HTTPError as exc:
                    build = json.loads(exc.read()).get("build") or {}
                except urllib.error.URLError:  # not listening yet
                    build = {}
                if build.get("id") and "swept" in str(build.get("message")):
                    job = _call("GET", f"{base}/admin/jobs/{build['id']}")
                    if job["pid"] and len(_children(int(job["pid"]))) >= 2:  # type: ignore[arg-type]
                        break
                time.sleep(0.05)
            assert job is not None, "the build never reached the sweep"
            pid = int(job["pid"])  # type: ignore[arg-type]
            workers = _children(pid)
            start = time.monotonic()
            answer = _call("POST", f"{base}/admin/jobs/{job['id']}/cancel")
            cancelled_s = time.monotonic() - start if answer["state"] == "cancelled" else None
            while _alive(pid) or any(_alive(w) for w in workers):
                time.sleep(0.01)
            gone_s = time.monotonic() - start
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=60)
        text = log.read_text()
    return {"job_cancelled_s": cancelled_s, "processes_gone_s": round(gone_s, 3),
            "workers": len(workers), "traceback_in_log": "Traceback" in text}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    for _ in range(args.runs):
        print(json.dumps(one_run()), flush=True)


if __name__ == "__main__":
    perf_record.run("bench_cancel", main)
