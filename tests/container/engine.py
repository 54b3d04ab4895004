"""Which container engine the tests (and a developer) use, and how to call it.

The decision is scripts/container-runtime.sh's: a working Docker engine as it is, otherwise podman
with runc, a project-local containers.conf and a local stand-in base image (the script installs
and builds what is missing). This module runs the script and turns its settings into argv lists.

    python tests/container/engine.py        # prints the command prefix and the build arguments
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]
SETUP_SCRIPT = REPO_ROOT / "scripts" / "container-runtime.sh"
POSTGRES_CONTEXT = Path(__file__).resolve().parent / "postgres"
BUILD_TIMEOUT_S = 1800


class BuildFailed(RuntimeError):
    """An image did not build; the message ends with the build's output."""


class EngineUnavailable(RuntimeError):
    """No container engine can run on this machine; the message says why."""


@dataclass(frozen=True)
class Engine:
    name: str  # "docker" or "podman"
    prefix: tuple[str, ...]  # e.g. ("podman", "--runtime", "runc")
    build_args: tuple[str, ...]  # extra arguments for `build`
    env: dict[str, str] = field(default_factory=dict)  # extra environment (CONTAINERS_CONF)

    def argv(self, *args: str) -> list[str]:
        return [*self.prefix, *args]

    def build_argv(self, *args: str) -> list[str]:
        return [*self.prefix, "build", *self.build_args, *args]

    def environ(self) -> dict[str, str]:
        return {**os.environ, **self.env}

    def run(
        self, *args: str, check: bool = True, timeout: float | None = 120.0
    ) -> subprocess.CompletedProcess[str]:
        """Run `<engine> args...`, capturing text output; raise with the output on failure."""
        proc = subprocess.run(
            self.argv(*args),
            env=self.environ(),
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
        if check and proc.returncode != 0:
            raise subprocess.CalledProcessError(
                proc.returncode, proc.args, output=proc.stdout, stderr=proc.stderr
            )
        return proc


def parse_settings(text: str) -> dict[str, str]:
    """KEY=VALUE lines (the script's --dotenv output); values may hold spaces."""
    settings = {}
    for line in text.splitlines():
        key, sep, value = line.partition("=")
        if sep and key.isidentifier():
            settings[key] = value
    return settings


def detect(timeout: float = 900.0) -> Engine:
    """Set up (if needed) and describe the engine; raise EngineUnavailable if none can run."""
    if not SETUP_SCRIPT.exists():
        raise EngineUnavailable(f"{SETUP_SCRIPT} is missing")
    try:
        proc = subprocess.run(
            ["bash", str(SETUP_SCRIPT), "--dotenv"],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise EngineUnavailable(f"{SETUP_SCRIPT.name} did not finish: {exc}") from exc
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
        raise EngineUnavailable(
            f"no container engine can run here ({SETUP_SCRIPT.name} exited "
            f"{proc.returncode}):\n{tail}"
        )
    settings = parse_settings(proc.stdout)
    try:
        name = settings["GRASP_CONTAINER_ENGINE"]
        prefix = tuple(shlex.split(settings["GRASP_CONTAINER_CMD"]))
        build_args = tuple(shlex.split(settings.get("GRASP_CONTAINER_BUILD_ARGS", "")))
    except KeyError as exc:
        raise EngineUnavailable(f"{SETUP_SCRIPT.name} printed no {exc}: {proc.stdout!r}") from exc
    env = {"CONTAINERS_CONF": settings["CONTAINERS_CONF"]} if "CONTAINERS_CONF" in settings else {}
    return Engine(name=name, prefix=prefix, build_args=build_args, env=env)


def engine_from(fields: dict[str, Any]) -> Engine:
    """The Engine of ``dataclasses.asdict(engine)`` (as tests/container/prebuild.py stores it)."""
    return Engine(
        name=fields["name"],
        prefix=tuple(fields["prefix"]),
        build_args=tuple(fields["build_args"]),
        env=dict(fields["env"]),
    )


def _log_tail(folder: Path) -> str:
    log = folder / "log"
    return log.read_text(errors="replace")[-6000:] if log.exists() else "(no log)"


def _running(folder: Path) -> bool:
    """Whether the prebuild's process (scripts/test.sh writes its pid) is still there."""
    try:
        os.kill(int((folder / "pid").read_text()), 0)
    except (OSError, ValueError):
        return False
    return True


def prebuilt(folder: Path, needs: str, timeout: float = BUILD_TIMEOUT_S) -> dict[str, Any]:
    """The result of tests/container/prebuild.py in ``folder`` once it holds ``needs`` (or says
    why it never will); BuildFailed, with the job's log, where the job ended without it."""
    deadline = time.monotonic() + timeout
    result = folder / "result.json"
    while True:
        # before reading: whatever is written before the job ends is final
        ended = (folder / "rc").exists() or not _running(folder)
        loaded: dict[str, Any] = json.loads(result.read_text()) if result.exists() else {}
        if needs in loaded or {"failed", "unavailable"} & loaded.keys():
            return loaded
        if ended:
            rc = (folder / "rc").read_text().strip() if (folder / "rc").exists() else "killed"
            raise BuildFailed(f"prebuild.py ended ({rc}) with no {needs}:\n{_log_tail(folder)}")
        if time.monotonic() > deadline:
            raise BuildFailed(f"no {needs} within {timeout:.0f} s:\n{_log_tail(folder)}")
        time.sleep(1.0)


def _build(engine: Engine, build_args: list[str], *args: str) -> float:
    """``build`` with ``build_args`` and ``args``: its time in seconds, or BuildFailed."""
    start = time.monotonic()
    try:
        proc = subprocess.run(
            [*engine.prefix, "build", *build_args, *args],
            env=engine.environ(),
            capture_output=True,
            text=True,
            timeout=BUILD_TIMEOUT_S,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        raise BuildFailed(f"{shlex.join(args)} took over {BUILD_TIMEOUT_S} s") from exc
    if proc.returncode != 0:
        raise BuildFailed(f"{shlex.join(args)} failed:\n" + (proc.stdout + proc.stderr)[-6000:])
    return time.monotonic() - start


def build_service_image(engine: Engine, tag: str, context: Path = REPO_ROOT) -> float:
    """The Dockerfile of ``context`` built as ``tag``; seconds taken."""
    return _build(engine, list(engine.build_args), "-t", tag, "-f", str(context / "Dockerfile"),
                  str(context))  # fmt: skip


def build_postgres_standin(engine: Engine, tag: str) -> float:
    """The PostgreSQL stand-in of tests/container/postgres built as ``tag``; seconds taken."""
    # The build arguments without the host's certificate store mounted read-only (it is there
    # for pip; Debian's ssl-cert, which postgresql needs, writes into /etc/ssl/certs).
    args, build_args = list(engine.build_args), []
    while args:
        arg = args.pop(0)
        if arg in ("-v", "--volume") and args and args[0].startswith("/etc/ssl/certs:"):
            args.pop(0)
        else:
            build_args.append(arg)
    return _build(engine, build_args, "-t", tag, str(POSTGRES_CONTEXT))


def main() -> int:
    try:
        engine = detect()
    except EngineUnavailable as exc:
        print(exc, file=sys.stderr)
        return 1
    for key, value in engine.env.items():
        print(f"export {key}={shlex.quote(value)}")
    print("# engine:", engine.name)
    print("# run:   ", shlex.join(engine.prefix), "run ...")
    print("# build: ", shlex.join(engine.build_argv("-t", "grasp-service", str(REPO_ROOT))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
