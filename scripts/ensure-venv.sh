#!/usr/bin/env bash
# Create .venv and install into it from the locks in requirements/ (every package pinned, every
# file's sha256 checked), then the project itself, editable, only when needed: on the first run,
# or when a lock, pyproject.toml, the Python interpreter or the extras asked for changed since
# the last install (a stamp inside .venv records them). Otherwise nothing runs: no pip, no
# network.
#   scripts/ensure-venv.sh          # the project: requirements/runtime.txt
#   scripts/ensure-venv.sh dev      # with its extras (tests, linters, figures):
#                                   # requirements/dev.txt
# A lock made for other dependency declarations than pyproject.toml's is refused, naming the
# refresh (scripts/lock.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
case "$extras" in
  "") lock=requirements/runtime.txt ;;
  dev) lock=requirements/dev.txt ;;
  *) echo "ensure-venv.sh: unknown extras '$extras' (none or dev)" >&2; exit 2 ;;
esac
python3 scripts/lock_digest.py check
if [ ! -x .venv/bin/python ]; then
  python3 -m venv --without-pip .venv  # pip comes pinned, with uv, from requirements/build.txt
fi
stamp=.venv/.grasp-install
# Every lock, so that a dev install (a superset of the runtime lock) also serves a plain request.
digest=$({ cat pyproject.toml requirements/*.txt; .venv/bin/python -VV; } | sha256sum \
  | cut -d' ' -f1)
if [ -f "$stamp" ]; then
  read -r have_digest have_extras < "$stamp" || true
  if [ "${have_digest:-}" = "$digest" ] && { [ -z "$extras" ] || [ "${have_extras:-}" = "$extras" ]; }; then
    exit 0
  fi
fi
echo "installing the project into .venv (${extras:-no extras}, $lock);" \
  "pip's output is in .venv/pip.log" >&2
# pip, setuptools and uv first (the project installs without build isolation, so nothing
# unpinned is fetched for its build); --require-hashes also refuses a lock missing any dependency.
# uv comes first, alone, by the interpreter's own pip where it has one that installs into
# another environment (pip >= 22.3: --python), and then installs build.txt: seconds faster than
# seeding .venv with the interpreter's bundled pip and replacing it (docs/performance.md,
# bench_first_run). Otherwise the bundled pip (ensurepip) installs build.txt.
bootstrap() {
  local uv_only
  uv_only=$(mktemp)
  python3 scripts/lock_digest.py entry uv requirements/build.txt > "$uv_only" || return 1
  if python3 -m pip --python .venv/bin/python install --no-deps --no-compile --require-hashes \
       -r "$uv_only" \
     && .venv/bin/uv pip install --python .venv/bin/python --require-hashes -r requirements/build.txt
  then
    rm -f "$uv_only"
    return 0
  fi
  rm -f "$uv_only"
  echo "no pip of python3 installed uv into .venv; .venv's own pip installs build.txt" >&2
  { .venv/bin/python -m pip --version || .venv/bin/python -m ensurepip; } \
    && .venv/bin/python -m pip install --require-hashes -r requirements/build.txt
}
# uv installs the lock (several times faster than pip); where it cannot (it reads PyPI, not a
# machine's pip.conf mirrors), pip installs the same lock.
# Bytecode: where PYTHONDONTWRITEBYTECODE is set, nothing else would write it, and every start
# would compile every imported module again. Compiled here for everything but the packages the
# service never imports (PyOpenGL, a MuJoCo dependency for rendering, is a third of the files)
# and test folders: seconds faster than every file (uv's --compile-bytecode).
no_bytecode='/(OpenGL|pip|setuptools|uv)/|/tests?/'
install() {
  bootstrap || return 1
  if .venv/bin/uv pip install --python .venv/bin/python --require-hashes -r "$lock" \
     && .venv/bin/uv pip install --python .venv/bin/python --no-deps --no-build-isolation -e .
  then :
  else
    echo "uv could not install $lock; pip installs it instead" >&2
    .venv/bin/python -m pip install --require-hashes -r "$lock" || return 1
    .venv/bin/python -m pip install --no-deps --no-build-isolation -e . || return 1
  fi
  .venv/bin/python -m compileall -q -j 0 -x "$no_bytecode" .venv/lib/python3*/site-packages \
    service offline migrations
}
if ! install > .venv/pip.log 2>&1; then
  tail -n 40 .venv/pip.log >&2
  echo "installing failed; the whole log is .venv/pip.log" >&2
  exit 1
fi
echo "$digest $extras" > "$stamp"
