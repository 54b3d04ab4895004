"""The kernel warm-up: its steps and progress, and the helper process of a cold cache."""

from __future__ import annotations

import logging
import subprocess
import sys
from typing import Any, ClassVar

import pytest
from numba import njit

from service.core import warmup
from service.core.hand.model import load_hand


class _FakePopen:
    """Records the helper's command and stdin; ends with ``returncode``."""

    started: ClassVar[list[list[str]]] = []
    returncode = 0

    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        self.argv = argv
        self.stdin = _Sink()
        _FakePopen.started.append(argv)

    def wait(self) -> int:
        return _FakePopen.returncode

    def poll(self) -> int:
        return _FakePopen.returncode


class _Sink:
    data = b""

    def write(self, data: bytes) -> int:
        _Sink.data += data
        return len(data)

    def __enter__(self) -> _Sink:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


@pytest.fixture
def fake_popen(monkeypatch: pytest.MonkeyPatch) -> type[_FakePopen]:
    _FakePopen.started = []
    _FakePopen.returncode = 0
    _Sink.data = b""
    monkeypatch.setattr(warmup.subprocess, "Popen", _FakePopen)
    return _FakePopen


def test_the_first_compile_starts_one_helper_with_the_hand(fake_popen: type[_FakePopen]) -> None:
    hand = load_hand("allegro_right")
    spawn = warmup._HelperSpawn(hand, start_helper=True)
    try:

        @njit(cache=False)
        def twice(x: float) -> float:
            return 2 * x

        twice(1.0)
        twice(1)  # a second signature: a second compile, no second helper
    finally:
        spawn.stop()
    assert len(fake_popen.started) == 1
    assert fake_popen.started[0][-3:] == ["-m", "service.core.warmup", "--helper"]
    assert _Sink.data.decode() == hand.to_json()


def test_without_a_helper_a_compile_is_reported_as_compiling(
    fake_popen: type[_FakePopen],
) -> None:
    warmup._progress.compiling = False
    spawn = warmup._HelperSpawn(load_hand("allegro_right"), start_helper=False)
    try:

        @njit(cache=False)
        def thrice(x: float) -> float:
            return 3 * x

        thrice(1.0)
    finally:
        spawn.stop()
    assert fake_popen.started == []
    assert warmup.progress().compiling


def test_the_steps_that_call_kernels_directly_give_the_request_paths_signatures() -> None:
    # The postures' and the thumb's steps exist so that the other process finds those kernels
    # in the cache; a signature of their own would be compiled for nothing.
    code = (
        "from service.core import warmup\n"
        "from service.core.postures.compute import postures_one\n"
        "from service.core.solve.ik import thumb_ik\n"
        "warmup.warm_kernels('allegro_right', helper=False)\n"
        "print(len(postures_one.signatures), len(thumb_ik.signatures))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, check=True
    )
    assert proc.stdout.split() == ["1", "1"], proc.stderr


def test_a_warm_cache_starts_no_helper_and_reports_every_step(
    fake_popen: type[_FakePopen],
) -> None:
    seen: list[warmup.WarmupProgress] = []
    warmup.warm_kernels("allegro_right", on_step=seen.append)  # tests/conftest.py warmed it
    assert fake_popen.started == []
    assert [p.done for p in seen] == list(range(1, seen[0].total + 1))
    assert seen[-1].total == len(warmup._steps(load_hand("allegro_right")))
    text = warmup.progress().describe()
    assert f"{seen[-1].total} of {seen[-1].total} steps done after" in text
    assert "loading from the cache" in text and "second process" not in text


def test_a_failed_helper_is_logged_and_its_steps_compile_here(
    fake_popen: type[_FakePopen], caplog: pytest.LogCaptureFixture
) -> None:
    fake_popen.returncode = 3
    caplog.set_level(logging.WARNING, logger="service")
    spawn = warmup._HelperSpawn(load_hand("allegro_right"), start_helper=True)
    try:

        @njit(cache=False)
        def plus(x: float) -> float:
            return x + 1

        plus(1.0)
        spawn.wait()
    finally:
        spawn.stop()
    (record,) = [r for r in caplog.records if "helper process failed" in r.getMessage()]
    assert getattr(record, "returncode", None) == 3


def test_the_helper_command_runs_its_steps_from_a_model_on_stdin() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "service.core.warmup", "--helper"],
        input=load_hand("leap_right").to_json(), capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr


def test_progress_before_any_warm_up_says_so() -> None:
    assert "not started" in warmup.WarmupProgress().describe()
    running = warmup.WarmupProgress(total=7, done=2, step="the searches", started=0.0)
    running.compiling, running.helper = True, True
    text = running.describe()
    assert text.startswith("compiling the kernels of the request path: 2 of 7 steps done")
    assert "now the searches" in text and "a second process compiles" in text
