#!/usr/bin/env bash
# Set up .venv from the project's own files and run lint, type checks and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-venv.sh dev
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
.venv/bin/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder --durations=25 "$@"
