"""The locks in requirements/ match pyproject.toml, agree with each other, and keep the serving
install lean; the image's version label is pyproject.toml's version.

Deterministic: nothing here asks an index. Staleness is the digest each lock records of
pyproject.toml's dependency declarations (scripts/lock_digest.py); completeness of each lock's
dependency closure is uv's and pip's --require-hashes (scripts/ensure-venv.sh, the Dockerfile),
which refuse a lock missing any dependency.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO_ROOT = Path(__file__).resolve().parents[2]
LOCK_DIR = REPO_ROOT / "requirements"
PYPROJECT = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]
REFRESH = "scripts/lock.sh"

_spec = importlib.util.spec_from_file_location("lock_digest", REPO_ROOT / "scripts/lock_digest.py")
assert _spec is not None and _spec.loader is not None
lock_digest = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = lock_digest
_spec.loader.exec_module(lock_digest)


def pins(name: str, lock_dir: Path = LOCK_DIR) -> dict[str, tuple[Version, tuple[str, ...]]]:
    """A lock's pins that apply here (markers evaluated): name -> (version, sha256 hashes)."""
    text = (lock_dir / name).read_text()
    out = {}
    for entry in re.split(r"\n(?=\S)", text):
        line = entry.split("\\\n")[0].strip()
        if not line or line.startswith("#"):
            continue
        req = Requirement(line)
        if req.marker is not None and not req.marker.evaluate():
            continue
        (spec,) = req.specifier
        assert spec.operator == "==", f"{name}: {line} is not pinned"
        hashes = tuple(sorted(re.findall(r"--hash=sha256:([0-9a-f]{64})", entry)))
        assert hashes, f"{name}: {req.name} has no sha256 hash"
        out[canonicalize_name(req.name)] = (Version(spec.version), hashes)
    return out


def requirements(*extras: str) -> list[Requirement]:
    """What pyproject.toml declares for the project with these extras (self-references, as in
    dev's grasp-service[report,container], expanded)."""
    out = [Requirement(r) for r in PROJECT["dependencies"]]
    todo, seen = list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for text in PROJECT["optional-dependencies"][extra]:
            req = Requirement(text)
            if canonicalize_name(req.name) == canonicalize_name(PROJECT["name"]):
                todo.extend(req.extras)
            else:
                out.append(req)
    return out


def test_every_lock_was_made_for_pyprojects_current_declarations() -> None:
    stale = lock_digest.stale_locks()
    assert stale == [], (
        f"requirements/ is stale against pyproject.toml ({', '.join(stale)}): run {REFRESH}"
    )


@pytest.mark.parametrize(
    ("lock", "extras"),
    [("runtime.txt", ("container",)), ("dev.txt", tuple(PROJECT["optional-dependencies"]))],
)
def test_each_lock_pins_a_version_every_declared_requirement_accepts(
    lock: str, extras: tuple[str, ...]
) -> None:
    pinned = pins(lock)
    environment = default_environment()
    problems = []
    for req in requirements(*extras):
        if req.marker is not None and not req.marker.evaluate(environment):
            continue
        name = canonicalize_name(req.name)
        if name not in pinned:
            problems.append(f"{req} is not pinned")
        elif not req.specifier.contains(pinned[name][0], prereleases=True):
            problems.append(f"{req} does not accept the pinned {pinned[name][0]}")
    assert problems == [], f"requirements/{lock}: {problems}; run {REFRESH}"


def test_the_build_lock_pins_pip_uv_and_the_build_backend() -> None:
    pinned = pins("build.txt")
    assert "pip" in pinned
    # uv installs the locks (scripts/ensure-venv.sh), the one scripts/lock.sh resolves with
    lock_script = (REPO_ROOT / "scripts" / "lock.sh").read_text()
    (uv_version,) = re.findall(r'^uv_version="([^"]+)"', lock_script, re.MULTILINE)
    assert str(pinned["uv"][0]) == uv_version, pinned.get("uv")
    for text in PYPROJECT["build-system"]["requires"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pinned and req.specifier.contains(pinned[name][0]), (req, pinned)


def test_the_uv_entry_ensure_venv_bootstraps_is_builds_pin_with_every_hash(
    tmp_path: Path,
) -> None:
    lock = tmp_path / "uv.txt"
    lock.write_text(lock_digest.entry("uv", LOCK_DIR / "build.txt"))
    assert pins("uv.txt", tmp_path) == {"uv": pins("build.txt")["uv"]}
    assert lock_digest.entry("no-such-package", LOCK_DIR / "build.txt") == ""


def test_runtime_and_dev_locks_pin_the_same_files_and_come_from_uv_lock() -> None:
    runtime, dev = pins("runtime.txt"), pins("dev.txt")
    differ = {n: (v, dev.get(n)) for n, v in runtime.items() if dev.get(n) != v}
    assert differ == {}, (
        f"the dev lock pins other versions or files than the runtime lock: {differ}"
    )
    locked = tomllib.loads((REPO_ROOT / "uv.lock").read_text())["package"]
    versions: dict[str, set[Version]] = {}
    for package in locked:
        if "version" in package:
            versions.setdefault(canonicalize_name(package["name"]), set()).add(
                Version(package["version"])
            )
    off = {n: v for n, (v, _) in dev.items() if v not in versions.get(n, set())}
    assert off == {}, f"requirements/ is not an export of uv.lock: {off}; run {REFRESH}"


def test_the_serving_lock_leaves_figures_and_build_only_tools_out() -> None:
    runtime = pins("runtime.txt")
    left_out = {"matplotlib", "fonttools", "pillow", "tqdm", "pip", "setuptools", "pytest"}
    assert left_out.isdisjoint(runtime), sorted(left_out & set(runtime))
    for needed in ("numba", "mujoco", "fastapi", "psycopg", "dumb-init"):
        assert needed in runtime, needed


def test_the_image_label_version_is_pyprojects() -> None:
    dockerfile = (REPO_ROOT / "Dockerfile").read_text()
    (version,) = re.findall(r"^ARG VERSION=(\S+)$", dockerfile, flags=re.M)
    assert version == PROJECT["version"], "keep the Dockerfile's ARG VERSION pyproject's version"


def test_a_pyproject_change_to_the_dependencies_makes_the_locks_stale(tmp_path: Path) -> None:
    """The check itself: a new dependency stales the locks, an unrelated edit does not."""
    source = (REPO_ROOT / "pyproject.toml").read_text()
    unrelated = tmp_path / "unrelated.toml"
    unrelated.write_text(source.replace("[tool.ruff]\n", "[tool.ruff]\n# a comment\n", 1))
    assert lock_digest.stale_locks(LOCK_DIR, unrelated) == []
    changed = tmp_path / "changed.toml"
    changed.write_text(source.replace("dependencies = [\n", 'dependencies = [\n    "rich",\n', 1))
    assert lock_digest.stale_locks(LOCK_DIR, changed) == list(lock_digest.LOCKS)
