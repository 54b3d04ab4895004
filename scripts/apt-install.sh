#!/usr/bin/env bash
# apt-get update, then install PACKAGE... (options such as --no-install-recommends pass on),
# one caller at a time: the test command's set-up scripts may install at once (scripts/test.sh
# sets up the container engine in the background), and apt refuses a second caller outright.
set -euo pipefail
exec 9>"${TMPDIR:-/tmp}/grasp-apt.lock"
flock 9
apt-get update -q
DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@"
