"""Which container engine the tests (and a developer) use, and how to call it.

The decision is scripts/container-runtime.sh's: a working Docker engine as it is, otherwise podman
with runc, a project-local containers.conf and a local stand-in base image (the script installs
and builds what is missing). This module runs the script and turns its settings into argv lists.

    python tests/container/engine.py        # prints the command prefix and the build arguments
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SETUP_SCRIPT = REPO_ROOT / "scripts" / "container-runtime.sh"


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
