from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from offline.build import BuildParams, run_build
from offline.grid import GridSpec
from offline.report import write_report
from service.core.solve.configurations import solve_configurations
from service.core.table.grasp_table import GraspTable
from service.store import db, repository

# 6 mm over the Allegro's graspable corner: a few hundred samples, a quick build.
GRID = GridSpec(0.004, 0.100, 0.006, 0.016, 0.118, 0.006)


def _params(**kw) -> BuildParams:
    kw.setdefault("physics_samples", 1)  # one MuJoCo check per region
    return BuildParams(grid=GRID, off_grid_samples=40, workers=2, **kw)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('build') / 'grasp.db'}"
    version, summary = run_build(_params(), url)
    return url, version, summary


def _table(url: str, version: int) -> GraspTable:
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        return GraspTable.from_store(
            repository.get_table_set(s, version), repository.load_regions(s, version)
        )


def _feasible_sizes(table: GraspTable, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random sizes off the grid inside the table's feasible domain."""
    rng = np.random.default_rng(seed)
    h = rng.uniform(GRID.height_min, GRID.height_max, 40 * n)
    w = rng.uniform(GRID.width_min, GRID.width_max, 40 * n)
    keep = table.feasible(h, w)
    assert keep.sum() >= n
    return h[keep][:n], w[keep][:n]


def _columns(url: str, version: int) -> dict:
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        return repository.load_sample_columns(s, version)


def test_every_feasible_sample_is_within_threshold_and_valid(built) -> None:
    url, version, summary = built
    stats = summary["stats"]
    assert stats["q_ratio_grid"]["n"] > 50
    assert stats["max_fit_error"] <= 0.001
    assert stats["n_invalid_from_surfaces"] == 0
    cols = _columns(url, version)
    feasible = np.asarray(cols["feasible"], bool)
    table = _table(url, version)
    h = np.asarray(cols["height"])[feasible]
    w = np.asarray(cols["width"])[feasible]
    refs = table.reference_points(h, w)
    stored = np.stack([np.asarray(cols[f"ref_{a}"])[feasible] for a in "xyz"], 1)
    assert np.abs(refs - stored).max() <= 0.001
    configs = solve_configurations("allegro_right", h, w, refs)
    assert configs.valid.all()
    np.testing.assert_allclose(configs.q, np.asarray(cols["q_table"])[feasible])


def test_region_lookup_agrees_with_the_partition(built) -> None:
    url, version, _ = built
    cols = _columns(url, version)
    feasible = np.asarray(cols["feasible"], bool)
    table = _table(url, version)
    h = np.asarray(cols["height"])[feasible]
    w = np.asarray(cols["width"])[feasible]
    np.testing.assert_array_equal(table.region_of(h, w), np.asarray(cols["region"])[feasible])
    assert table.feasible(h, w).all()
    assert not table.feasible([0.099], [0.118]).any()  # a large box is ungraspable
    assert not table.in_grid([0.5], [0.05]).any()


def _db_digest(url: str) -> str:
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        v = repository.active_version(s, "allegro_right")
        cols = repository.load_sample_columns(s, v)
        regions = [(r.index, r.coef_x, r.coef_y, r.coef_z) for r in repository.load_regions(s, v)]
    payload = repr((v, {k: np.asarray(c).tolist() for k, c in sorted(cols.items())}, regions))
    return hashlib.sha256(payload.encode()).hexdigest()


def test_exception_mid_build_leaves_the_active_set(built, monkeypatch) -> None:
    url, version, _ = built
    before = _db_digest(url)
    import offline.build as build_mod

    def boom(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(build_mod, "partition", boom)
    with pytest.raises(RuntimeError, match="disk on fire"):
        run_build(_params(), url)
    assert _db_digest(url) == before
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        sets = repository.list_table_sets(s)
        assert sets[-1].status == "failed"
        assert repository.active_version(s, "allegro_right") == version
        assert repository.running_job(s) is None


def test_sigkill_mid_build_leaves_the_active_set_and_a_rerun_succeeds(built, tmp_path) -> None:
    url, version, _ = built
    before = _db_digest(url)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "offline",
            "build",
            "--database-url",
            url,
            "--resolution",
            "0.002",
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    factory = db.make_session_factory(db.make_engine(url))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait until it is sweeping
        with factory.begin() as s:
            job = repository.running_job(s)
            if job is not None and job.progress > 0.05:
                break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert _db_digest(url) == before
    with factory.begin() as s:
        from datetime import timedelta

        dead = repository.mark_stale_jobs_failed(s, timedelta(seconds=0))
        assert dead
    new_version, _ = run_build(_params(), url)
    assert new_version > version
    with factory.begin() as s:
        assert repository.active_version(s, "allegro_right") == new_version
        repository.activate(s, "allegro_right", version)  # rollback for the other tests


def test_report_files_show_real_content(built, tmp_path: Path) -> None:
    url, version, _ = built
    files = write_report(url, version, str(tmp_path))
    names = {f.name for f in files}
    assert {
        "fig7_reference_point.png",
        "fig8_regions.png",
        "fig9_quality.png",
        "physics_held.png",
        "summary.json",
    } <= names
    import json

    import matplotlib.image as mpimg

    for f in files:
        if f.suffix == ".png":
            img = mpimg.imread(f)
            assert img.shape[0] > 200 and img.std() > 0.05  # not blank
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_regions"] == len(summary["regions"]) > 0
    assert summary["stats"]["q_ratio_grid"]["median"] > 0.95


def test_feasible_needs_every_corner_of_its_cell(built) -> None:
    url, version, _ = built
    table = _table(url, version)
    heights = np.asarray(table.domain["heights"])
    widths = np.asarray(table.domain["widths"])
    mask = table.arrays.mask  # type: ignore[attr-defined]
    i, j = np.argwhere(mask)[len(np.argwhere(mask)) // 2]
    assert table.feasible([heights[i]], [widths[j]])[0]
    mid_h = (heights[i] + heights[i + 1]) / 2
    mid_w = (widths[j] + widths[j + 1]) / 2
    corners = mask[i, j] & mask[i + 1, j] & mask[i, j + 1] & mask[i + 1, j + 1]
    assert table.feasible([mid_h], [mid_w])[0] == corners


def test_off_grid_table_answers_are_refined_when_needed(built) -> None:
    from service.core.table.grasp_table import table_configurations

    url, version, summary = built
    table = _table(url, version)
    h, w = _feasible_sizes(table, 150, seed=5)
    configs, refined = table_configurations(table, h, w)
    raw = solve_configurations("allegro_right", h, w, table.reference_points(h, w))
    np.testing.assert_array_equal(refined, ~raw.valid)
    np.testing.assert_array_equal(configs.rows[~refined], raw.rows[~refined])
    assert configs.valid.mean() >= raw.valid.mean()
    assert configs.valid.mean() >= 0.95
    off_grid = summary["stats"]["q_ratio_off_grid"]
    assert off_grid["table_valid_fraction"] >= 0.95
    assert off_grid["median"] >= 0.97
    assert off_grid["n_without_reference"] <= 2


def test_optimal_with_table_is_never_worse_than_the_cold_search(built) -> None:
    from service.core.search.optimal import optimal_configurations
    from service.core.solve.quality import QualityParams
    from service.core.table.grasp_table import optimal_with_table

    url, version, _ = built
    table = _table(url, version)
    h, w = _feasible_sizes(table, 30, seed=6)
    q = QualityParams()
    best = optimal_with_table(table, "allegro_right", h, w, q)
    cold = optimal_configurations("allegro_right", h, w, q).configurations
    assert (best.valid >= cold.valid).all()
    both = best.valid & cold.valid
    assert (best.q[both] >= cold.q[both] - 1e-12).all()
    assert best.valid.mean() >= 0.9


def test_the_feasible_domain_has_no_holes(built) -> None:
    url, version, _ = built
    table = _table(url, version)
    runs = table.domain["runs"]
    assert sum(len(r) > 0 for r in runs) > 5
    assert all(len(r) <= 1 for r in runs), [r for r in runs if len(r) > 1]


def test_a_set_that_fails_validation_is_not_published(built) -> None:
    from offline.build import BuildRejected

    url, version, _ = built
    before = _db_digest(url)
    with pytest.raises(BuildRejected, match="exceeds the threshold"):
        # one region cannot follow the whole domain within 10 µm
        run_build(_params(threshold=1e-5, max_regions=1), url)
    assert _db_digest(url) == before
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        assert repository.list_table_sets(s)[-1].status == "failed"
        assert repository.active_version(s, "allegro_right") == version


def test_every_region_is_checked_in_physics_and_the_summary_counts_the_rows(built) -> None:
    url, version, _ = built
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        ts = repository.get_table_set(s, version)
        checks = repository.load_physics_checks(s, version)
        regions = {r.index for r in repository.load_regions(s, version)}
        samples = {(x.i, x.j): x for x in repository.load_samples(s, version, limit=100_000)}
        physics = ts.physics
    assert {c.region for c in checks} == regions  # at least one check per region
    assert physics["n"] == len(checks) and physics["held"] == sum(c.held for c in checks)
    assert physics["held_fraction"] >= 0.9  # the gate the set passed
    for c in checks:  # each a feasible sample of its region, every direction recorded
        sample = samples[(c.i, c.j)]
        assert sample.feasible and sample.region == c.region
        assert set(c.directions) == {"+x", "-x", "+y", "-y", "+z", "-z"}
        assert c.held == all(d["held"] for d in c.directions.values())
        assert (c.reason is None) == (c.held and c.static_ok)
    for region, part in physics["regions"].items():
        mine = [c for c in checks if c.region == int(region)]
        assert part["n"] == len(mine)
        assert part["held_fraction"] == sum(c.held for c in mine) / len(mine)
    table = _table(url, version)  # what the answers quote, region by region
    for region, part in physics["regions"].items():
        quoted = table.region_physics(int(region))
        assert quoted is not None
        assert quoted.samples == part["n"] and quoted.held_fraction == part["held_fraction"]


def test_a_set_whose_grasps_do_not_hold_is_not_published(built) -> None:
    from offline.build import BuildRejected
    from offline.physics import PhysicsParams

    url, version, _ = built
    before = _db_digest(url)
    slippery = PhysicsParams(friction=0.05)  # a box this slippery slides out under gravity
    with pytest.raises(BuildRejected, match="held in all six directions and passed"):
        run_build(_params(physics=slippery), url)
    assert _db_digest(url) == before
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as s:
        refused = repository.list_table_sets(s)[-1]
        assert refused.status == "failed"
        assert repository.active_version(s, "allegro_right") == version
        # the refused set keeps why: its checks and their summary
        assert refused.physics["ok_fraction"] < 0.9 and refused.physics["failures"]
        assert len(repository.load_physics_checks(s, refused.version)) == refused.physics["n"]


@pytest.mark.parametrize(
    ("option", "value", "words"),
    [
        ("--min-held", "90", "between 0 and 1"),
        ("--physics-samples", "-1", "whole number"),
        ("--friction", "0", "positive"),
        ("--object-mass", "nan", "positive"),
    ],
)
def test_bad_physics_options_are_refused_before_any_build(option, value, words, tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'none.db'}"
    done = subprocess.run(
        [sys.executable, "-m", "offline", "build", "--database-url", url, option, value],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and option in done.stderr and words in done.stderr
    assert not (tmp_path / "none.db").exists()


def test_a_build_by_hand_without_a_type_publishes_a_set_of_every_type(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'types.db'}"
    done = subprocess.run(
        [sys.executable, "-m", "offline", "build", "--database-url", url, "--resolution",
         "0.01", "--height-min", "0.02", "--height-max", "0.04", "--width-min", "0.03",
         "--width-max", "0.05", "--workers", "1", "--off-grid-samples", "5",
         "--physics-samples", "1"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    factory = db.make_session_factory(db.make_engine(url))
    with factory() as session:
        sets = repository.list_table_sets(session, "allegro_right")
        assert [(s.grasp_type, s.status) for s in sets] == [
            ("planar", "ready"),
            ("tripod", "ready"),
            ("pinch", "ready"),
        ]
        active = repository.active_versions(session, "allegro_right")
        assert active == {s.grasp_type: s.version for s in sets}
