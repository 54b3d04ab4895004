"""The table sets shipped in service/tablesets/: made by this code, imported at a fresh start,
served as built, and exported back to the same data."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from offline.build import BuildParams
from service import shipped_tables
from service.core.hand.model import available_hands, load_hand, shipped_file
from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.shipped_tables import build_digest, file_sha256, manifest
from service.store import db, repository
from service.store.transfer import (
    TableSetFileError,
    export_table_set,
    import_table_set,
    read_table_set_file,
)
from tests.api.conftest import make_settings, serve

REFRESH = "run `.venv/bin/python -m offline ship` and commit service/tablesets/"


def _factory(url: str):  # type: ignore[no-untyped-def]
    db.upgrade_to_head(url)
    return db.make_session_factory(db.make_engine(url))


def test_every_shipped_hand_has_a_set_built_by_this_code_with_the_default_build() -> None:
    sets = manifest()
    # every type each shipped hand declares (the shipped hands: all three)
    expected = [(h, k) for h in available_hands() for k in load_hand(h).grasp_type_names]
    assert sorted(sets) == sorted(expected)
    for (hand, kind), entry in sets.items():
        assert entry.build_digest == build_digest(), f"{hand}: made by other code; {REFRESH}"
        assert file_sha256(entry.path) == entry.sha256, f"{hand}: file edited; {REFRESH}"
        assert entry.path.stat().st_size == entry.size
        model = shipped_file(hand, "model.json")
        assert entry.hand_sha256 == repository.model_sha256(model), f"{hand}: {REFRESH}"
        data = read_table_set_file(entry.path)
        assert data.hand == hand and data.hand_sha256 == entry.hand_sha256
        assert data.meta["set"]["params"]["grasp_type"] == kind
        assert data.provenance["build_digest"] == entry.build_digest
        # the recorded build parameters are the default build's (workers do not change it)
        recorded = {k: v for k, v in data.meta["set"]["params"].items() if k != "workers"}
        default = json.loads(json.dumps(BuildParams(hand=hand, grasp_type=kind).as_dict()))
        assert recorded == {k: v for k, v in default.items() if k != "workers"}
        # published through the build's gates: a MuJoCo check of every region, ≥ the bar held
        physics = data.meta["set"]["physics"]
        assert physics["n"] >= data.meta["set"]["stats"]["n_regions"] > 0
        assert physics["ok_fraction"] >= BuildParams().min_held_fraction


def test_a_build_digest_ignores_comments_and_docstrings_but_not_code(tmp_path: Path) -> None:
    a, b, c = (tmp_path / f"{n}.py" for n in "abc")
    a.write_text('"""Doc."""\nX = 1  # one\n\n\ndef f():\n    """Doc."""\n    return X\n')
    b.write_text("X = 1\ndef f():\n    return X\n")
    c.write_text("X = 2\ndef f():\n    return X\n")
    code = shipped_tables._code_of
    assert code(a) == code(b) != code(c)


def test_import_then_export_gives_the_shipped_data_back(tmp_path: Path) -> None:
    entry = manifest()[("allegro_right", DEFAULT_GRASP_TYPE)]
    shipped = read_table_set_file(entry.path)
    factory = _factory(f"sqlite:///{tmp_path / 'a.db'}")
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
        version = import_table_set(session, shipped)
    with factory() as session:
        assert repository.active_version(session, "allegro_right") == version
        table_set = repository.get_table_set(session, version)
        assert table_set.status == "ready" and table_set.job_id is None
        assert table_set.n_samples == len(shipped.columns["i"])
        assert table_set.n_regions == len(shipped.regions)
        assert table_set.params["imported"]["provenance"] == shipped.provenance
        export_table_set(session, version, tmp_path / "back.npz", shipped.provenance)
    back = read_table_set_file(tmp_path / "back.npz")
    for name, column in shipped.columns.items():
        assert np.array_equal(
            np.asarray(column, dtype=float), np.asarray(back.columns[name], dtype=float),
            equal_nan=True,
        ), name  # fmt: skip
    assert back.regions == shipped.regions and back.checks == shipped.checks


def test_a_file_that_is_not_a_table_set_is_refused_and_nothing_is_written(
    tmp_path: Path,
) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an archive")
    with pytest.raises(TableSetFileError, match="not a table-set file"):
        read_table_set_file(bad)
    url = f"sqlite:///{tmp_path / 'a.db'}"
    proc = subprocess.run(
        [sys.executable, "-m", "offline", "import", str(bad), "--database-url", url],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "cannot import" in proc.stderr, proc.stderr
    with _factory(url)() as session:
        assert repository.list_table_sets(session) == []


def test_a_fresh_server_imports_the_shipped_set_and_serves_the_answers_it_was_built_with(
    tmp_path: Path,
) -> None:
    empty_url = f"sqlite:///{tmp_path / 'grasp.db'}"  # not even migrated
    data = read_table_set_file(manifest()[("allegro_right", DEFAULT_GRASP_TYPE)].path)
    cols = data.columns
    ok = np.flatnonzero(cols["feasible"] & np.isfinite(cols["q_table"]))
    picks = ok[np.linspace(0, ok.size - 1, 12).astype(int)]
    settings = make_settings(empty_url, shipped_tables=True, build_on_start=True)
    with serve(settings) as client:
        assert client.get("/readyz").status_code == 200  # no build: the import made it ready
        tables = client.get("/tables").json()
        # the default hand's set of every grasp type, each active
        assert sorted(t["grasp_type"] for t in tables) == sorted(GRASP_TYPES), tables
        assert all(t["active"] and t["hand"] == "allegro_right" for t in tables), tables
        planar = next(t for t in tables if t["grasp_type"] == DEFAULT_GRASP_TYPE)
        state = client.app.state.grasp  # type: ignore[attr-defined]
        with state.factory() as session:
            assert repository.recent_jobs(session, "allegro_right", 5) == []  # nothing built
        compared = 0
        for k in picks:
            h, w = float(cols["height"][k]), float(cols["width"][k])
            r = client.post("/grasp", json={"height": h, "width": w})
            assert r.status_code == 200, r.text
            answer = r.json()
            assert answer["table_version"] == planar["version"]  # the default type takes it
            assert answer["grasp_type"] == DEFAULT_GRASP_TYPE
            if answer["method"] == "table":  # Q from the surfaces, as the build validated it
                assert answer["quality"]["q"] == pytest.approx(cols["q_table"][k], abs=1e-9)
                compared += 1
        assert compared >= len(picks) // 2, compared


def test_a_shipped_set_made_by_other_code_is_not_imported_and_the_server_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    empty_url = f"sqlite:///{tmp_path / 'grasp.db'}"
    monkeypatch.setattr(shipped_tables, "build_digest", lambda: "0" * 64)
    caplog.set_level(logging.WARNING, logger="service")
    with serve(make_settings(empty_url, shipped_tables=True)) as client:
        assert client.get("/tables").json() == []
        assert client.get("/readyz").status_code == 503
    assert any("other code" in str(getattr(r, "reason", "")) for r in caplog.records)


def test_a_build_reaches_the_box_search_only_to_compile_it_so_the_digest_leaves_it_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from offline.build import run_build
    from offline.grid import GridSpec
    from service.core import grasp
    from service.core.box import grasps, search

    stacks: list[set[str]] = []

    def recording(real: Callable[..., object]) -> Callable[..., object]:
        def call(*args: object, **kwargs: object) -> object:
            frame, modules = sys._getframe(1), set()
            while frame is not None:
                modules.add(frame.f_globals.get("__name__", ""))
                frame = frame.f_back
            stacks.append(modules)
            return real(*args, **kwargs)

        return call

    for module, name in ((search, "box_search"), (grasps, "box_search"),
                         (grasps, "box_grasps"), (grasp, "box_grasps")):  # fmt: skip
        monkeypatch.setattr(module, name, recording(getattr(module, name)))
    grid = GridSpec(0.02, 0.04, 0.01, 0.03, 0.05, 0.01)
    params = BuildParams(grid=grid, workers=1, off_grid_samples=5, physics_samples=1)
    run_build(params, f"sqlite:///{tmp_path / 'a.db'}")
    # only through the kernel warm-up (which compiles it and discards what it returns)
    assert stacks and all("service.core.warmup" in modules for modules in stacks)
    names = [f.relative_to(shipped_tables.ROOT).as_posix() for f in shipped_tables.build_files()]
    assert "service/core/solve/steps.py" in names
    assert not [n for n in names if n.startswith("service/core/box/")]
