"""A stand-in for ``python -m offline build`` that speaks the same job protocol.

Arguments as the real builder's (unknown ones ignored). ``FAKE_BUILD_MODE`` picks a behaviour:
``succeed`` (heartbeat for ``FAKE_BUILD_SECONDS``, then the real mini build),
``hang`` (write a building set, heartbeat until SIGTERM, then mark the job cancelled),
``ignore_term`` (as hang, but ignores SIGTERM), ``crash`` (exit 3 while running),
``silent`` (running, then no heartbeat ever again: what the watchdog is for).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from service.store import db, repository
from service.store.models import JobState
from tests.api.minibuild import HAND, build_mini


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--hand", required=True)
    parser.add_argument("--job-id", required=True)
    parser.add_argument("--no-activate", dest="activate", action="store_false")
    args, _ = parser.parse_known_args()
    url = os.environ["GRASP_DATABASE_URL"]  # as the real builder: never on the command line
    mode = os.environ.get("FAKE_BUILD_MODE", "succeed")
    seconds = float(os.environ.get("FAKE_BUILD_SECONDS", "0.5"))
    engine = db.make_engine(url)
    factory = db.make_session_factory(engine)
    job = args.job_id

    def cancelled(signum: int, frame: object) -> None:
        with factory.begin() as session:
            repository.end_job(session, job, JobState.CANCELLED, error="SIGTERM")
        raise SystemExit(4)

    signal.signal(signal.SIGTERM, signal.SIG_IGN if mode == "ignore_term" else cancelled)
    with factory.begin() as session:
        repository.start_job(session, job, os.getpid())
        repository.heartbeat(session, job, 0.0, "starting")
    if mode == "crash":
        return 3
    if mode == "silent":
        while True:
            time.sleep(1)
    if mode in ("hang", "ignore_term"):
        with factory.begin() as session:
            version = repository.create_table_set(
                session, HAND, {"fake": True}, [0.01, 0.02], [0.01, 0.02], job_id=job
            )
            repository.update_job(session, job, table_set_version=version)
        while True:
            with factory.begin() as session:
                repository.heartbeat(session, job, 0.5, "hanging")
            time.sleep(0.05)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        with factory.begin() as session:
            repository.heartbeat(session, job, 0.5, "sweeping")
        time.sleep(0.05)
    engine.dispose()
    build_mini(url, job_id=job, activate=args.activate)  # marks the job succeeded
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
