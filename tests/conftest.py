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
    """Files in the order xdist's workers take them (``--no-loadscope-reorder``): the container
    tests first, as they are the longest file (an image build, several starts) and few tests,
    which xdist's own order (most tests first) runs last, on one worker while the other waits;
    then the others, most tests first."""
    counts: dict[str, int] = {}
    for item in items:
        counts[item.path.as_posix()] = counts.get(item.path.as_posix(), 0) + 1
    container = {i.path.as_posix() for i in items if i.get_closest_marker("container")}
    order = {id(item): k for k, item in enumerate(items)}

    def key(item: pytest.Item) -> tuple[int, int, str, int]:
        path = item.path.as_posix()
        return (0 if path in container else 1, -counts[path], path, order[id(item)])

    items.sort(key=key)
