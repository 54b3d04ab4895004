"""The compiled kernels release the GIL, and a batch split across threads answers the same."""

from __future__ import annotations

import importlib
import pkgutil

import numpy as np
import pytest
from numba.core.registry import CPUDispatcher

import service.core
from service.core.table import grasp_table
from service.core.table.grasp_table import GraspTable, table_configurations


def _kernels() -> dict[str, CPUDispatcher]:
    found = {}
    for info in pkgutil.walk_packages(service.core.__path__, "service.core."):
        module = importlib.import_module(info.name)
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == info.name:
                found[f"{info.name}.{name}"] = value
    return found


def test_every_kernel_releases_the_gil() -> None:
    kernels = _kernels()
    assert "service.core.table.lookup.table_solve_one" in kernels and len(kernels) > 20
    holding = [name for name, k in kernels.items() if not k.targetoptions.get("nogil")]
    assert holding == []  # one of them would hold the event loop for its whole run


def test_a_batch_split_across_threads_answers_as_one_thread(
    mini_table: GraspTable, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Thresholds lowered so the mini table's batch is split, refinements included.
    monkeypatch.setattr(grasp_table, "MIN_SIZES_PER_THREAD", 50)
    monkeypatch.setattr(grasp_table, "MIN_REFINES_PER_THREAD", 2)
    (h0, h1, _), (w0, w1, _) = mini_table.grid["height"], mini_table.grid["width"]
    rng = np.random.default_rng(9)
    h, w = rng.uniform(h0, h1, 400), rng.uniform(w0, w1, 400)
    one, refined_one = table_configurations(mini_table, h, w, threads=1)
    many, refined_many = table_configurations(mini_table, h, w, threads=3)
    assert refined_one.sum() >= 6  # the refinements were split too
    np.testing.assert_array_equal(refined_one, refined_many)
    np.testing.assert_array_equal(one.rows, many.rows)
