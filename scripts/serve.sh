#!/usr/bin/env bash
# Set up .venv, then serve: `python -m service` migrates the store, starts the default build
# when no table set is active (answering 503 until it is published) and serves.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e .
exec .venv/bin/python -m service "$@"
