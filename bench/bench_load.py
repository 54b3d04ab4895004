"""Load benchmark: table POST /grasp latency while other clients send heavy requests.

The target (issue: serving under load): with one uvicorn worker on 2 cores, while two clients
keep sending 10,000-item batches and ``method: optimal`` searches, table ``/grasp`` answers
with p99 < 50 ms and max < 250 ms. Run from the repository root::

    .venv/bin/python bench/bench_load.py [--seconds 30] [--batch-items 10000]

It builds the default table set into a temporary SQLite store, starts ``python -m service``
with one worker, measures table ``/grasp`` latency alone (idle), then again while two heavy
client processes each alternate a batch and an optimal search. The light client sends one
request at a time, every 5 ms, on a keep-alive connection; heavy clients read their answers
without parsing them, so the client side costs as little CPU as it can.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_record
from bench_http import ROOT, build_table, feasible_sizes, free_port, start


def heavy_client(port: int, body: bytes, stop: Any, counts: Any, slot: int) -> None:
    import httpx

    optimal = json.dumps({"height": 0.05, "width": 0.06, "method": "optimal"}).encode()
    headers = {"Content-Type": "application/json"}
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=300) as http:
        while not stop.is_set():
            r = http.post("/grasp/batch", content=body, headers=headers)
            assert r.status_code == 200, r.text[:200]
            counts[2 * slot] += 1
            r = http.post("/grasp", content=optimal, headers=headers)
            assert r.status_code == 200, r.text[:200]
            counts[2 * slot + 1] += 1


def light_latencies(port: int, sizes: list[dict[str, float]], seconds: float) -> list[float]:
    import httpx

    bodies = [json.dumps(s).encode() for s in sizes]
    headers = {"Content-Type": "application/json"}
    out: list[float] = []
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as http:
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            t = time.perf_counter()
            r = http.post("/grasp", content=bodies[k % len(bodies)], headers=headers)
            out.append(time.perf_counter() - t)
            assert r.status_code == 200, r.text[:200]
            k += 1
            time.sleep(0.005)
    return out


def summary(name: str, lat: list[float]) -> str:
    lat = sorted(lat)
    p50, p99 = lat[len(lat) // 2] * 1e3, lat[int(len(lat) * 0.99)] * 1e3
    return (
        f"  {name:>22}: {len(lat):6d} requests  p50 {p50:7.2f} ms  p99 {p99:7.2f} ms  "
        f"max {lat[-1] * 1e3:7.2f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="per phase")
    parser.add_argument("--batch-items", type=int, default=10_000)
    parser.add_argument("--heavy-clients", type=int, default=2)
    parser.add_argument("--resolution", type=float, default=0.001, help="table grid step, m")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        build_table(url, args.resolution)
        port = free_port()
        env = {
            **os.environ,
            "GRASP_DATABASE_URL": url,
            "GRASP_PORT": str(port),
            "GRASP_BUILD_ON_START": "false",
            "GRASP_LOG_LEVEL": "warning",
            "GRASP_BATCH_LIMIT": str(max(args.batch_items, 10_000)),
        }
        server = start([sys.executable, "-m", "service"], env, port)
        try:
            sizes = feasible_sizes(port, 256)
            items = [sizes[k % len(sizes)] for k in range(args.batch_items)]
            batch = json.dumps({"items": items}).encode()
            light_latencies(port, sizes, 2.0)  # warm-up
            idle = light_latencies(port, sizes, args.seconds / 3)
            stop = mp.Event()
            counts = mp.Array("i", 2 * args.heavy_clients)
            heavy = [
                mp.Process(target=heavy_client, args=(port, batch, stop, counts, k))
                for k in range(args.heavy_clients)
            ]
            for p in heavy:
                p.start()
            time.sleep(2.0)  # let the heavy clients reach their stride
            start_counts = list(counts)
            loaded = light_latencies(port, sizes, args.seconds)
            done = [b - a for a, b in zip(start_counts, counts, strict=True)]
            stop.set()
            for p in heavy:
                p.join(timeout=300)
            failed = [p.exitcode for p in heavy if p.exitcode != 0]
        finally:
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)

    batches, optimal = sum(done[0::2]), sum(done[1::2])
    print(
        f"one uvicorn worker, {os.cpu_count()} CPUs; {args.heavy_clients} heavy clients, each "
        f"alternating a {args.batch_items}-item batch and an optimal search ({ROOT.name})"
    )
    print(summary("table /grasp, idle", idle))
    print(summary("table /grasp, loaded", loaded))
    print(
        f"  heavy work while measured: {batches} batches ({batches * args.batch_items:,} "
        f"grasps, {batches * args.batch_items / args.seconds:,.0f}/s), {optimal} optimal "
        f"searches in {args.seconds:.0f} s"
    )
    lat = sorted(loaded)
    p99, worst = lat[int(len(lat) * 0.99)] * 1e3, lat[-1] * 1e3
    print(f"  target p99 < 50 ms: {p99:.1f} ms; max < 250 ms: {worst:.1f} ms")
    if failed or not batches or not optimal:
        raise SystemExit(f"no load measured: heavy clients exited {failed}, {batches} batches")
    if p99 >= 50 or worst >= 250:
        raise SystemExit("target missed")


if __name__ == "__main__":
    perf_record.run("bench_load", main)
