"""HTTP benchmark: POST /grasp against a trivial FastAPI endpoint, batches, server memory.

Why a script and not a test: figures depend on the machine, so POST /grasp's throughput is
compared with an endpoint that only validates a two-float pydantic body, both served by uvicorn
with one worker and the same settings, measured in the same run (and, with ``--fallback``, with
POST /grasp on uvicorn's pure-Python loop and parser). Run from the
repository root::

    .venv/bin/python bench/bench_http.py [--requests 20000] [--connections 16] [--rounds 3]
                                         [--constant] [--fallback]

It builds the default table set (the paper's grid, 40,000 samples) with the
offline builder into a temporary SQLite store, starts
``python -m service`` on it and the trivial app on another port (loopback only), warms both
up, then alternates rounds between them with a raw asyncio keep-alive HTTP/1.1 client (less
client overhead than an HTTP library, so the servers are what is measured). Reported:
throughput and p50/p99 latency per server, the ratio, batch grasps per second, and each
server's resident memory. With ``--constant`` a third server answers every table query with
one constant answer (``serve_constant``), which parts the HTTP path's cost from the core's.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import perf_record
from fastapi import FastAPI
from pydantic import BaseModel

ROOT = Path(__file__).resolve().parents[1]


# --- the trivial app (served by a child process of this script) -------------------------------


class TrivialBody(BaseModel):
    height: float
    width: float


def trivial_app() -> FastAPI:
    """An endpoint that validates a two-float pydantic body and returns it."""
    app = FastAPI()

    @app.post("/grasp")
    async def echo(body: TrivialBody) -> TrivialBody:
        return body

    return app


def serve_trivial(port: int) -> None:
    import uvicorn

    # The settings python -m service uses: one worker, no access log, default loop and parser.
    uvicorn.run(
        trivial_app(),
        host="127.0.0.1",
        port=port,
        log_config=None,
        access_log=False,
        log_level="warning",
    )


def serve_constant() -> None:
    """``python -m service`` whose table queries all answer the first answer it computed:
    ``POST /grasp``'s HTTP path (parsing, routing, middleware, metrics, a full-size answer's
    serialisation and sending) without the core's work, to tell the two costs apart."""
    from service.__main__ import main as serve
    from service.api.query import searched
    from service.api.routers import grasp as route
    from service.core.grasp import Deferred

    real = route.table_query
    first: list[Any] = []

    def constant(state: Any, body: Any) -> Any:
        if not first:
            answer = real(state, body)
            first.append(searched(answer) if isinstance(answer, Deferred) else answer)
        return first[0]

    route.table_query = constant  # type: ignore[assignment]
    serve()


# --- servers ---------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def build_table(url: str, resolution: float) -> int:
    """The default build (the paper's 1..200 mm grid) at ``resolution``."""
    from offline.build import BuildParams, run_build
    from offline.grid import GridSpec

    grid = GridSpec.with_resolution(resolution)
    version, summary = run_build(BuildParams(grid=grid, physics_samples=0), url)
    n = len(grid.heights) * len(grid.widths)
    regions, seconds = summary["stats"]["n_regions"], summary["timings"]["total_s"]
    print(f"table set {version}: {n} samples, {regions} regions, built in {seconds:.1f} s")
    return version


def start(cmd: list[str], env: dict[str, str], port: int) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return proc
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError(f"{cmd} exited with {proc.returncode}") from None
            time.sleep(0.1)
    raise RuntimeError(f"{cmd} did not listen on {port}")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (all its threads) so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


# --- the client ------------------------------------------------------------------------------


def request(path: str, body: bytes) -> bytes:
    head = (
        f"POST {path} HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    )
    return head.encode() + body


async def _worker(
    port: int, requests: list[bytes], n: int, latencies: list[float], statuses: dict[int, int]
) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    k = 0
    for _ in range(n):
        start = time.perf_counter()
        writer.write(requests[k])
        k = (k + 1) % len(requests)
        head = await reader.readuntil(b"\r\n\r\n")
        status = int(head[9:12])
        i = head.lower().find(b"content-length:")
        length = int(head[i + 15 : head.find(b"\r\n", i)])
        await reader.readexactly(length)
        latencies.append(time.perf_counter() - start)
        statuses[status] = statuses.get(status, 0) + 1
    writer.close()
    await writer.wait_closed()


def drive(port: int, requests: list[bytes], total: int, connections: int) -> dict[str, Any]:
    """``total`` requests over ``connections`` keep-alive connections; throughput, latency."""
    latencies: list[float] = []
    statuses: dict[int, int] = {}

    async def run() -> float:
        start = time.perf_counter()
        per = total // connections
        await asyncio.gather(
            *(
                _worker(port, requests[c:] + requests[:c], per, latencies, statuses)
                for c in range(connections)
            )
        )
        return time.perf_counter() - start

    elapsed = asyncio.run(run())
    latencies.sort()
    return {
        "rps": len(latencies) / elapsed,
        "p50_ms": latencies[len(latencies) // 2] * 1e3,
        "p99_ms": latencies[int(len(latencies) * 0.99)] * 1e3,
        "statuses": statuses,
        "latencies": latencies,
    }


def feasible_sizes(port: int, n: int) -> list[dict[str, float]]:
    """Sizes the served table answers with 200, found by asking it."""
    import httpx
    import numpy as np

    rng = np.random.default_rng(0)
    sizes: list[dict[str, float]] = []
    with httpx.Client(base_url=f"http://127.0.0.1:{port}") as http:
        while len(sizes) < n:
            size = {
                "height": float(rng.uniform(0.001, 0.2)),
                "width": float(rng.uniform(0.001, 0.2)),
            }
            if http.post("/grasp", json=size).status_code == 200:
                sizes.append(size)
    return sizes


def batch_rate(port: int, sizes: list[dict[str, float]], items: int, repeat: int) -> float:
    import httpx

    body = json.dumps({"items": [sizes[k % len(sizes)] for k in range(items)]})
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120) as http:
        http.post("/grasp/batch", content=body, headers={"Content-Type": "application/json"})
        start = time.perf_counter()
        for _ in range(repeat):
            r = http.post(
                "/grasp/batch", content=body, headers={"Content-Type": "application/json"}
            )
            assert r.status_code == 200 and r.json()["succeeded"] == items, r.text[:300]
        return items * repeat / (time.perf_counter() - start)


# --- main ------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=20_000, help="per server per round")
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--resolution", type=float, default=0.001, help="table grid step, m")
    parser.add_argument("--batch-items", type=int, default=1000)
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    parser.add_argument(
        "--constant",
        action="store_true",
        help="also serve POST /grasp with one constant answer: its HTTP path without the core",
    )
    parser.add_argument(
        "--fallback",
        action="store_true",
        help="also serve POST /grasp on uvicorn's pure-Python stack (GRASP_LOOP=asyncio, "
        "GRASP_HTTP=h11): the production stack (uvloop, httptools) before and after",
    )
    parser.add_argument("--serve-trivial", type=int, metavar="PORT", help=argparse.SUPPRESS)
    parser.add_argument("--serve-constant", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve_trivial:
        serve_trivial(args.serve_trivial)
        return
    if args.serve_constant:
        serve_constant()
        return

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        build_table(url, args.resolution)
        ours_port, trivial_port = free_port(), free_port()
        env = {
            **os.environ,
            "GRASP_DATABASE_URL": url,
            "GRASP_PORT": str(ours_port),
            "GRASP_BUILD_ON_START": "false",
            "GRASP_LOG_LEVEL": "warning",
            "GRASP_WORKERS": "1",  # serve_constant's patch holds in this process only
        }
        ours = start([sys.executable, "-m", "service"], env, ours_port)
        trivial = start(
            [sys.executable, __file__, "--serve-trivial", str(trivial_port), perf_record.NO_RECORD],
            env,
            trivial_port,
        )
        procs = {"grasp": ours, "trivial": trivial}
        servers = {"grasp": ours_port, "trivial": trivial_port}
        try:
            if args.constant:
                servers["constant"] = free_port()
                procs["constant"] = start(
                    [sys.executable, __file__, "--serve-constant", perf_record.NO_RECORD],
                    {**env, "GRASP_PORT": str(servers["constant"])},
                    servers["constant"],
                )
            if args.fallback:
                servers["grasp-h11"] = free_port()
                procs["grasp-h11"] = start(
                    [sys.executable, "-m", "service"],
                    {**env, "GRASP_PORT": str(servers["grasp-h11"]), "GRASP_LOOP": "asyncio",
                     "GRASP_HTTP": "h11"},
                    servers["grasp-h11"],
                )  # fmt: skip
            sizes = feasible_sizes(ours_port, 64)
            bodies = [request("/grasp", json.dumps(s).encode()) for s in sizes]
            pids = {name: proc.pid for name, proc in procs.items()}
            for port in servers.values():  # warm-up: JIT caches, allocator, connections
                drive(port, bodies, 2000, args.connections)
            results: dict[str, list[dict[str, Any]]] = {name: [] for name in servers}
            for _ in range(args.rounds):
                for name, port in servers.items():
                    cpu = cpu_seconds(pids[name])
                    run = drive(port, bodies, args.requests, args.connections)
                    run["cpu_us"] = (cpu_seconds(pids[name]) - cpu) / args.requests * 1e6
                    results[name].append(run)
            batch = batch_rate(ours_port, sizes, args.batch_items, repeat=5)
            memory = {name: rss_mb(pid) for name, pid in pids.items()}
        finally:
            for proc in procs.values():
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=30)

    print(
        f"{args.rounds} rounds x {args.requests} requests, {args.connections} connections, "
        f"1 uvicorn worker each"
    )
    summary = {}
    for name, runs in results.items():
        lat = sorted(x for r in runs for x in r["latencies"])
        statuses: dict[int, int] = {}
        for r in runs:
            for code, count in r["statuses"].items():
                statuses[code] = statuses.get(code, 0) + count
        rps = statistics.median(r["rps"] for r in runs)
        summary[name] = rps
        each = ", ".join(f"{r['rps']:.0f}" for r in runs)
        p50, p99 = lat[len(lat) // 2] * 1e3, lat[int(len(lat) * 0.99)] * 1e3
        cpu = statistics.median(r["cpu_us"] for r in runs)
        print(
            f"  {name:>9}: {rps:8.0f} req/s (rounds {each})  p50 {p50:.2f} ms  p99 {p99:.2f} ms"
            f"  server CPU {cpu:.0f} us/request  statuses {statuses}  RSS {memory[name]:.0f} MB"
        )
    print(f"  ratio POST /grasp / trivial: {summary['grasp'] / summary['trivial']:.1%}")
    if args.fallback:
        print(
            f"  uvloop + httptools / asyncio + h11 (POST /grasp): "
            f"{summary['grasp'] / summary['grasp-h11']:.2f}x"
        )
    if args.constant:
        cpu = {n: statistics.median(r["cpu_us"] for r in results[n]) for n in results}
        print(
            f"  ratio constant answer / trivial: {summary['constant'] / summary['trivial']:.1%};"
            f" the core's work in the server: {cpu['grasp'] - cpu['constant']:.0f} us/request"
        )
    print(f"  batch of {args.batch_items}: {batch:,.0f} grasps/s")


if __name__ == "__main__":
    perf_record.run("bench_http", main)
