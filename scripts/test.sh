#!/usr/bin/env bash
# Set up .venv from the project's own files and run lint, type checks and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[dev]'
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy service offline
.venv/bin/python -m pytest -n 2 --dist loadfile "$@"
