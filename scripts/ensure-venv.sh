#!/usr/bin/env bash
# Create .venv and install the project into it, editable, only when needed: on the first run,
# or when pyproject.toml, the Python interpreter or the extras asked for changed since the last
# install (a stamp inside .venv records them). Otherwise nothing runs: no pip, no network.
#   scripts/ensure-venv.sh          # the project
#   scripts/ensure-venv.sh dev      # with its dev extra (tests, linters)
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
stamp=.venv/.grasp-install
digest=$({ cat pyproject.toml; .venv/bin/python -VV; } | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ]; then
  read -r have_digest have_extras < "$stamp" || true
  if [ "${have_digest:-}" = "$digest" ] && { [ -z "$extras" ] || [ "${have_extras:-}" = "$extras" ]; }; then
    exit 0
  fi
fi
target="."
[ -n "$extras" ] && target=".[$extras]"
echo "installing the project into .venv (${extras:-no extras}); pip's output is in .venv/pip.log" >&2
if ! { .venv/bin/python -m pip install --upgrade pip \
       && .venv/bin/python -m pip install -e "$target"; } > .venv/pip.log 2>&1; then
  tail -n 40 .venv/pip.log >&2
  echo "installing failed; the whole log is .venv/pip.log" >&2
  exit 1
fi
echo "$digest $extras" > "$stamp"
