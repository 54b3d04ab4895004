#!/usr/bin/env bash
# Print the path of a Chromium binary for the browser tests (tests/api/test_docs_browser.py).
# Uses an installed chromium / chromium-browser / google-chrome; where none is installed and we
# are root with apt-get, installs Debian's chromium quietly (apt's output goes to a log file).
# Prints nothing and exits 1, with a message on stderr, where it cannot.
#   GRASP_TEST_CHROMIUM=$(scripts/ensure-chromium.sh) && export GRASP_TEST_CHROMIUM
set -euo pipefail
log="${GRASP_CHROMIUM_LOG:-${TMPDIR:-/tmp}/grasp-ensure-chromium.log}"

find_chromium() {
  local name
  for name in chromium chromium-browser google-chrome google-chrome-stable; do
    if command -v "$name" >/dev/null 2>&1; then
      command -v "$name"
      return 0
    fi
  done
  return 1
}

if find_chromium; then
  exit 0
fi
if [ "$(id -u)" != "0" ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure-chromium: no chromium installed, and cannot install it (needs root and apt-get)" >&2
  exit 1
fi
echo "ensure-chromium: installing Debian's chromium; apt's output is in $log" >&2
if ! "$(dirname "$0")/apt-install.sh" --no-install-recommends chromium > "$log" 2>&1; then
  tail -n 20 "$log" >&2
  echo "ensure-chromium: installing chromium failed; the whole log is $log" >&2
  exit 1
fi
if ! find_chromium; then
  echo "ensure-chromium: chromium was installed but no binary is on PATH; see $log" >&2
  exit 1
fi
