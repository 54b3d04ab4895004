#!/usr/bin/env bash
# Refresh the locks in requirements/ from pyproject.toml (one line: scripts/lock.sh).
#   scripts/lock.sh              # keep every pin that still fits, resolve only what changed
#   scripts/lock.sh --upgrade    # every package to its newest version that fits
# uv resolves once for every extra (uv.lock, the source of the exports below, so the runtime
# and dev locks pin the same versions) and writes, each with every file's sha256:
#   requirements/runtime.txt  the dependencies and the container extra (the image, serve.sh)
#   requirements/dev.txt      every extra: dev, report, container (test.sh)
#   requirements/build.txt    pip, uv and the build backend (setuptools) the installs use
# and a digest of pyproject.toml's declarations on top (scripts/lock_digest.py), which
# scripts/ensure-venv.sh and tests/deploy compare. uv comes from PyPI into a cached virtual
# environment ($XDG_CACHE_HOME/grasp-service), pinned here; an installed uv on PATH is not used,
# so every refresh resolves with the same resolver.
set -euo pipefail
cd "$(dirname "$0")/.."
uv_version="0.13.15"
upgrade=()
case "${1:-}" in
  --upgrade) upgrade=(--upgrade) ;;
  "") ;;
  *) echo "lock.sh: unknown option $1 (use --upgrade)" >&2; exit 2 ;;
esac
tools="${XDG_CACHE_HOME:-$HOME/.cache}/grasp-service/uv-$uv_version"
if [ ! -x "$tools/bin/uv" ]; then
  echo "lock.sh: installing uv $uv_version into $tools" >&2
  python3 -m venv "$tools"
  "$tools/bin/python" -m pip install -q "uv==$uv_version"
fi
uv="$tools/bin/uv"
# Resolve against PyPI only (a machine's pip.conf indexes and find-links do not apply to uv).
export UV_INDEX_URL=https://pypi.org/simple UV_NO_CONFIG=1
"$uv" lock "${upgrade[@]}" --quiet
export_lock() {  # export_lock FILE uv-export-arguments...
  local file=$1
  shift
  "$uv" export --frozen --no-emit-project --no-header --format requirements-txt "$@" -o "$file" \
    --quiet
  python3 scripts/lock_digest.py stamp "$file"
}
export_lock requirements/runtime.txt --extra container
export_lock requirements/dev.txt --all-extras
# pip, uv (the installs' fast path: scripts/ensure-venv.sh) and the build backend: not part of the project's graph, compiled on their own (keeping
# their pins unless --upgrade, like the rest).
build_in=$(python3 -c 'import sys, tomllib
requires = tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]
print("\n".join(["pip", f"uv=={sys.argv[1]}", *requires]))' "$uv_version")
"$uv" pip compile - --quiet --generate-hashes --no-header --python-version 3.11 \
  "${upgrade[@]}" -o requirements/build.txt <<<"$build_in"
python3 scripts/lock_digest.py stamp requirements/build.txt
python3 scripts/lock_digest.py check
echo "lock.sh: requirements/runtime.txt, dev.txt and build.txt are current" >&2
