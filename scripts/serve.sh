#!/usr/bin/env bash
# Set up .venv (only when the project's dependencies changed), then serve: `python -m service`
# migrates the store, starts the default build when no table set is active (answering 503
# until it is published) and serves.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-venv.sh
exec .venv/bin/python -m service "$@"
