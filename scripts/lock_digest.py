"""The lock files' link to pyproject.toml: a digest of what the resolution depends on.

Each lock in requirements/ starts with ``# pyproject-digest: <sha256>`` of pyproject.toml's
requires-python, dependencies, optional-dependencies and build-system requires (canonical JSON),
so a stale lock is found without asking an index what it released today; other edits of
pyproject.toml (package data, tool settings) leave the locks current. Standard library only:
scripts/ensure-venv.sh runs it before any virtual environment exists.

    python3 scripts/lock_digest.py check        # exit 1, naming the refresh, when a lock is stale
    python3 scripts/lock_digest.py stamp FILE   # (scripts/lock.sh) write the header into FILE
    python3 scripts/lock_digest.py entry NAME FILE  # (scripts/ensure-venv.sh) NAME's pin in
                                                    # FILE with its hashes, as a lock of its own
"""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
LOCK_DIR = REPO_ROOT / "requirements"
LOCKS = ("runtime.txt", "dev.txt", "build.txt")
PREFIX = "# pyproject-digest: "
REFRESH = "scripts/lock.sh"
HEADER = (
    "# Locked with hashes by scripts/lock.sh (uv, from uv.lock); do not edit by hand.\n"
    f"# Refresh after changing pyproject.toml's dependencies: {REFRESH}\n"
)


def declared(pyproject: Path = REPO_ROOT / "pyproject.toml") -> dict[str, object]:
    """What a resolution of the project depends on, from pyproject.toml."""
    data = tomllib.loads(pyproject.read_text())
    project = data["project"]
    return {
        "requires-python": project.get("requires-python"),
        "dependencies": project.get("dependencies", []),
        "optional-dependencies": project.get("optional-dependencies", {}),
        "build-system": data.get("build-system", {}).get("requires", []),
    }


def digest(pyproject: Path = REPO_ROOT / "pyproject.toml") -> str:
    canonical = json.dumps(declared(pyproject), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def recorded(lock: Path) -> str | None:
    """The digest a lock file was made for (None: no header)."""
    for line in lock.read_text().splitlines():
        if line.startswith(PREFIX):
            return line[len(PREFIX) :].strip()
    return None


def stale_locks(
    lock_dir: Path = LOCK_DIR, pyproject: Path = REPO_ROOT / "pyproject.toml"
) -> list[str]:
    want = digest(pyproject)
    out = []
    for name in LOCKS:
        lock = lock_dir / name
        if not lock.exists():
            out.append(f"{name} (missing)")
        elif recorded(lock) != want:
            out.append(name)
    return out


def stamp(lock: Path) -> None:
    """Put the header and the current digest on top of a freshly exported lock."""
    body = [line for line in lock.read_text().splitlines(keepends=True) if not line.startswith("#")]
    while body and not body[0].strip():
        body.pop(0)
    lock.write_text(HEADER + f"{PREFIX}{digest()}\n\n" + "".join(body))


def entry(name: str, lock: Path) -> str:
    """The requirement of ``name`` in ``lock``: its pin line and its ``--hash`` continuation
    lines (empty when the lock does not pin it)."""
    lines: list[str] = []
    for line in lock.read_text().splitlines():
        if lines:
            if not line.startswith((" ", "\t")):
                break
            lines.append(line)
        elif line.split("==", 1)[0].strip().lower() == name.lower() and "==" in line:
            lines.append(line)
    return "".join(f"{line}\n" for line in lines)


def main(argv: list[str]) -> int:
    if argv[:1] == ["check"]:
        stale = stale_locks()
        if stale:
            print(
                "the locks in requirements/ are stale against pyproject.toml's dependencies "
                f"({', '.join(stale)}); refresh them with: {REFRESH}",
                file=sys.stderr,
            )
            return 1
        return 0
    if argv[:1] == ["stamp"] and len(argv) == 2:
        stamp(Path(argv[1]))
        return 0
    if argv[:1] == ["entry"] and len(argv) == 3:
        text = entry(argv[1], Path(argv[2]))
        sys.stdout.write(text)
        return 0 if text else 1
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
