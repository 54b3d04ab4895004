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


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The container tests first: they are the longest file (an image build, several
    starts), so a worker starts on them while the other takes the rest, rather than one
    worker starting them last."""
    items.sort(key=lambda item: 0 if item.get_closest_marker("container") else 1)
