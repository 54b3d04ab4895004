#!/usr/bin/env bash
# Set up .venv from the project's own files and run lint, type checks and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-venv.sh dev

# Background jobs run in process groups of their own (setsid), so that however this script
# ends, one trap stops them with everything they started, and removes what the prebuild built.
background=()
prebuild_dir=""
stop_background() {
  local group
  for group in "${background[@]}"; do
    kill -TERM -- -"$group" 2>/dev/null || true
  done
  for _ in 1 2 3 4 5 6 7 8 9 10; do
    local alive=0
    for group in "${background[@]}"; do
      kill -0 -- -"$group" 2>/dev/null && alive=1
    done
    [ "$alive" = 0 ] && break
    sleep 1
  done
  for group in "${background[@]}"; do
    kill -KILL -- -"$group" 2>/dev/null || true
  done
  if [ -n "$prebuild_dir" ]; then
    .venv/bin/python tests/container/prebuild.py --remove "$prebuild_dir" || true
    rm -rf "$prebuild_dir" || true
  fi
}
trap stop_background EXIT

# The whole suite: the container tests' engine and images are set up in the background while
# the rest sets up and the first tests run (tests/container/prebuild.py); those tests wait for
# them (the job's pid is in the folder, so that they stop waiting if it dies).
if [ "$#" -eq 0 ] && [ -z "${GRASP_CONTAINER_IMAGE:-}" ] && [ -z "${GRASP_CONTAINER_PREBUILD:-}" ]; then
  prebuild_dir=$(mktemp -d "${TMPDIR:-/tmp}/grasp-prebuild.XXXXXX")
  export GRASP_CONTAINER_PREBUILD="$prebuild_dir"
  setsid bash -c '.venv/bin/python tests/container/prebuild.py "$1" > "$1/log" 2>&1
                  echo $? > "$1/rc"' prebuild "$prebuild_dir" &
  background+=("$!")
  echo "$!" > "$prebuild_dir/pid"
fi

# The request path's kernels compile into numba's cache beside the lint and type checks (the
# suite's own start would compile them otherwise, tests/conftest.py, before any test runs).
setsid .venv/bin/python -m service.core.warmup > /dev/null &
warm_pid=$!
background+=("$warm_pid")

# GRASP_TEST_POSTGRES=1 (CI sets it) also tests the store on a local PostgreSQL server.
if [ "${GRASP_TEST_POSTGRES:-0}" = "1" ] && [ -z "${GRASP_TEST_POSTGRES_URL:-}" ]; then
  GRASP_TEST_POSTGRES_URL=$(scripts/postgres-test-server.sh)
  export GRASP_TEST_POSTGRES_URL
fi
# Browser tests of /docs and /redoc use Chromium (installed here as root); they skip without it.
if [ -z "${GRASP_TEST_CHROMIUM:-}" ] && GRASP_TEST_CHROMIUM=$(scripts/ensure-chromium.sh); then
  export GRASP_TEST_CHROMIUM
fi
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy service offline
wait "$warm_pid" || { echo "test.sh: the kernel warm-up failed (python -m service.core.warmup)" >&2; exit 1; }
.venv/bin/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder --durations=25 "$@"
