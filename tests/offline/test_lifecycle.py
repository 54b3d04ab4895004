"""A build's life: it beats all along, it ends once and as whoever ended it said, it stops
quickly and quietly when cancelled, and it leaves no process behind when killed."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import pytest

import offline.build as build_mod
import offline.heartbeat as heartbeat_mod
from offline.build import BuildCancelled, BuildParams, run_build
from offline.grid import GridSpec
from offline.workers import build_pool
from service.store import db, repository
from service.store.models import BuildJob, JobState, TableSet
from tests.api.conftest import wait_for

HAND = "allegro_right"
# 3 × 3 samples: a build's whole life, quick once the kernels are loaded.
TINY = BuildParams(
    grid=GridSpec(0.02, 0.04, 0.01, 0.04, 0.06, 0.01),
    workers=1,
    off_grid_samples=5,
    physics_samples=0,
)
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'grasp.db'}"
    db.upgrade_to_head(url)
    return url


def _factory(url: str):  # type: ignore[no-untyped-def]
    return db.make_session_factory(db.make_engine(url))


def _queued_job(url: str) -> str:
    with _factory(url).begin() as session:
        return repository.create_job(session, HAND, TINY.as_dict()).id


def _ended(url: str, job_id: str) -> tuple[str, str | None, str | None]:
    """(job state, its error, the status of its table set or None)."""
    with _factory(url)() as session:
        job = repository.get_job(session, job_id)
        version = job.table_set_version
        status = None if version is None else repository.get_table_set(session, version).status
        return job.state, job.error, status


@pytest.fixture
def fast_beats(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(heartbeat_mod, "HEARTBEAT_SECONDS", 0.05)


def _slow_kernels(monkeypatch: pytest.MonkeyPatch, before: object = None, seconds: float = 3.0):  # type: ignore[no-untyped-def]
    """Make the kernel phase last ``seconds`` (as a cold compile does), calling ``before``."""

    def slow(hand: str, on_step: object = None) -> float:
        if callable(before):
            before()
        time.sleep(seconds)
        return seconds

    monkeypatch.setattr(build_mod, "warm_kernels", slow)


def test_a_long_phase_keeps_beating_past_the_watchdog(
    url: str, fast_beats: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The kernel phase lasts 6 × the watchdog's limit; a watchdog checks all along.
    _slow_kernels(monkeypatch, seconds=3.0)
    job_id = _queued_job(url)
    stop = threading.Event()
    declared_dead: list[str] = []

    def watchdog() -> None:
        factory = _factory(url)
        while not stop.wait(0.1):
            with factory.begin() as session:
                declared_dead.extend(
                    repository.mark_stale_jobs_failed(session, timedelta(seconds=0.5))
                )

    thread = threading.Thread(target=watchdog)
    thread.start()
    try:
        version, _ = run_build(TINY, url, job_id)
    finally:
        stop.set()
        thread.join()
    assert declared_dead == []
    assert _ended(url, job_id) == ("succeeded", None, "ready")
    with _factory(url)() as session:
        assert repository.active_version(session, HAND) == version
        job = repository.get_job(session, job_id)
        assert job.message == f"published table set {version}"


def test_the_kernel_phase_is_named_in_the_job(
    url: str, fast_beats: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[str | None] = []
    job_id = _queued_job(url)

    def look() -> None:
        time.sleep(0.2)  # a beat or two
        with _factory(url)() as session:
            seen.append(repository.get_job(session, job_id).message)

    _slow_kernels(monkeypatch, before=look, seconds=0.2)
    run_build(TINY, url, job_id)
    assert seen and "compiled kernels" in str(seen[0])


@pytest.mark.parametrize(
    ("end", "state", "set_status", "reason"),
    [
        ("cancel", "cancelled", "cancelled", "cancelled through the API"),
        ("watchdog", "failed", "failed", "no heartbeat"),
    ],
)
def test_a_job_ended_elsewhere_stops_the_build_and_keeps_its_end(
    url: str,
    fast_beats: None,
    monkeypatch: pytest.MonkeyPatch,
    end: str,
    state: str,
    set_status: str,
    reason: str,
) -> None:
    job_id = _queued_job(url)

    def end_it() -> None:
        with _factory(url).begin() as session:
            if end == "cancel":
                repository.end_job(
                    session, job_id, JobState.CANCELLED, error="cancelled through the API"
                )
            else:
                later = repository.get_job(session, job_id).heartbeat_at + timedelta(minutes=5)  # type: ignore[operator]
                repository.mark_stale_jobs_failed(session, timedelta(minutes=1), now=later)

    # The phase would last a minute: the heartbeat must interrupt it.
    _slow_kernels(monkeypatch, before=end_it, seconds=60.0)
    start = time.monotonic()
    with pytest.raises(BuildCancelled, match=f"was {state} elsewhere"):
        run_build(TINY, url, job_id)
    assert time.monotonic() - start < 30  # a generous bound: interrupted, not slept out
    job_state, error, status = _ended(url, job_id)
    assert (job_state, status) == (state, set_status)
    assert reason in (error or "")
    with _factory(url)() as session:
        assert repository.active_version(session, HAND) is None


def test_a_job_cancelled_while_queued_never_starts(url: str) -> None:
    job_id = _queued_job(url)
    with _factory(url).begin() as session:
        repository.end_job(session, job_id, JobState.CANCELLED, error="changed my mind")
    with pytest.raises(BuildCancelled, match="is cancelled"):
        run_build(TINY, url, job_id)
    assert _ended(url, job_id) == ("cancelled", "changed my mind", None)
    with _factory(url)() as session:
        assert repository.list_table_sets(session) == []


def test_a_cancel_that_wins_the_race_with_publishing_publishes_nothing(
    url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    job_id = _queued_job(url)
    check = build_mod.check_publishable

    def cancel_then_check(stats, threshold):  # type: ignore[no-untyped-def]
        with _factory(url).begin() as session:
            repository.end_job(session, job_id, JobState.CANCELLED, error="too late?")
        check(stats, threshold)

    monkeypatch.setattr(build_mod, "check_publishable", cancel_then_check)
    with pytest.raises(BuildCancelled, match="was cancelled elsewhere"):
        run_build(TINY, url, job_id)
    assert _ended(url, job_id) == ("cancelled", "too late?", "cancelled")
    with _factory(url)() as session:
        assert repository.active_version(session, HAND) is None


def test_a_build_without_activation_publishes_but_serves_the_old_set(url: str) -> None:
    first, _ = run_build(TINY, url)
    second, summary = run_build(TINY, url, activate=False)
    assert summary["activated"] is False
    with _factory(url)() as session:
        assert repository.get_table_set(session, second).status == "ready"
        assert repository.active_version(session, HAND) == first


def test_progress_is_stored_with_a_sensible_precision(url: str) -> None:
    job_id = _queued_job(url)
    with _factory(url).begin() as session:
        repository.start_job(session, job_id, os.getpid())
        repository.heartbeat(session, job_id, 0.1 + 0.2 - 0.004, "x")  # 0.29600000000000004
        assert repository.get_job(session, job_id).progress == 0.296


def _worker_signals() -> tuple[str, str]:
    """What SIGTERM and SIGINT do in a pool worker, by name (a handler does not pickle)."""
    return tuple(  # type: ignore[return-value]
        getattr(h, "name", "a handler")
        for h in (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT))
    )


def test_pool_workers_do_not_inherit_the_builds_signal_handlers() -> None:
    def handler(signum: int, frame: object) -> None:
        raise BuildCancelled("the parent's")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        pool = build_pool(1)
        try:
            term, interrupt = pool.submit(_worker_signals).result(timeout=60)
        finally:
            pool.shutdown()
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert (term, interrupt) == ("SIG_IGN", "SIG_IGN")


# --- the real builder as a process ---------------------------------------------------------


@pytest.fixture
def builder(url: str) -> Iterator[subprocess.Popen[str]]:
    """``python -m offline build`` on the paper's 1 mm grid, two workers (a sweep long enough
    to act on mid-way); whatever a failing test leaves of it is killed."""
    env = {**os.environ, "GRASP_DATABASE_URL": url, "GRASP_LOG_FORMAT": "json"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "offline", "build", "--workers", "2"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    yield proc
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _children(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry))
    return found


def _state(pid: int) -> str | None:
    """The process's state letter (R, S, T, Z, ...), None once it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def _alive(pid: int) -> bool:
    """Running or stopped; a zombie (dead, not yet reaped by init) counts as gone."""
    return _state(pid) not in (None, "Z", "X")


def _ignores_sigterm(pid: int) -> bool:
    """The worker's initializer has run: it ignores SIGTERM only after asking to die with
    its parent, so a worker stopped before that would outlive a SIGKILLed builder."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    ignored = next(line for line in status.splitlines() if line.startswith("SigIgn:"))
    return bool(int(ignored.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def _sweeping_workers(proc: subprocess.Popen[str]) -> list[int]:
    workers = wait_for(lambda: len(kids := _children(proc.pid)) >= 2 and kids, timeout=120)
    wait_for(lambda: all(_ignores_sigterm(w) for w in workers), timeout=60)
    assert proc.poll() is None
    return workers  # type: ignore[no-any-return]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_to_the_build_ends_it_cancelled_quietly_with_its_workers(
    url: str, builder: subprocess.Popen[str]
) -> None:
    proc = builder
    workers = _sweeping_workers(proc)
    os.killpg(proc.pid, signal.SIGTERM)  # what a server's cancel or stop sends
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 4, err
    assert "Traceback" not in err, err
    (cancelled,) = [line for line in map(json.loads, err.splitlines()) if "reason" in line]
    assert (cancelled["msg"], cancelled["reason"]) == ("build cancelled", "stopped by SIGTERM")
    wait_for(lambda: not any(_alive(w) for w in workers), timeout=30)
    with _factory(url)() as session:
        (job,) = repository.recent_jobs(session, HAND, 5)
        assert job.state == "cancelled"
        version = job.table_set_version
        assert version is not None and repository.get_table_set(session, version).status == (
            "cancelled"
        )


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_build_killed_with_sigkill_leaves_no_process_behind(
    builder: subprocess.Popen[str],
) -> None:
    proc = builder
    workers = _sweeping_workers(proc)
    for worker in workers:  # frozen mid-task: they cannot finish and exit by themselves
        os.kill(worker, signal.SIGSTOP)
    wait_for(lambda: all(_state(w) == "T" for w in workers), timeout=30)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)  # not communicate(): live workers would hold its pipes open
    try:
        wait_for(lambda: not any(_alive(w) for w in workers), timeout=30)
    finally:
        for worker in workers:
            if _alive(worker):
                os.kill(worker, signal.SIGKILL)


def test_cli_report_and_activate_refuse_with_a_sentence(
    url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from offline.cli import main

    ready, _ = run_build(TINY, url)
    job_id = _queued_job(url)
    _slow_kernels(
        monkeypatch,
        before=lambda: _end_job(url, job_id, "cancelled through the API"),
        seconds=60.0,
    )
    with pytest.raises(BuildCancelled):
        run_build(TINY, url, job_id)
    cancelled = _factory(url)().get(BuildJob, job_id).table_set_version  # type: ignore[union-attr]
    assert (
        main(["report", str(cancelled), "--out", str(tmp_path / "r"), "--database-url", url]) == 2
    )
    err = capsys.readouterr().err
    assert f"table set {cancelled} is cancelled" in err and "only a ready set" in err
    assert not (tmp_path / "r").exists()
    with _factory(url).begin() as session:  # as if built by another version of the hand model
        session.get(TableSet, ready).hand_model = '{"name": "allegro_right"}'  # type: ignore[union-attr]
    assert main(["activate", str(ready), "--database-url", url]) == 2
    assert "another 'allegro_right' model" in capsys.readouterr().err


def _end_job(url: str, job_id: str, reason: str) -> None:
    with _factory(url).begin() as session:
        repository.end_job(session, job_id, JobState.CANCELLED, error=reason)


def test_a_second_sigterm_does_not_break_off_the_clean_up(url: str) -> None:
    job_id = _queued_job(url)
    with _factory(url).begin() as session:
        repository.start_job(session, job_id, os.getpid())
    cleaned_up = False
    with heartbeat_mod.Heartbeat(_factory(url), job_id):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # interrupted by the handler
        except BuildCancelled:
            os.kill(os.getpid(), signal.SIGTERM)  # the server's and the heartbeat's both come
            time.sleep(0.2)  # a clean-up step the second one must not interrupt
            cleaned_up = True
    assert cleaned_up
