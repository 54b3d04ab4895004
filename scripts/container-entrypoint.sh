#!/usr/bin/env bash
# The image's entrypoint (after dumb-init): put the compiled-kernel cache where it can be
# written, then run the command (python -m service).
#
# The root file system may be read-only (docker run --read-only), and numba needs its cache
# folder writable even to read it, so the cache lives on the /data volume, one folder per image
# cache (/data/numba-cache/<seed id>): a first start copies the image's warm cache there (built
# for the build machine's CPU: loaded, not compiled), later starts on the same volume reuse
# it, and on another CPU numba compiles into it before /readyz says ready (the next start loads
# those). Another image gets a folder of its own, so an upgrade never loads stale kernels and
# replicas of two versions sharing a volume never race. The copy goes to a temporary folder
# renamed into place, so two replicas starting at once on one volume both see a complete cache.
# NUMBA_CACHE_DIR set by the operator is used as it is.
set -euo pipefail
seed=/opt/numba-cache
if [[ -z "${NUMBA_CACHE_DIR:-}" && -r "$seed/.seed-id" ]]; then
  id=$(<"$seed/.seed-id")
  target="/data/numba-cache/$id"
  if [[ ! -d "$target" ]]; then
    if ! mkdir -p /data/numba-cache || [[ ! -w /data/numba-cache ]]; then
      echo "grasp-entrypoint: /data/numba-cache is not writable by uid $(id -u): mount a" \
        "volume on /data that it can write (or set NUMBA_CACHE_DIR to a writable folder)" >&2
      exit 1
    fi
    tmp=$(mktemp -d "/data/numba-cache/.seed-$id.XXXXXX")
    cp -R "$seed/." "$tmp/"
    mv -T "$tmp" "$target" 2>/dev/null || rm -rf "$tmp"  # lost a race: the winner's copy stays
  fi
  export NUMBA_CACHE_DIR="$target"
fi
exec "$@"
