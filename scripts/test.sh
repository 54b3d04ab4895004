#!/usr/bin/env bash
# Set up .venv from the project's own files and run lint, type checks and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-venv.sh dev
# The whole suite: the container tests' engine and images are set up in the background while
# the rest sets up and the first tests run (tests/container/prebuild.py); those tests wait for
# them, and the images go when this script ends.
if [ "$#" -eq 0 ] && [ -z "${GRASP_CONTAINER_IMAGE:-}" ] && [ -z "${GRASP_CONTAINER_PREBUILD:-}" ]; then
  GRASP_CONTAINER_PREBUILD=$(mktemp -d "${TMPDIR:-/tmp}/grasp-prebuild.XXXXXX")
  export GRASP_CONTAINER_PREBUILD
  # its own process group (setsid), so that an early end stops its builds too
  setsid bash -c '.venv/bin/python tests/container/prebuild.py "$1" > "$1/log" 2>&1
                  echo $? > "$1/rc"' prebuild "$GRASP_CONTAINER_PREBUILD" &
  prebuild_pid=$!
  finish_prebuild() {
    kill -- -"$prebuild_pid" 2>/dev/null || true
    wait "$prebuild_pid" 2>/dev/null || true
    .venv/bin/python tests/container/prebuild.py --remove "$GRASP_CONTAINER_PREBUILD" || true
    rm -rf "$GRASP_CONTAINER_PREBUILD"
  }
  trap finish_prebuild EXIT
fi
# The request path's kernels compile into numba's cache beside the lint and type checks (the
# suite's own start would compile them otherwise, tests/conftest.py, before any test runs).
.venv/bin/python -m service.core.warmup > /dev/null &
warm_pid=$!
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
wait "$warm_pid"
.venv/bin/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder --durations=25 "$@"
