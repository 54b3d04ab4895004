"""Compile, or load from numba's cache, every kernel the online path calls, before serving.

Why: numba compiles a kernel at its first call. Left to the first request, that costs far more
than an answer on a warm cache, and far more again on a CPU the cache was not built for, inside
a request (times to ready: docs/performance.md).
The kernels are specialised on argument types only, and every table set and every hand give
the same types, so running the online path once on a probe table (one region, a 2 × 2 grid,
built here without a store) prepares them for every real table set.
"""

from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import IO

import numpy as np
from numba.core import event

from service.core.box.grasps import Box, Support, box_grasps
from service.core.grasp import Deferred, finish_search, optimal_grasp, table_grasp, table_grasps
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import HandModel, load_hand
from service.core.kinematics.tree import kinematics_for
from service.core.postures.compute import grasp_postures
from service.core.search.optimal import initial_references, optimal_configurations
from service.core.solve import layout
from service.core.solve.ik import OK, thumb_ik
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import (
    GraspTable,
    RegionFit,
    optimal_with_table,
    table_configuration,
    table_configurations,
)

log = logging.getLogger("service")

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
# The step a helper process compiles on another core while this one compiles the rest: the
# box search, the largest. It also calls the look-up's and the postures' kernels, which the
# helper then compiles for itself; of the splits measured (docs/performance.md,
# bench_first_run), this one finishes first.
THUMB_STEP = "the thumb's inverse kinematics"
HELPER_STEPS = (THUMB_STEP, "a box's grasps")
SETUP_STEP = "the hand's constants and a probe table"  # every process runs it first


@dataclass
class WarmupProgress:
    """Where :func:`warm_kernels` is: what /readyz and a build's job say while it runs."""

    total: int = 0
    done: int = 0
    step: str | None = None
    started: float | None = None  # time.monotonic()
    compiling: bool = False  # a kernel had to be compiled (not only loaded from the cache)
    helper: bool = False  # a helper process is compiling HELPER_STEPS beside this one

    def describe(self) -> str:
        """In words, with the figures of this run, e.g. for /readyz."""
        if self.started is None:
            return "the kernels have not started loading yet"
        elapsed = time.monotonic() - self.started
        doing = "compiling" if self.compiling else "loading from the cache"
        text = (
            f"{doing} the kernels of the request path: {self.done} of {self.total} steps done "
            f"after {elapsed:.0f} s"
        )
        if self.step is not None:
            text += f", now {self.step}"
        if self.helper:
            text += f" (a second process compiles {' and '.join(HELPER_STEPS)})"
        return text


_progress = WarmupProgress()


def progress() -> WarmupProgress:
    """A copy of the progress of the warm-up running (or last run) in this process."""
    return replace(_progress)


def is_warm(hand: str) -> bool:
    """Whether :func:`warm_kernels` has run for the hand named ``hand`` in this process."""
    return hand in _warm


def warm_kernels(
    hand: HandModel | str,
    on_step: Callable[[WarmupProgress], object] | None = None,
    *,
    helper: bool = True,
) -> float:
    """Run every compiled step of a table query, a batch, a box, a refinement and an optimal
    search once for ``hand`` (a model, or a shipped hand's name); the seconds it took
    (compiling, loading from the cache, or neither). ``on_step`` is called with the progress
    after each step. With ``helper``, on a machine with more than one CPU, the first kernel
    that has to be compiled (the cache lacks it) starts a helper process that compiles
    :data:`HELPER_STEPS` into numba's cache meanwhile; they are then loaded from it here."""
    model = load_hand(hand) if isinstance(hand, str) else hand
    with _warm_lock:
        seconds = _run_online_path(model, on_step, helper=helper and (os.cpu_count() or 1) > 1)
        _warm.add(model.name)
    return seconds


def _steps(hand: HandModel) -> list[tuple[str, Callable[[], object]]]:
    # the core's entries (service.core.grasp) are what a server calls: every kernel and every
    # type signature they reach, the validity test's on one row and on a batch included
    h, w = PROBE_HEIGHT, PROBE_WIDTH
    state: dict[str, GraspTable] = {}

    def table() -> GraspTable:
        return state["table"]

    def setup() -> None:
        arrays_for_model(hand)  # the hand's constants come from the forward-kinematics kernel
        state["table"] = probe_table(hand)

    def postures() -> None:
        # Of an unsolved-looking row made solved by hand (the rest angles, the wrist at the
        # origin): it compiles the postures' kernels without the look-up's, so that a helper's
        # box search, which reaches them after the look-up, finds them in the cache.
        n = len(kinematics_for(hand).joints)
        row = np.zeros(layout.Q0 + n)
        row[layout.STATUS] = OK
        row[layout.WROT : layout.WROT + 9] = np.eye(3).ravel()
        grasp_postures(hand, row, h, w, hand.execution)

    def thumb() -> None:
        # The look-up's largest kernel on its own, so that the look-up here loads it from the
        # cache while a helper compiles it (any target: an unreachable one compiles the same)
        arrays = arrays_for_model(hand)
        thumb_ik(arrays, np.zeros(3), 0.0, arrays.rest.copy())

    def look_up() -> None:
        table().locate(h, w)
        table().solve_one(h, w)
        table().locate_many([h, h], [w, w])

    def configurations() -> None:
        table_configuration(table(), h, w)
        table_configurations(table(), [h, h], [w, w])

    def searches() -> None:
        ref = table().reference_points([h], [w])
        optimal_configurations(hand, [h], [w], starts=ref)  # the refinement's climb
        optimal_with_table(table(), hand, [h], [w], QualityParams())
        row = table().solve_one(h, w)[1].tolist()
        finish_search(Deferred(table(), h, w, 0, row, None))
        optimal_grasp(hand, table(), h, w, QualityParams())

    def box() -> None:  # POST /grasp/box's one compiled search, with a support as the API gives
        probe = Box(np.array([h, w, w]), np.eye(3), np.zeros(3))
        box_grasps(table(), probe, support=Support(np.array([0.0, 0.0, 1.0]), -h))

    # HELPER_STEPS last: a helper compiles them meanwhile, and here they load from the cache
    return [
        (SETUP_STEP, setup),
        ("the postures of a row", postures),
        ("the table look-up", look_up),
        ("a batch", lambda: list(table_grasps(table(), [h, h], [w, w]))),
        ("the table configurations", configurations),
        ("the searches", searches),
        ("a grasp with its postures", lambda: table_grasp(table(), h, w)),
        (THUMB_STEP, thumb),
        ("a box's grasps", box),
    ]


def _run_online_path(
    hand: HandModel,
    on_step: Callable[[WarmupProgress], object] | None = None,
    *,
    helper: bool = False,
    only: tuple[str, ...] | None = None,
) -> float:
    start = time.perf_counter()
    steps = _steps(hand)
    global _progress
    _progress = WarmupProgress(total=len(steps), started=time.monotonic())
    spawn = _HelperSpawn(hand, start_helper=helper)  # also tells compiling from loading
    try:
        for name, run in steps:
            if only is not None and name not in only and name != SETUP_STEP:
                continue
            if name in HELPER_STEPS:
                spawn.wait()  # its kernels are in the cache now (or, if it failed, compile here)
            _progress.step = name
            run()
            _progress.done += 1
            _progress.step = None
            if on_step is not None:
                on_step(progress())
    finally:
        spawn.stop()
    return time.perf_counter() - start


class _HelperSpawn(event.Listener):
    """Marks the progress as compiling at the first compile this process does and, with
    ``start_helper``, starts the helper process then (a warm cache never compiles, so a
    restart starts no process), and waits for it."""

    def __init__(self, hand: HandModel, *, start_helper: bool) -> None:
        self.hand = hand
        self.start_helper = start_helper
        self.process: subprocess.Popen[bytes] | None = None
        self.stderr: IO[bytes] | None = None  # a file: a full pipe would stall the helper
        event.register("numba:compile", self)

    def on_start(self, ev: event.Event) -> None:
        _progress.compiling = True
        if self.process is not None or not self.start_helper:
            return
        self.stderr = tempfile.TemporaryFile()  # noqa: SIM115 (closed by wait())
        self.process = subprocess.Popen(
            [sys.executable, "-m", "service.core.warmup", "--helper"],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self.stderr,
        )  # fmt: skip
        assert self.process.stdin is not None
        try:
            with self.process.stdin:
                self.process.stdin.write(self.hand.to_json().encode())
        except OSError:  # it died at once: wait() says how, and its steps compile here
            pass
        _progress.helper = True

    def on_end(self, ev: event.Event) -> None:
        pass

    def wait(self) -> None:
        if self.process is None or self.stderr is None or self.stderr.closed:
            return
        code = self.process.wait()
        if code != 0:
            self.stderr.seek(0)
            log.warning(
                "the kernel helper process failed; compiling its kernels here",
                extra={"returncode": code, "stderr": self.stderr.read()[-2000:].decode()},
            )
        self.stderr.close()
        _progress.helper = False

    def stop(self) -> None:
        event.unregister("numba:compile", self)
        self.wait()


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


def main(argv: list[str] | None = None) -> int:
    """``python -m service.core.warmup [--hand NAME]``: compile (or load) every kernel of the
    request path into numba's cache (``NUMBA_CACHE_DIR``), e.g. while building an image.
    ``--helper`` (what :func:`warm_kernels` starts) reads a hand model document on stdin and
    compiles only :data:`HELPER_STEPS`."""
    parser = argparse.ArgumentParser(prog="python -m service.core.warmup")
    parser.add_argument("--hand", default="allegro_right", help="a shipped hand")
    parser.add_argument("--helper", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.helper:
        _run_online_path(HandModel.from_json(sys.stdin.read()), only=HELPER_STEPS)
        return 0
    print(f"{warm_kernels(args.hand):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
