"""Session set-up shared by every test."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """Compile the request path's kernels into numba's cache once, before xdist's workers
    start (on two cores: ``service.core.warmup``'s helper process), so that the workers load
    them instead of each compiling all of them side by side on a cold cache."""
    if hasattr(config, "workerinput"):  # a worker: its controller did it
        return
    from service.core.warmup import warm_kernels

    warm_kernels("allegro_right")
