"""Compile, or load from numba's cache, every kernel the online path calls, before serving.

Why: numba compiles a kernel at its first call. Left to the first request, that costs far more
than an answer on a warm cache, and far more again on a CPU the cache was not built for, inside
a request (times to ready: docs/performance.md).
The kernels are specialised on argument types only, and every table set and every hand give
the same types, so running the online path once on a probe table (one region, a 2 × 2 grid,
built here without a store) prepares them for every real table set.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
from numba.core import event

from service.core.box.grasps import Box, Support, box_grasps
from service.core.grasp import Deferred, finish_search, optimal_grasp, table_grasp, table_grasps
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import HandModel, load_hand
from service.core.search.optimal import initial_references, optimal_configurations
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import (
    GraspTable,
    RegionFit,
    optimal_with_table,
    table_configuration,
    table_configurations,
)

# A mid-range object of the paper's planar grasp (m); any size exercises the same kernels.
PROBE_HEIGHT = 0.03
PROBE_WIDTH = 0.05
PROBE_STEP = 0.01


def probe_table(hand: HandModel) -> GraspTable:
    """A one-region table around the probe size whose surfaces are step (i)'s P_T-C."""
    ref = initial_references(hand, [PROBE_WIDTH])[0]
    heights = [PROBE_HEIGHT - PROBE_STEP / 2, PROBE_HEIGHT + PROBE_STEP / 2]
    widths = [PROBE_WIDTH - PROBE_STEP / 2, PROBE_WIDTH + PROBE_STEP / 2]
    constant = [0.0, 0.0, 0.0, 0.0, 0.0]  # the paper's terms h², w², h·w, h, w, then 1
    region = RegionFit(
        index=0,
        bounds={
            "height": [heights[0] - PROBE_STEP / 2, heights[1] + PROBE_STEP / 2],
            "width": [widths[0] - PROBE_STEP / 2, widths[1] + PROBE_STEP / 2],
            "rows": [0, 1],
            "cols": [0, 1],
            "part": 3,
        },
        coef_x=[*constant, float(ref[0])],
        coef_y=[*constant, float(ref[1])],
        coef_z=[*constant, float(ref[2])],
        max_error={},
        n_samples=4,
    )
    return GraspTable(
        version=0,
        model=hand,
        grid={"height": [*heights, PROBE_STEP], "width": [*widths, PROBE_STEP]},
        regions=[region],
        domain={
            "heights": heights,
            "widths": widths,
            "runs": [[[0, 2]], [[0, 2]]],
            "part3_ceiling": [heights[1], heights[1]],
        },
        quality=QualityParams().as_dict(),
    )


_warm: set[str] = set()  # hands warmed in this process: compiled code is the process's
_warm_lock = threading.Lock()


def is_warm(hand: str) -> bool:
    """Whether :func:`warm_kernels` has run for the hand named ``hand`` in this process."""
    return hand in _warm


def warm_kernels(hand: HandModel | str) -> float:
    """Run every compiled step of a table query, a batch, a refinement and an optimal search
    once for ``hand`` (a model, or a shipped hand's name); the seconds it took (compiling,
    loading from the cache, or neither)."""
    model = load_hand(hand) if isinstance(hand, str) else hand
    with _warm_lock:
        seconds = _run_online_path(model)
        _warm.add(model.name)
    return seconds


def _run_online_path(hand: HandModel) -> float:
    # the core's entries (service.core.grasp) are what a server calls: every kernel and every
    # type signature they reach, the validity test's on one row and on a batch included
    start = time.perf_counter()
    arrays_for_model(hand)  # the hand's constants come from the forward-kinematics kernel
    table = probe_table(hand)
    h, w = PROBE_HEIGHT, PROBE_WIDTH
    table.locate(h, w)
    table.solve_one(h, w)
    table.locate_many([h, h], [w, w])
    table_configuration(table, h, w)
    table_configurations(table, [h, h], [w, w])
    ref = table.reference_points([h], [w])
    optimal_configurations(hand, [h], [w], starts=ref)  # the refinement's climb
    optimal_with_table(table, hand, [h], [w], QualityParams())
    table_grasp(table, h, w)
    list(table_grasps(table, [h, h], [w, w]))
    # POST /grasp/box's one compiled search, with a support as the API passes one
    box = Box(np.array([h, w, w]), np.eye(3), np.zeros(3))
    box_grasps(table, box, support=Support(np.array([0.0, 0.0, 1.0]), -h))
    row = table.solve_one(h, w)[1].tolist()
    finish_search(Deferred(table, h, w, 0, row, None))
    optimal_grasp(hand, table, h, w, QualityParams())
    return time.perf_counter() - start


class KernelLoadWatch(event.Listener):
    """Calls ``on_load()`` each time numba takes its compiler lock, which every compile and
    every cache load does; after :func:`warm_kernels` a request path without gaps never does."""

    KIND = "numba:compiler_lock"

    def __init__(self, on_load: Callable[[], object]) -> None:
        self.on_load = on_load

    def start(self) -> KernelLoadWatch:
        event.register(self.KIND, self)
        return self

    def stop(self) -> None:
        event.unregister(self.KIND, self)

    def on_start(self, ev: event.Event) -> None:
        self.on_load()

    def on_end(self, ev: event.Event) -> None:
        pass
