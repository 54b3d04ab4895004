"""Run in a fresh process by test_kernels: start the app on a store, wait until /readyz, then
count every compile or cache load numba does while the request path runs (printed as JSON).

A fresh process matters: in the test runner's own process other tests have long compiled
every kernel, so nothing could be seen there.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from service.core.table.grasp_table import table_configurations
from service.core.warmup import KernelLoadWatch
from tests.api.conftest import make_settings, serve, wait_for


def main(url: str) -> None:
    with serve(make_settings(url), warm=False) as client:
        wait_for(lambda: client.get("/readyz").status_code == 200, timeout=600)
        loads: list[int] = []
        watch = KernelLoadWatch(lambda: loads.append(1)).start()
        table = client.app.state.grasp.served("allegro_right").table
        rng = np.random.default_rng(0)
        h, w = rng.uniform(0.01, 0.07, 400), rng.uniform(0.02, 0.08, 400)
        inside = table.feasible(h, w)
        _, refined = table_configurations(table, h[inside], w[inside])
        sizes = [(0.03, 0.04)] + [
            (float(a), float(b))
            for a, b in zip(h[inside][refined][:3], w[inside][refined][:3], strict=True)
        ]
        statuses = [
            client.post("/grasp", json={"height": a, "width": b}).status_code for a, b in sizes
        ]
        statuses.append(
            client.post(
                "/grasp/batch", json={"items": [{"height": 0.03, "width": 0.04}]}
            ).status_code
        )
        statuses.append(
            client.post(
                "/grasp", json={"height": 0.03, "width": 0.04, "method": "optimal"}
            ).status_code
        )
        box = {"size": [0.05, 0.1, 0.06], "pose": {"position": [0, 0, 0.03],
                                                   "orientation": [0, 0, 0, 1]}}  # fmt: skip
        statuses.append(
            client.post(
                "/grasp/box", json={"box": box, "support": {"normal": [0, 0, 1], "offset": 0}}
            ).status_code
        )
        watch.stop()
        metric = client.get("/metrics").text
    late = "grasp_kernel_loads_after_ready_total 0.0" not in metric
    print(
        json.dumps(
            {
                "loads": len(loads),
                "metric_counted": late,
                "statuses": statuses,
                "refined": int(refined.sum()),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
