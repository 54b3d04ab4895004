"""The table set the API tests serve: a real build of a 7 × 7 grid by the offline builder.

Heights 10–70 mm, widths 20–80 mm, every 10 mm: the Allegro hand grasps most of it, not the
tall wide corner (so "ungraspable" inside the grid is testable), and the builder partitions it
into several regions of both of the paper's parts; it builds quickly in-process.
"""

from __future__ import annotations

from typing import Any

from offline.build import BuildParams, run_build
from offline.grid import GridSpec

HAND = "allegro_right"
HEIGHT = (0.01, 0.07)
WIDTH = (0.02, 0.08)
STEP = 0.01
# The same build through POST /admin/rebuild.
REBUILD: dict[str, Any] = {
    "resolution": STEP,
    "height_min": HEIGHT[0],
    "height_max": HEIGHT[1],
    "width_min": WIDTH[0],
    "width_max": WIDTH[1],
    "workers": 1,
    "physics_samples": 1,
}


def build_params() -> BuildParams:
    grid = GridSpec(HEIGHT[0], HEIGHT[1], STEP, WIDTH[0], WIDTH[1], STEP)
    # one MuJoCo check per region: every answer quotes its region's, at little cost per build
    return BuildParams(hand=HAND, grid=grid, workers=1, off_grid_samples=20, physics_samples=1)


def build_mini(url: str, job_id: str | None = None, activate: bool = True) -> int:
    """Build, validate, publish and (by default) activate the mini table set at ``url``; its
    version."""
    version, _summary = run_build(build_params(), url, job_id, activate=activate)
    return version
