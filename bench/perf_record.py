"""Measured figures into ``docs/performance.md``: one section per bench script, written by it.

Every bench script in ``bench/`` runs its ``main`` through :func:`run`, which prints as before
and, unless ``--no-record`` is on the command line, writes what it printed into its section of
``docs/performance.md`` (:func:`record`): the command, the machine, the date and the commit,
then the printed lines. Other sections are kept as they are, in a stable order (by heading);
the text above the first section (the file's header) too. Code and README quote no measured
figure: they point at that file, whose every figure a script wrote.
"""

from __future__ import annotations

import importlib.metadata
import io
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

ROOT = Path(__file__).resolve().parents[1]
PERFORMANCE = ROOT / "docs" / "performance.md"
NO_RECORD = "--no-record"
NO_RECORD_HELP = "do not write the figures into docs/performance.md"

SECTIONS = {  # section: what its script measures
    "bench_box": "ranked grasps of a box against one table answer",
    "bench_box_types": "boxes on a table answered per grasp type, and their first grasps held",
    "bench_build": "build cost against grid size",
    "bench_cancel": "how fast a cancel ends a real build, and what is left",
    "bench_continuity": "how far the wrist moves per small step of the size, and on which seams",
    "bench_core": "configurations, optimal searches and the table path, in process",
    "bench_first_run": "time to ready of `scripts/serve.sh`, from a fresh clone and restarted",
    "bench_http": "`POST /grasp` against a trivial endpoint, batches, server memory",
    "bench_load": "table `/grasp` latency while other clients send heavy requests",
    "bench_physics": "MuJoCo checks of many grasps: held fractions and their cost",
    "bench_postures": "cost of an answer's postures, one and a batch",
    "bench_store": "the paper's full grid in and out of SQLite",
    "bench_table_query": "the table path of one query, piece by piece",
}

HEADER = (
    "# Performance\n\n"
    "Every section below is written by a bench script, never by hand: each script in `bench/`\n"
    "prints its figures and writes them into its own section here (`--no-record` does not),\n"
    "with the command that ran, the machine, the date (UTC) and the commit (`+dirty`: with\n"
    "uncommitted changes to tracked files). Code and the README quote no measured figure; they\n"
    "point here. A section is as old as its date: run its command again to measure again.\n\n"
    "| section | written by | what |\n|---|---|---|\n"
    + "".join(
        f"| `{name}` | `.venv/bin/python bench/{name}.py` | {what} |\n"
        for name, what in SECTIONS.items()
    )
)


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "--no-optional-locks", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return done.stdout.strip()


def commit() -> str:
    """``git rev-parse --short HEAD``, ``+dirty`` when tracked files other than this page
    have changed (a bench run before this one may have written it)."""
    head = _git("rev-parse", "--short", "HEAD")
    if head is None:
        return "unknown"
    page = PERFORMANCE.relative_to(ROOT).as_posix()
    changed = _git("status", "--porcelain", "--untracked-files=no", "--", ".", f":!{page}")
    return f"{head}+dirty" if changed else head


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def machine() -> str:
    """CPUs this process may run on (as ``nproc``), the CPU model, Python, numpy, numba."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (
        f"{cpus} CPUs (nproc), {_cpu_model()}; Python {platform.python_version()}, "
        f"numpy {_version('numpy')}, numba {_version('numba')}"
    )


def command(argv: list[str] | None = None) -> str:
    """The command line that ran, the interpreter and script relative to the repository."""

    def short(path: str) -> str:
        absolute = Path(path).absolute()
        return str(absolute.relative_to(ROOT)) if absolute.is_relative_to(ROOT) else path

    argv = sys.argv if argv is None else argv
    return shlex.join([short(sys.executable), short(argv[0]), *argv[1:]])


def _split(text: str) -> tuple[str, dict[str, str]]:
    """The header (everything before the first ``## `` heading) and each section by heading."""
    header: list[str] = []
    sections: dict[str, list[str]] = {}
    current: list[str] = header
    fenced = False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and line.startswith("## "):
            current = sections.setdefault(line[3:].strip(), [])
        current.append(line)
    return (
        "\n".join(header).strip() + "\n",
        {k: "\n".join(v).strip() + "\n" for k, v in sections.items()},
    )


def section_text(section: str, cmd: str, lines: list[str]) -> str:
    body = "\n".join(line.rstrip() for line in lines).strip("\n")
    return (
        f"## {section}\n\n"
        f"    {cmd}\n\n"
        f"- machine: {machine()}\n"
        f"- date: {datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}\n"
        f"- commit: {commit()}\n\n"
        f"```text\n{body}\n```\n"
    )


def record(section: str, cmd: str, lines: list[str], path: Path | None = None) -> None:
    """Write (or replace) section ``section`` of ``path``: a ``## section`` heading, the
    command, the machine, the date (UTC) and the commit, then ``lines``. Other sections and
    the header are kept; the sections in a stable order (:data:`SECTIONS`, then any other by
    heading)."""
    path = PERFORMANCE if path is None else path
    text = path.read_text() if path.exists() else HEADER
    header, sections = _split(text)
    sections[section] = section_text(section, cmd, lines)
    order = sorted(sections, key=lambda name: (name not in SECTIONS, name))
    out = header + "".join("\n" + sections[name] for name in order)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(out)
    os.replace(tmp, path)


class _Tee(io.TextIOBase):
    """Writes through to ``out`` and keeps a copy of everything written."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self.copy = io.StringIO()

    def write(self, s: str) -> int:
        self.copy.write(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()

    def fileno(self) -> int:
        return self.out.fileno()

    def isatty(self) -> bool:
        return self.out.isatty()


def run(section: str, main: Callable[[], None]) -> None:
    """Run a bench's ``main``, its printed output unchanged; then, unless ``--no-record`` is
    in ``sys.argv``, write what it printed into ``section`` of docs/performance.md. A run that
    ends with a message (``SystemExit("target missed")``) is recorded with it; one that fails
    otherwise, or prints nothing (``--help``, a helper server mode), is not."""
    if NO_RECORD in sys.argv[1:]:
        main()
        return
    cmd = command()
    real = sys.stdout
    tee = _Tee(real)
    sys.stdout = tee  # type: ignore[assignment]
    outcome: list[str] = []
    finished = False
    try:
        main()
        finished = True
    except SystemExit as exc:
        if exc.code is not None and not isinstance(exc.code, int):
            outcome.append(f"exit: {exc.code}")
            finished = True
        raise
    finally:
        sys.stdout = real
        lines = tee.copy.getvalue().splitlines() + outcome
        if finished and lines:
            record(section, cmd, lines)
            print(f"recorded in {PERFORMANCE}, section {section}", file=sys.stderr)
