"""The builder logs as the server does: one record per line on stderr (JSON by default, plain
with ``GRASP_LOG_FORMAT=plain``), progress as periodic lines, the summary as one line, nothing
on stdout unless asked, and a cancel as one line without a traceback."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from offline.progress import ProgressLog
from tests.api.conftest import wait_for

ROOT = Path(__file__).resolve().parents[2]
# 3 × 3 samples, as TINY in test_lifecycle: quick with the kernels cached.
TINY = [
    "--resolution", "0.01", "--height-min", "0.02", "--height-max", "0.04",
    "--width-min", "0.04", "--width-max", "0.06", "--workers", "1", "--off-grid-samples", "5",
    "--grasp-type", "planar",
]  # fmt: skip
PLAIN_LINE = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z (debug|info|warning|error) \S+ ")


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRASP_LOG_")}
    return {**env, "GRASP_DATABASE_URL": f"sqlite:///{tmp_path / 'grasp.db'}", **extra}


def _build(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "offline", "build", *TINY, *args], cwd=ROOT,
        env=_env(tmp_path, **env), capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


def test_a_build_logs_json_lines_by_default(tmp_path: Path) -> None:
    out = _build(tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout == ""  # the server's stdout gets no summary dump
    records = [json.loads(line) for line in out.stderr.splitlines()]
    assert all({"ts", "level", "logger", "msg"} <= set(r) for r in records)
    assert all(r["ts"].endswith("Z") for r in records)
    progress = [r for r in records if r["msg"] == "build progress"]
    assert progress and progress[0]["progress"] == 0.0 and "phase" in progress[0]
    assert [r["progress"] for r in progress] == sorted(r["progress"] for r in progress)
    (summary,) = [r for r in records if "timings" in r]
    assert summary["msg"].startswith("published table set 1: ")
    assert summary["version"] == 1 and summary["stats"]["n_regions"] > 0
    assert not any("setup plugin" in r["msg"] for r in records)  # alembic's start-up banner


def test_plain_lines_for_people_and_the_summary_as_one_json_line_on_request(
    tmp_path: Path,
) -> None:
    out = _build(tmp_path, "--json", GRASP_LOG_FORMAT="plain")
    assert out.returncode == 0, out.stderr
    lines = out.stderr.splitlines()
    assert lines and all(PLAIN_LINE.match(line) for line in lines), out.stderr
    assert not any(line.startswith("{") for line in lines)
    assert any(" build progress " in line for line in lines)
    (summary_line,) = [line for line in lines if "published table set" in line]
    assert "stats=…" in summary_line and len(summary_line) < 400
    (stdout_line,) = out.stdout.splitlines()
    assert json.loads(stdout_line)["version"] == 1


def test_a_refused_build_logs_one_line_without_a_traceback(tmp_path: Path) -> None:
    out = _build(tmp_path, "--job-id", "no-such-job")
    assert out.returncode == 2, out.stderr
    (record,) = [json.loads(line) for line in out.stderr.splitlines() if "reason" in line]
    assert record["msg"] == "build refused" and record["level"] == "error"
    assert "Traceback" not in out.stderr


@pytest.fixture
def slow_builder(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[subprocess.Popen[str]]:
    """The default 1 mm grid on one worker: it sweeps long enough to cancel."""
    env = _env(tmp_path, GRASP_LOG_FORMAT=request.param)
    proc = subprocess.Popen(
        [sys.executable, "-m", "offline", "build", "--workers", "1"], cwd=ROOT, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    yield proc
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _read_lines(stream: Any) -> tuple[list[str], threading.Thread]:
    """The lines of ``stream`` as they come, and the thread reading them (join it for all)."""
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(stream), daemon=True)
    reader.start()
    return lines, reader


@pytest.mark.parametrize("slow_builder", ["json", "plain"], indirect=True)
def test_a_cancelled_build_logs_one_line_and_no_traceback(
    slow_builder: subprocess.Popen[str],
) -> None:
    proc = slow_builder
    err, reader = _read_lines(proc.stderr)
    wait_for(lambda: any("swept" in line for line in err) or proc.poll() is not None, timeout=120)
    assert proc.poll() is None, "".join(err)
    os.killpg(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=30) == 4, "".join(err)
    reader.join(timeout=30)
    assert proc.stdout is not None and proc.stdout.read() == ""
    text = "".join(err)
    assert "Traceback" not in text and "Logging error" not in text, text
    (cancelled,) = [line for line in err if "build cancelled" in line]
    assert "stopped by SIGTERM" in cancelled


# --- the progress log ----------------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _logged(caplog: pytest.LogCaptureFixture) -> list[tuple[float, str | None]]:
    return [(r.progress, r.phase) for r in caplog.records if r.msg == "build progress"]  # type: ignore[attr-defined]


def test_progress_is_logged_per_phase_per_step_and_when_due(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level("INFO", logger="offline.build")
    clock = Clock()
    progress = ProgressLog("job", step=0.1, seconds=5.0, clock=clock)
    progress(0.0, "sweeping")  # a new phase: always
    for done in range(1, 9):  # steps of 0.03: a line once 0.1 of the build more is done
        progress(0.03 * done, f"swept {done}/10", milestone=False)
    assert _logged(caplog) == [(0.0, "sweeping"), (0.12, "swept 4/10"), (0.24, "swept 8/10")]
    caplog.clear()
    progress.tick()  # not due yet
    clock.now = 5.0
    progress.tick()  # a long step: the state again, so the log shows the build is alive
    progress(0.27, "swept 9/10", milestone=False)  # logged just now: skipped
    progress(0.8, "fitting")
    assert _logged(caplog) == [(0.24, "swept 8/10"), (0.8, "fitting")]


def test_a_cancel_raised_during_a_log_write_ends_the_build(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # As when SIGTERM's handler runs while the main thread is inside a log write.
    import io
    import logging

    from offline.heartbeat import BuildCancelled
    from service.logs import UninterruptedStreamHandler

    class Interrupted(io.StringIO):
        def write(self, text: str) -> int:
            if text.startswith("{"):
                raise BuildCancelled("stopped by SIGTERM")
            return super().write(text)

    stream = Interrupted()
    handler = UninterruptedStreamHandler(stream)
    logger = logging.getLogger("test.interrupted")
    logger.addHandler(handler)
    logger.propagate = False
    handler.setFormatter(logging.Formatter('{"msg": "%(message)s"}'))
    try:
        with pytest.raises(BuildCancelled):
            logger.warning("build progress")
    finally:
        logger.removeHandler(handler)
    assert "Logging error" not in capsys.readouterr().err
    assert stream.getvalue() == "\n"  # the cut line is ended; nothing else was written
