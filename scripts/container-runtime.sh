#!/usr/bin/env bash
# Set up a container engine for building and running the grasp-service image.
#
#   eval "$(scripts/container-runtime.sh)"      # then: $GRASP_CONTAINER_CMD build ... .
#   scripts/container-runtime.sh --dotenv       # KEY=VALUE lines (what tests/container reads)
#
# What it does, each step skipped when already done (so a second run does almost nothing):
#   1. A working Docker engine (`docker info` succeeds): use it, with the Dockerfile's default
#      base image. Nothing is installed.
#   2. Otherwise podman with runc (Debian's packages podman, runc, uidmap, debootstrap,
#      installed with apt-get only when missing), a project-local containers.conf
#      (CONTAINERS_CONF) with no default ulimits and the cgroupfs cgroup manager, and a local
#      stand-in for the Python base image, localhost/python-base:bookworm, made with
#      debootstrap from the machine's own Debian mirror (no image registry is needed).
#
# Progress goes to stderr; stdout carries only the settings:
#   GRASP_CONTAINER_ENGINE      docker | podman
#   GRASP_CONTAINER_CMD         the command prefix: "docker" or "podman --runtime runc"
#   GRASP_CONTAINER_BUILD_ARGS  extra arguments for `build` (docker image format, the stand-in
#                               base, host network and the machine's certificate store for pip
#                               inside the build)
#   CONTAINERS_CONF             podman only
#
# Environment: GRASP_CONTAINER_ENGINE=docker|podman forces an engine;
# GRASP_CONTAINER_STATE (default <repo>/.container) is where containers.conf lives;
# GRASP_BASE_IMAGE_REBUILD=1 rebuilds the stand-in base image.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
state_dir="${GRASP_CONTAINER_STATE:-$repo_root/.container}"
base_image="localhost/python-base:bookworm"
suite="bookworm"
output="export"
case "${1:-}" in
  --dotenv) output="dotenv" ;;
  --export | "") output="export" ;;
  -h | --help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "${BASH_SOURCE[0]}"; exit 0 ;;
  *) echo "container-runtime.sh: unknown option $1 (use --dotenv, --export or --help)" >&2; exit 2 ;;
esac

log() { printf '[container-runtime] %s\n' "$*" >&2; }
die() { log "ERROR: $*"; exit 1; }

emit() {  # emit NAME VALUE
  if [[ "$output" == dotenv ]]; then
    printf '%s=%s\n' "$1" "$2"
  else
    printf 'export %s=%q\n' "$1" "$2"
  fi
}

docker_works() {
  command -v docker >/dev/null 2>&1 && timeout 20 docker info >/dev/null 2>&1
}

# --- 1. Docker --------------------------------------------------------------------------
want="${GRASP_CONTAINER_ENGINE:-}"
if [[ "$want" != podman ]] && docker_works; then
  log "a Docker engine answers: using docker with the Dockerfile's default base image"
  emit GRASP_CONTAINER_ENGINE docker
  emit GRASP_CONTAINER_CMD docker
  emit GRASP_CONTAINER_BUILD_ARGS ""
  exit 0
fi
if [[ "$want" == docker ]]; then
  die "GRASP_CONTAINER_ENGINE=docker but no Docker engine answers 'docker info'"
fi
if command -v docker >/dev/null 2>&1; then
  log "docker is only a client here (no engine answers 'docker info'): setting up podman + runc"
else
  log "no docker: setting up podman + runc"
fi

# --- 2a. Debian packages ------------------------------------------------------------------
missing=()
for pkg in podman runc uidmap debootstrap; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if ((${#missing[@]})); then
  command -v apt-get >/dev/null 2>&1 || die "apt-get not found; install ${missing[*]} by hand"
  [[ $(id -u) -eq 0 ]] || die "installing ${missing[*]} needs root"
  log "apt-get update && apt-get install -y ${missing[*]}"
  "$repo_root/scripts/apt-install.sh" "${missing[@]}" >&2
else
  log "packages podman runc uidmap debootstrap: already installed"
fi

# --- 2b. containers.conf --------------------------------------------------------------------
mkdir -p "$state_dir"
# The state folder ignores itself, so git never lists it.
[[ -f "$state_dir/.gitignore" ]] || printf '*\n' >"$state_dir/.gitignore"
conf="$state_dir/containers.conf"
conf_text='# Written by scripts/container-runtime.sh.
[containers]
# No ulimits copied from the host (the sandbox refuses some of them).
default_ulimits = []

[engine]
# No systemd here: podman manages cgroups through the file system.
cgroup_manager = "cgroupfs"
# runc for every podman call, also those of podman-compose (the compose test).
runtime = "runc"
'
if [[ ! -f "$conf" ]] || [[ "$(cat "$conf")" != "$(printf '%s' "$conf_text")" ]]; then
  printf '%s' "$conf_text" >"$conf"
  log "wrote $conf"
else
  log "$conf: up to date"
fi
export CONTAINERS_CONF="$conf"
podman=(podman --runtime runc)

"${podman[@]}" info >/dev/null 2>&1 || {
  "${podman[@]}" info >&2 || true
  die "'podman --runtime runc info' fails"
}

# --- 2c. the stand-in base image ------------------------------------------------------------
debian_mirror() {
  # The first Debian archive (not the security archive) in the machine's apt sources, one-line
  # (.list) or deb822 (.sources) style; deb.debian.org when none is found.
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [[ -f "$f" ]] || continue
    awk '$1 == "deb" {
           i = 2; if ($i ~ /^\[/) { while ($i !~ /\]$/) i++; i++ }
           if ($i !~ /security/ && $(i + 1) !~ /security/ && $i ~ /^https?:/) { print $i; exit }
         }' "$f"
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [[ -f "$f" ]] || continue
    awk 'BEGIN { RS = ""; FS = "\n" }
         {
           uri = ""; types = ""; suites = ""
           for (n = 1; n <= NF; n++) {
             if ($n ~ /^URIs:/)   { uri = $n;    sub(/^URIs:[ \t]*/, "", uri); split(uri, u, /[ \t]+/); uri = u[1] }
             if ($n ~ /^Types:/)  { types = $n }
             if ($n ~ /^Suites:/) { suites = $n }
             if ($n ~ /^Enabled:[ \t]*no/) { types = "" }
           }
           if (types ~ /(^|[ \t])deb([ \t]|$)/ && uri ~ /^https?:/ && uri !~ /security/ &&
               suites !~ /security/) { print uri; exit }
         }' "$f"
  done
}

if [[ "${GRASP_BASE_IMAGE_REBUILD:-0}" == 1 ]]; then
  "${podman[@]}" rmi -f "$base_image" >/dev/null 2>&1 || true
fi
if "${podman[@]}" image exists "$base_image"; then
  log "base image $base_image: present"
else
  mirror="$(debian_mirror | head -n 1)"
  mirror="${mirror:-http://deb.debian.org/debian}"
  rootfs="$(mktemp -d "${TMPDIR:-/var/tmp}/python-base-rootfs.XXXXXX")"
  trap 'rm -rf "$rootfs"' EXIT
  keyring=()
  [[ -f /usr/share/keyrings/debian-archive-keyring.gpg ]] &&
    keyring=(--keyring=/usr/share/keyrings/debian-archive-keyring.gpg)
  log "debootstrap --variant=minbase (python3, venv, pip) $suite from $mirror (about a minute)"
  start=$SECONDS
  debootstrap --variant=minbase "${keyring[@]}" \
    --include=python3,python3-venv,python3-pip,python-is-python3,ca-certificates \
    "$suite" "$rootfs" "$mirror" >"$state_dir/debootstrap.log" 2>&1 || {
    tail -n 30 "$state_dir/debootstrap.log" >&2
    die "debootstrap failed (log: $state_dir/debootstrap.log)"
  }
  # Smaller image: apt's downloaded packages and lists are not needed.
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  log "podman import -> $base_image"
  tar -C "$rootfs" -c . | "${podman[@]}" import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'CMD ["python3"]' \
    - "$base_image" >/dev/null
  log "base image $base_image built in $((SECONDS - start)) s"
fi

emit GRASP_CONTAINER_ENGINE podman
emit GRASP_CONTAINER_CMD "podman --runtime runc"
# --format docker: OCI image config has no HEALTHCHECK, and podman would drop it.
emit GRASP_CONTAINER_BUILD_ARGS \
  "--format docker --build-arg BASE_IMAGE=$base_image --network=host -v /etc/ssl/certs:/etc/ssl/certs:ro"
emit CONTAINERS_CONF "$conf"
