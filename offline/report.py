"""``python -m offline report``: the paper's Figs. 7, 8 and 9 for a table set, and a summary."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from service.store import db, repository
from service.store.models import TableSetStatus


class NothingToReport(Exception):
    """The table set never became ready: it has no complete samples to draw."""


def _image(ax, grid: np.ndarray, heights, widths, title: str, label: str) -> None:  # type: ignore[no-untyped-def]
    extent = [widths[0] * 1e3, widths[-1] * 1e3, heights[0] * 1e3, heights[-1] * 1e3]
    im = ax.imshow(grid, origin="lower", extent=extent, aspect="auto", interpolation="nearest")
    ax.set_xlabel("width (mm)")
    ax.set_ylabel("height (mm)")
    ax.set_title(title)
    plt.colorbar(im, ax=ax, label=label)


def _physics_map(
    path: Path,
    feasible: np.ndarray,
    checks: list[tuple[int, int, bool]],
    heights: np.ndarray,
    widths: np.ndarray,
    physics: dict[str, Any],
) -> None:
    """Held / not held over [height, width]: each checked grasp a dot on the feasible domain."""
    fig, ax = plt.subplots(figsize=(6.5, 5))
    extent = (widths[0] * 1e3, widths[-1] * 1e3, heights[0] * 1e3, heights[-1] * 1e3)
    ax.imshow(feasible, origin="lower", extent=extent, aspect="auto", cmap="Greys", alpha=0.25)
    for held, colour, label in ((True, "tab:green", "held"), (False, "tab:red", "not held")):
        pts = [(widths[j] * 1e3, heights[i] * 1e3) for i, j, h in checks if h == held]
        if pts:
            x, y = zip(*pts, strict=True)
            ax.scatter(x, y, s=9, c=colour, label=f"{label} ({len(pts)})")
    ax.set_xlabel("width (mm)")
    ax.set_ylabel("height (mm)")
    fraction = physics.get("held_fraction")
    share = "" if fraction is None else f": {100 * fraction:.1f}% held in all 6 directions"
    ax.set_title(f"MuJoCo checks{share}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


REACH_WIDTHS = (0.03, 0.05, 0.08, 0.1)  # m: widths whose tallest feasible height is quoted


def reach(feasible: np.ndarray, heights: np.ndarray, widths: np.ndarray) -> dict[str, Any]:
    """What a hand can grasp, from a set's feasible samples (n_h, n_w): the feasible widths'
    span, the tallest feasible height and the tallest at a few widths (m; None: none)."""
    cols = np.flatnonzero(feasible.any(axis=0))
    if cols.size == 0:
        return {"widths": None, "max_height": None, "max_height_at": {}}
    tallest = [float(heights[feasible[:, j]].max()) if feasible[:, j].any() else None
               for j in range(widths.size)]  # fmt: skip
    at = {}
    for w in REACH_WIDTHS:
        j = int(np.argmin(np.abs(widths - w)))
        at[f"{w:g}"] = tallest[j] if abs(widths[j] - w) < 1e-9 else None
    return {
        "widths": [float(widths[cols[0]]), float(widths[cols[-1]])],
        "max_height": float(heights[feasible.any(axis=1)].max()),
        "max_height_at": at,
    }


def write_report(url: str, version: int, out: str) -> list[Path]:
    """Write PNG figures and summary.json for table set ``version`` into ``out``."""
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:
        ts = repository.get_table_set(session, version)
        if ts.status != TableSetStatus.READY:
            why = f": {ts.error}" if ts.error else ""
            raise NothingToReport(
                f"table set {version} is {ts.status}{why}; only a ready set has a report"
            )
        cols = repository.load_sample_columns(session, version)
        regions = repository.load_regions(session, version)
        checks = [(c.i, c.j, c.held) for c in repository.load_physics_checks(session, version)]
        heights = np.asarray(ts.grid_heights)
        widths = np.asarray(ts.grid_widths)
        summary = {
            "version": ts.version,
            "hand": ts.hand,
            "status": ts.status,
            "params": ts.params,
            "n_samples": ts.n_samples,
            "n_feasible": ts.n_feasible,
            "n_regions": ts.n_regions,
            "stats": ts.stats,
            "timings": ts.timings,
            "physics": ts.physics,
            "regions": [
                {
                    "index": r.index,
                    "bounds": r.bounds,
                    "max_error": r.max_error,
                    "rms_error": r.rms_error,
                    "n_samples": r.n_samples,
                }
                for r in regions
            ],
        }
    shape = (heights.size, widths.size)

    def grid_of(name: str) -> np.ndarray:
        g = np.full(shape, np.nan)
        values = np.asarray(cols[name], dtype=float)
        g[np.asarray(cols["i"]), np.asarray(cols["j"])] = values
        return g

    feasible = grid_of("feasible") > 0.5
    summary["reach"] = reach(feasible, heights, widths)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for ax, axis in zip(axes, "xyz", strict=True):
        g = grid_of(f"ref_{axis}")
        g[~feasible] = np.nan
        _image(ax, g * 1e3, heights, widths, f"Fig. 7: {axis.upper()} of P_T-C", "mm")
    fig.tight_layout()
    files.append(folder / "fig7_reference_point.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 5))
    g = grid_of("region")
    g[~feasible] = np.nan
    _image(ax, g, heights, widths, f"Fig. 8: {len(regions)} regions", "region")
    for r in regions:
        (h0, h1), (w0, w1) = r.bounds["height"], r.bounds["width"]
        ax.add_patch(
            plt.Rectangle(
                (w0 * 1e3, h0 * 1e3), (w1 - w0) * 1e3, (h1 - h0) * 1e3, fill=False, lw=0.5
            )
        )
    fig.tight_layout()
    files.append(folder / "fig8_regions.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    q = grid_of("q")
    q[~feasible] = 0.0
    qt = grid_of("q_table")
    qt[~feasible] = 0.0
    _image(axes[0], q, heights, widths, "Fig. 9a: Q of the optimal grasps", "Q")
    _image(axes[1], qt, heights, widths, "Fig. 9b: Q from the fitted surfaces", "Q")
    fig.tight_layout()
    files.append(folder / "fig9_quality.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    if checks:
        files.append(folder / "physics_held.png")
        _physics_map(files[-1], feasible, checks, heights, widths, ts.physics or {})

    files.append(folder / "summary.json")
    files[-1].write_text(json.dumps(summary, indent=2, default=str))
    return files
