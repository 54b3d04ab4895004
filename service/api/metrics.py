"""Prometheus metrics: requests and latencies per route template, served versions, builds.

Each app has its own registry (tests create many apps in one process). The middleware is
plain ASGI, not Starlette's ``BaseHTTPMiddleware`` (whose cost per request is a large share of
a table query's), and caches
the labelled children so a request pays two dictionary look-ups and two updates. With
``GRASP_WORKERS`` > 1 each worker reports its own numbers.
"""

from __future__ import annotations

import logging
import time
from datetime import datetime
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram
from starlette.types import ASGIApp, Message, Receive, Scope, Send

access_log = logging.getLogger("service.access")

# Set in the ASGI scope by the grasp routes: the method that answered ("table", "optimal",
# "batch"), for the per-method latency histogram.
QUERY_METHOD = "grasp.method"

BUILD_BUCKETS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)

# 50 µs .. 10 s: from a table query, through an optimal search, to a full batch (their
# measured times: docs/performance.md).
LATENCY_BUCKETS = (
    0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
    0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0,
)  # fmt: skip


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            "grasp_http_requests",
            "HTTP requests by method, route template and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "grasp_http_request_duration_seconds",
            "HTTP request latency by method and route template",
            ["method", "route"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.query_latency = Histogram(
            "grasp_query_duration_seconds",
            "Latency of grasp requests by route template and method (table, optimal, batch)",
            ["route", "grasp_method"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.active_version = Gauge(
            "grasp_active_table_version",
            "Version of the table set served for each hand and grasp type",
            ["hand", "grasp_type"],
            registry=self.registry,
        )
        self.table_swaps = Counter(
            "grasp_table_swaps",
            "Times a newly active table set was loaded",
            ["hand", "grasp_type"],
            registry=self.registry,
        )
        self.build_jobs = Counter(
            "grasp_build_jobs",
            "Build jobs started by this server, by final state",
            ["state"],
            registry=self.registry,
        )
        self.build_duration = Histogram(
            "grasp_build_duration_seconds",
            "Wall time of the build jobs this server started, from start to end, by end state",
            ["state"],
            buckets=BUILD_BUCKETS,
            registry=self.registry,
        )
        self.kernel_warmup_seconds = Gauge(
            "grasp_kernel_warmup_seconds",
            "Seconds spent compiling or loading the request path's kernels at start-up",
            registry=self.registry,
        )
        self.kernel_loads_after_ready = Counter(
            "grasp_kernel_loads_after_ready",
            "Kernels compiled or loaded after the warm-up (0 unless the request path has a gap)",
            registry=self.registry,
        )
        self._children: dict[tuple[str, str, int], tuple[Any, Any]] = {}
        self._queries: dict[tuple[str, str], Any] = {}

    def build_ended(self, state: str, started: datetime | None, ended: datetime | None) -> None:
        """Count a job of this server by its end state and time it (if it ever started)."""
        self.build_jobs.labels(state).inc()
        if started is not None and ended is not None:
            self.build_duration.labels(state).observe((ended - started).total_seconds())

    def observe_query(self, route: str, method: str, seconds: float) -> None:
        child = self._queries.get((route, method))
        if child is None:
            child = self._queries[(route, method)] = self.query_latency.labels(route, method)
        child.observe(seconds)

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        key = (method, route, status)
        child = self._children.get(key)
        if child is None:
            child = (
                self.requests.labels(method, route, str(status)),
                self.latency.labels(method, route),
            )
            self._children[key] = child
        child[0].inc()
        child[1].observe(seconds)


def _route_template(scope: Scope) -> str:
    route = scope.get("route")
    path = getattr(route, "path", None)
    return path if isinstance(path, str) else "unmatched"


class MetricsMiddleware:
    """Times every HTTP request and counts it under its route template."""

    def __init__(self, app: ASGIApp, metrics: Metrics, *, log_requests: bool = False) -> None:
        self.app = app
        self.metrics = metrics
        self.log_requests = log_requests

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            elapsed = time.perf_counter() - start
            route = _route_template(scope)
            self.metrics.observe(scope["method"], route, status, elapsed)
            query = scope.get(QUERY_METHOD)
            if query is not None:
                self.metrics.observe_query(route, query, elapsed)
            if self.log_requests:
                access_log.info(
                    "request",
                    extra={
                        "method": scope["method"],
                        "path": scope["path"],
                        "route": route,
                        "status": status,
                        "ms": round(elapsed * 1e3, 3),
                    },
                )
