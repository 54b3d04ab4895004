"""Repository behaviour on a freshly migrated SQLite file: round trips and the lifecycle rules."""

from __future__ import annotations

import json
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker

from service.store import db, repository
from service.store.errors import (
    HandModelMismatch,
    HandNotFound,
    JobAlreadyRunning,
    JobNotFound,
    TableSetActive,
    TableSetImmutable,
    TableSetIncomplete,
    TableSetNotFound,
    TableSetNotReady,
)
from service.store.models import BuildJob, JobState, Sample, TableSetStatus, utcnow

HAND = "allegro_right"
HEIGHTS = [0.01, 0.02, 0.03]
WIDTHS = [0.01, 0.02, 0.03, 0.04]
REGION = {
    "index": 0,
    "bounds": {"height": [0.01, 0.03], "width": [0.01, 0.04], "note": "all"},
    "coef_x": np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
    "coef_y": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
    "coef_z": [-1.0, 0.0, 0.0, 0.0, 0.0, 0.07],
    "max_error": {"x": np.float32(1e-4), "y": 2e-4, "z": 3e-4},
    "rms_error": {"x": 1e-5, "y": 2e-5, "z": 3e-5},
    "n_samples": np.int64(12),
}


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    url = f"sqlite:///{tmp_path / 'store.db'}"
    db.upgrade_to_head(url)
    engine = db.make_engine(url)
    yield engine
    engine.dispose()


@pytest.fixture
def factory(engine: Engine) -> sessionmaker[Session]:
    factory = db.make_session_factory(engine)
    with factory.begin() as session:
        repository.upsert_hand(session, HAND, json.dumps({"name": HAND}))
    return factory


def grid_columns(heights: list[float], widths: list[float], seed: int = 0) -> dict[str, Any]:
    """Sample columns for every grid point, as the builder would pass them (numpy arrays)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(len(heights)), np.arange(len(widths)), indexing="ij")
    n = i.size
    feasible = np.arange(n) % 3 != 0
    return {
        "i": i.ravel(),
        "j": j.ravel(),
        "height": np.asarray(heights)[i.ravel()],
        "width": np.asarray(widths)[j.ravel()],
        "feasible": feasible,
        "status": np.where(feasible, 0, 2).astype(np.int32),
        "region": np.where(feasible, 0.0, np.nan),
        "ref_x": rng.normal(size=n),
        "ref_y": rng.normal(size=n),
        "ref_z": rng.normal(size=n),
        "q": np.where(feasible, rng.random(n), 0.0),
        "q_hand": rng.random(n),
        "q_fingertips": rng.random(n),
        "q_height": rng.random(n),
        "allowed_height": rng.random(n),
        "joints": rng.normal(size=(n, 16)),
    }


def build(
    factory: sessionmaker[Session],
    *,
    finish: bool = True,
    seed: int = 0,
    hand: str = HAND,
    grasp_type: str | None = None,
) -> int:
    """A table set on the small grid with every sample and one region; ready if ``finish``."""
    params: dict[str, Any] = {"threshold": 1e-3}
    if grasp_type is not None:
        params["grasp_type"] = grasp_type
    with factory.begin() as session:
        version = repository.create_table_set(session, hand, params, np.array(HEIGHTS), WIDTHS)
        repository.insert_samples(session, version, grid_columns(HEIGHTS, WIDTHS, seed))
        repository.insert_regions(session, version, [REGION])
        if finish:
            repository.finish_table_set(
                session,
                version,
                stats={"q_ratio_median": np.float64(0.995), "worst": np.nan},
                timings={"sweep": 1.5},
                domain={"boundary": [[0.01, 0.2], [0.2, 0.01]]},
                partition={"curves": []},
            )
    return version


def test_hand_upsert_replaces_the_model(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        created = repository.get_hand(session, HAND).created_at
        repository.upsert_hand(session, HAND, '{"name": "allegro_right", "v": 2}')
    with factory() as session:
        hand = repository.get_hand(session, HAND)
        assert json.loads(hand.model_json)["v"] == 2
        assert hand.created_at == created
        assert hand.updated_at >= created
        assert hand.created_at.utcoffset() == timedelta(0)
        assert [h.name for h in repository.list_hands(session)] == [HAND]
        with pytest.raises(HandNotFound):
            repository.get_hand(session, "nobody")
    with factory() as session, pytest.raises(ValueError):
        repository.upsert_hand(session, HAND, "not json")


def test_table_set_round_trip(factory: sessionmaker[Session]) -> None:
    version = build(factory)
    columns = grid_columns(HEIGHTS, WIDTHS)
    with factory() as session:
        table_set = repository.get_table_set(session, version)
        assert table_set.status == "ready"
        assert table_set.hand == HAND
        assert table_set.grid_heights == HEIGHTS
        assert table_set.grid_widths == WIDTHS
        assert (table_set.n_samples, table_set.n_regions) == (12, 1)
        assert table_set.n_feasible == int(columns["feasible"].sum())
        assert table_set.stats == {"q_ratio_median": 0.995, "worst": None}
        assert table_set.params == {"threshold": 1e-3}
        assert table_set.finished_at is not None and table_set.finished_at >= table_set.created_at
        assert len(table_set.hand_sha256) == 64

        samples = repository.load_samples(session, version, offset=0, limit=100)
        assert [(s.i, s.j) for s in samples] == [(i, j) for i in range(3) for j in range(4)]
        first = samples[1]
        assert first.height == HEIGHTS[0] and first.width == WIDTHS[1]
        assert first.joints == pytest.approx(columns["joints"][1].tolist())
        assert first.ref_x == pytest.approx(columns["ref_x"][1])
        assert samples[0].region is None and samples[1].region == 0
        assert samples[0].q_table is None and samples[0].table_valid is None

        page = repository.load_samples(session, version, offset=5, limit=4)
        assert [(s.i, s.j) for s in page] == [(1, 1), (1, 2), (1, 3), (2, 0)]
        assert repository.count_samples(session, version) == 12
        assert repository.count_samples(session, version, feasible=False) == 4

        (region,) = repository.load_regions(session, version)
        assert region.coef_x == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        assert region.bounds == REGION["bounds"]
        assert region.max_error["x"] == pytest.approx(1e-4)
        assert region.n_samples == 12


def test_sample_columns_come_back_as_arrays(factory: sessionmaker[Session]) -> None:
    version = build(factory)
    columns = grid_columns(HEIGHTS, WIDTHS)
    with factory() as session:
        arrays = repository.load_sample_columns(session, version)
    np.testing.assert_array_equal(arrays["joints"], columns["joints"])
    np.testing.assert_array_equal(arrays["ref_z"], columns["ref_z"])
    np.testing.assert_array_equal(arrays["feasible"], columns["feasible"])
    np.testing.assert_array_equal(arrays["region"], np.where(columns["feasible"], 0, -1))
    assert np.isnan(arrays["q_table"]).all()
    assert arrays["i"].dtype == np.int64


def test_non_finite_values_are_stored_as_null(factory: sessionmaker[Session]) -> None:
    columns = grid_columns([0.01], [0.01, 0.02])
    columns["ref_x"] = np.array([np.nan, 0.5])
    columns["joints"] = [None, [np.inf, *([0.0] * 15)]]
    columns["q_table"] = [None, 0.9]
    columns["table_valid"] = [None, True]
    with factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, [0.01], [0.01, 0.02])
        repository.insert_samples(session, version, columns)
    with factory() as session:
        first, second = repository.load_samples(session, version)
    assert first.ref_x is None and first.joints is None and first.q_table is None
    assert second.joints is not None and second.joints[0] is None and second.joints[1] == 0.0
    assert second.table_valid is True and first.table_valid is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"bogus": [1, 2]}, "unknown sample columns"),
        ({"q": [0.1]}, "differ in length"),
        ({"q": np.zeros((2, 2))}, "shape"),
        ({"i": [0.5, 1.0]}, "non-integer"),
        ({"height": [np.nan, 0.01]}, "non-finite"),
    ],
)
def test_insert_samples_rejects_bad_columns(
    factory: sessionmaker[Session], change: dict[str, Any], message: str
) -> None:
    columns = {**grid_columns([0.01], [0.01, 0.02]), **change}
    with factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, [0.01], [0.01, 0.02])
    with factory() as session, pytest.raises(ValueError, match=message):
        repository.insert_samples(session, version, columns)
    columns = grid_columns([0.01], [0.01, 0.02])
    del columns["q_height"]
    with factory() as session, pytest.raises(ValueError, match="required"):
        repository.insert_samples(session, version, columns)


def test_finish_refuses_a_set_with_missing_samples(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, HEIGHTS, WIDTHS)
        partial = {k: v[:5] for k, v in grid_columns(HEIGHTS, WIDTHS).items()}
        repository.insert_samples(session, version, partial)
    with factory() as session, pytest.raises(TableSetIncomplete, match="5 samples"):
        repository.finish_table_set(session, version, None, None, None, None)


def test_a_ready_set_is_immutable(factory: sessionmaker[Session]) -> None:
    version = build(factory)
    with factory() as session:
        with pytest.raises(TableSetImmutable):
            repository.insert_samples(session, version, grid_columns([0.5], [0.5]))
        with pytest.raises(TableSetImmutable):
            repository.insert_regions(session, version, [{**REGION, "index": 1}])
        with pytest.raises(TableSetImmutable):
            repository.finish_table_set(session, version, None, None, None, None)
        with pytest.raises(TableSetImmutable):
            repository.fail_table_set(session, version, "too late")


def test_activation_refuses_sets_that_are_not_ready(factory: sessionmaker[Session]) -> None:
    building = build(factory, finish=False)
    failed = build(factory, finish=False)
    with factory.begin() as session:
        repository.fail_table_set(session, failed, "solver exploded")
    with factory() as session:
        assert repository.get_table_set(session, failed).error == "solver exploded"
        with pytest.raises(TableSetNotReady, match="'building'"):
            repository.activate(session, HAND, building)
        with pytest.raises(TableSetNotReady, match="'failed'"):
            repository.activate(session, HAND, failed)
        with pytest.raises(TableSetNotFound):
            repository.activate(session, HAND, 999)
        assert repository.active_version(session, HAND) is None


def test_activation_refuses_another_hands_set(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        repository.upsert_hand(session, "other_hand", "{}")
    version = build(factory, hand="other_hand")
    with factory() as session, pytest.raises(TableSetNotFound, match="allegro_right"):
        repository.activate(session, HAND, version)


def test_flipping_the_pointer_leaves_the_previous_set_intact(
    factory: sessionmaker[Session],
) -> None:
    first = build(factory, seed=1)
    with factory.begin() as session:
        assert repository.activate(session, HAND, first) is None
    with factory() as session:
        before = repository.load_sample_columns(session, first)
        regions_before = [(r.index, r.coef_x) for r in repository.load_regions(session, first)]

    second = build(factory, seed=2)
    with factory.begin() as session:
        assert repository.activate(session, HAND, second) == first
    with factory() as session:
        assert repository.active_version(session, HAND) == second
        after = repository.load_sample_columns(session, first)
        assert [(r.index, r.coef_x) for r in repository.load_regions(session, first)] == (
            regions_before
        )
        assert repository.get_table_set(session, first).status == "ready"
    for name, values in before.items():
        np.testing.assert_array_equal(after[name], values, err_msg=name)

    with factory.begin() as session:  # rollback
        assert repository.activate(session, HAND, first) == second
    with factory() as session:
        assert repository.active_version(session, HAND) == first


def test_readers_never_see_a_half_written_set(factory: sessionmaker[Session]) -> None:
    writer = factory()
    version = repository.create_table_set(writer, HAND, {}, HEIGHTS, WIDTHS)
    repository.insert_samples(writer, version, grid_columns(HEIGHTS, WIDTHS))
    writer.flush()
    try:
        with factory() as reader:  # another connection, while the writer's transaction is open
            assert repository.list_table_sets(reader) == []
            assert repository.count_samples(reader, version) == 0
    finally:
        writer.rollback()
        writer.close()


def test_a_transaction_that_raises_midway_leaves_nothing(factory: sessionmaker[Session]) -> None:
    with pytest.raises(RuntimeError, match="killed"), factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, HEIGHTS, WIDTHS)
        repository.insert_samples(session, version, grid_columns(HEIGHTS, WIDTHS))
        repository.insert_regions(session, version, [REGION])
        raise RuntimeError("killed in the middle")
    with pytest.raises(ValueError), factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, HEIGHTS, WIDTHS)
        repository.insert_regions(session, version, [{**REGION, "coef_x": [1.0]}])
    with factory() as session:
        assert repository.list_table_sets(session) == []
        assert session.scalars(select(Sample)).first() is None


def test_delete_refuses_the_active_set_and_cascades_otherwise(
    factory: sessionmaker[Session],
) -> None:
    old, new = build(factory), build(factory)
    with factory.begin() as session:
        repository.activate(session, HAND, new)
    with factory() as session, pytest.raises(TableSetActive):
        repository.delete_table_set(session, new)
    with factory.begin() as session:
        repository.delete_table_set(session, old)
    with factory() as session:
        assert [t.version for t in repository.list_table_sets(session, hand=HAND)] == [new]
        assert repository.count_samples(session, old) == 0
        assert repository.load_regions(session, old) == []
        assert repository.count_samples(session, new) == 12
    newest = build(factory)
    assert newest > new  # a deleted version number is never reused


def test_bulk_insert_of_the_full_grid(factory: sessionmaker[Session]) -> None:
    sizes = (np.arange(1, 201) * 1e-3).tolist()
    columns = grid_columns(sizes, sizes)
    with factory.begin() as session:
        version = repository.create_table_set(session, HAND, {}, sizes, sizes)
        assert repository.insert_samples(session, version, columns) == 40_000
        repository.finish_table_set(session, version, None, None, None, None)
    with factory() as session:
        assert repository.get_table_set(session, version).n_samples == 40_000
        (last,) = repository.load_samples(session, version, offset=39_999, limit=1)
        assert (last.i, last.j, last.height, last.width) == (199, 199, 0.2, 0.2)
        assert last.joints == pytest.approx(columns["joints"][-1].tolist())


def test_job_lifecycle(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        job = repository.create_job(session, HAND, {"resolution": np.float64(0.005)})
        assert job.state == "queued" and job.progress == 0.0 and len(job.id) == 32
        assert repository.running_job(session).id == job.id  # type: ignore[union-attr]
        with pytest.raises(JobAlreadyRunning):
            repository.create_job(session, HAND, {})
        repository.update_job(session, job.id, state="running", pid=1234)
        assert repository.heartbeat(session, job.id, 0.5, "sweeping") == "running"
    with factory.begin() as session:
        job = repository.get_job(session, job.id)
        assert (job.pid, job.progress, job.message) == (1234, 0.5, "sweeping")
        assert job.started_at is not None and job.heartbeat_at is not None
        assert job.params == {"resolution": 0.005}
        repository.update_job(session, job.id, state="cancelled")
        assert repository.heartbeat(session, job.id, 0.6) == "cancelled"  # the build should stop
    with factory() as session:
        job = repository.get_job(session, job.id)
        assert job.finished_at is not None and job.message == "sweeping"
        assert repository.running_job(session) is None
        with pytest.raises(ValueError, match="updatable"):
            repository.update_job(session, job.id, hand="x")
        with pytest.raises(ValueError):
            repository.update_job(session, job.id, state="exploded")
        with pytest.raises(ValueError):
            repository.heartbeat(session, job.id, 1.5)
        with pytest.raises(JobNotFound):
            repository.get_job(session, "0" * 32)
        with pytest.raises(JobNotFound):
            repository.heartbeat(session, "0" * 32, 0.1)


def test_stale_jobs_are_failed_with_their_table_sets(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        job = repository.create_job(session, HAND, {})
        version = repository.create_table_set(session, HAND, {}, HEIGHTS, WIDTHS, job_id=job.id)
        repository.update_job(session, job.id, state="running", table_set_version=version)
        repository.heartbeat(session, job.id, 0.3)
    later = utcnow() + timedelta(minutes=10)
    with factory.begin() as session:  # heartbeat 10 min ago, cutoff 1 h: alive
        assert repository.mark_stale_jobs_failed(session, timedelta(hours=1), now=later) == []
    with factory.begin() as session:  # cutoff 5 min: dead
        assert repository.mark_stale_jobs_failed(session, timedelta(minutes=5), now=later) == [
            job.id
        ]
    with factory.begin() as session:
        failed = repository.get_job(session, job.id)
        assert failed.state == "failed" and "heartbeat" in (failed.error or "")
        assert repository.get_table_set(session, version).status == "failed"
        repository.create_job(session, HAND, {})  # the slot is free again


def test_a_job_that_never_heartbeat_is_stale_by_its_age(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        job = repository.create_job(session, HAND, {})
        finished = BuildJob(id="f" * 32, hand=HAND, state="succeeded", params={})
        session.add(finished)
    with factory.begin() as session:
        assert repository.mark_stale_jobs_failed(session, timedelta(minutes=5)) == []
        later = utcnow() + timedelta(minutes=6)
        assert repository.mark_stale_jobs_failed(session, timedelta(minutes=5), now=later) == [
            job.id
        ]
        assert repository.get_job(session, "f" * 32).state == "succeeded"


def test_job_creation_is_serialised_across_connections(tmp_path) -> None:
    import threading
    import time

    from service.store import db, repository
    from service.store.errors import JobAlreadyRunning

    url = f"sqlite:///{tmp_path / 'jobs.db'}"
    db.upgrade_to_head(url)
    first = db.make_session_factory(db.make_engine(url))
    second = db.make_session_factory(db.make_engine(url))
    created = threading.Event()
    outcome: list[str] = []

    def slow_creator() -> None:
        with first.begin() as session:
            repository.create_job(session, "allegro_right", {})
            created.set()
            time.sleep(0.5)  # still uncommitted while the other process asks

    thread = threading.Thread(target=slow_creator)
    thread.start()
    created.wait(5)
    try:
        with second.begin() as session:
            repository.create_job(session, "allegro_right", {})
        outcome.append("created")
    except JobAlreadyRunning:
        outcome.append("refused")
    thread.join()
    assert outcome == ["refused"]


def test_a_job_ends_once_and_whoever_ends_it_first_decides(
    factory: sessionmaker[Session],
) -> None:
    with factory.begin() as session:
        job = repository.create_job(session, HAND, {})
        assert repository.start_job(session, job.id, 4321) == "running"
        assert repository.start_job(session, job.id, 9999) == "running"  # no second start
        assert repository.get_job(session, job.id).pid == 4321
        assert repository.end_job(session, job.id, JobState.CANCELLED, error="by the API")
        # Later ends (the builder's own, the watchdog's) change nothing.
        assert not repository.end_job(session, job.id, JobState.SUCCEEDED, message="published")
        assert not repository.end_job(session, job.id, JobState.FAILED, error="SIGTERM")
        assert repository.mark_stale_jobs_failed(session, timedelta(0), now=utcnow()) == []
        assert repository.heartbeat(session, job.id, 0.9, "still here") == "cancelled"
        ended = repository.get_job(session, job.id)
        assert (ended.state, ended.error, ended.message) == ("cancelled", "by the API", None)
        assert ended.progress == 0.0 and ended.finished_at is not None
        with pytest.raises(ValueError, match="end state"):
            repository.end_job(session, job.id, JobState.RUNNING)
        with pytest.raises(JobNotFound):
            repository.end_job(session, "0" * 32, JobState.FAILED)
    with factory.begin() as session:  # a job cancelled while queued never starts
        queued = repository.create_job(session, HAND, {})
        repository.end_job(session, queued.id, JobState.CANCELLED)
        assert repository.start_job(session, queued.id, 1) == "cancelled"


def test_a_set_ends_once_failed_or_cancelled(factory: sessionmaker[Session]) -> None:
    version = build(factory, finish=False)
    with factory.begin() as session:
        assert repository.fail_table_set(
            session, version, "cancelled", status=TableSetStatus.CANCELLED
        )
        assert not repository.fail_table_set(session, version, "later failure")
        table_set = repository.get_table_set(session, version)
        assert (table_set.status, table_set.error) == ("cancelled", "cancelled")
        with pytest.raises(ValueError):
            repository.fail_table_set(session, version, "x", status=TableSetStatus.READY)


def test_a_set_keeps_the_hand_model_it_was_built_with(factory: sessionmaker[Session]) -> None:
    version = build(factory)
    with factory.begin() as session:
        built_with = repository.get_table_set(session, version).hand_model
        assert built_with == json.dumps({"name": HAND})
        assert repository.upsert_hand(session, HAND, json.dumps({"name": HAND, "v": 2}))
        assert not repository.upsert_hand(session, HAND, json.dumps({"name": HAND, "v": 2}))
        table_set = repository.get_table_set(session, version)
        assert table_set.hand_model == built_with  # the row moved on, the set did not
        repository.check_hand_model(table_set, '{ "name" : "allegro_right" }')  # same document
        with pytest.raises(HandModelMismatch, match="another 'allegro_right' model"):
            repository.check_hand_model(table_set, json.dumps({"name": HAND, "v": 2}))
        with pytest.raises(HandModelMismatch):
            repository.activate(session, HAND, version, hand_model=json.dumps({"v": 2}))
        assert repository.activate(session, HAND, version, hand_model=built_with) is None


def test_each_grasp_type_has_its_own_active_set(factory: sessionmaker[Session]) -> None:
    planar = build(factory)  # no grasp type in its parameters: the paper's
    pinch = build(factory, grasp_type="pinch")
    pinch_2 = build(factory, grasp_type="pinch")
    with factory.begin() as session:
        assert repository.get_table_set(session, planar).grasp_type == "planar"
        assert repository.activate(session, HAND, planar) is None
        assert repository.activate(session, HAND, pinch) is None  # planar's stays
        assert repository.activate(session, HAND, pinch_2) == pinch
    with factory() as session:
        assert repository.active_version(session, HAND) == planar
        assert repository.active_version(session, HAND, "pinch") == pinch_2
        assert repository.active_version(session, HAND, "tripod") is None
        assert repository.active_versions(session, HAND) == {"planar": planar, "pinch": pinch_2}
        listed = repository.list_table_sets(session, HAND, "pinch")
        assert [t.version for t in listed] == [pinch, pinch_2]
    with factory.begin() as session, pytest.raises(TableSetActive):
        repository.delete_table_set(session, pinch_2)
    with factory.begin() as session:
        repository.delete_table_set(session, pinch)  # no longer served: it goes
    with factory.begin() as session, pytest.raises(ValueError, match="unknown grasp type"):
        repository.create_table_set(session, HAND, {"grasp_type": "power"}, HEIGHTS, WIDTHS)
