# Grasp-configuration service: HTTP server plus the offline table builder it starts.
#
#   docker build --build-arg SOURCE_URL="$(git remote get-url origin)" -t grasp-service .
#   docker run -d -p 8000:8000 --read-only --tmpfs /tmp -v grasp-data:/data grasp-service
#
# BASE_IMAGE is any Debian-like image with Python 3.11 where `python -m venv` works (the locks
# in requirements/ are resolved for 3.11): the official slim image by default;
# scripts/container-runtime.sh builds a local stand-in (localhost/python-base:bookworm) where
# no image registry can be reached.
ARG BASE_IMAGE=python:3.11.11-slim-bookworm

# ---------------------------------------------------------------------------------------------
# tools: pip, uv and the build backend, from their lock, in a virtual environment of their own: they
# install and build the project but are not shipped (the serving environment has no pip).
FROM ${BASE_IMAGE} AS tools

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore

COPY requirements/build.txt /tmp/build.txt
RUN python -m venv /opt/tools \
    && /opt/tools/bin/pip install --require-hashes -r /tmp/build.txt

# ---------------------------------------------------------------------------------------------
# deps: the serving environment from requirements/runtime.txt alone (every version pinned, every
# file's sha256 checked), so that this large, slow layer is rebuilt only when the lock changes;
# installed by uv (from the tools' lock; pip where uv cannot reach PyPI).
# Then trimmed of what serving and building never load: the test suites of numpy, scipy, numba
# and llvmlite (65 MB, named one by one: a package that imports its own tests at run time is
# not among them), and the symbols of the packages' own shared objects (strip --strip-unneeded,
# about 40 MB, most of it llvmlite's; the vendored libraries in *.libs/ are left alone, since
# auditwheel rewrote their headers with patchelf and strip may break such files).
# /opt/grasp, where the project goes in the runtime stage, is put on the path by a .pth file.
FROM tools AS deps

# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends binutils \
    && rm -rf /var/lib/apt/lists/*

COPY requirements/runtime.txt /tmp/runtime.txt
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN python -m venv --without-pip /opt/venv \
    && { /opt/tools/bin/uv pip install --no-cache --python /opt/venv/bin/python \
             --require-hashes -r /tmp/runtime.txt \
         || /opt/tools/bin/pip --python /opt/venv/bin/python install --require-hashes \
             -r /tmp/runtime.txt; } \
    && site="$(/opt/venv/bin/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))')" \
    && for pkg in numpy scipy numba llvmlite; do \
         find "$site/$pkg" -depth -type d -name tests -exec rm -rf {} +; \
       done \
    && find "$site" -name '*.so*' -type f -not -path '*.libs/*' -print0 \
        | xargs -0 strip --strip-unneeded \
    && echo /opt/grasp > "$site/grasp-service.pth"

# ---------------------------------------------------------------------------------------------
# app: the project as a wheel (no dependencies, no index), installed into /opt/grasp and
# compiled there (pip --target would compile it in a temporary folder). A source edit rebuilds
# only this stage and the runtime stage's last layers.
FROM tools AS app

WORKDIR /src
COPY pyproject.toml README.md ./
COPY service ./service
COPY offline ./offline
COPY migrations ./migrations
RUN /opt/tools/bin/pip wheel --no-deps --no-build-isolation --wheel-dir /wheels . \
    && /opt/tools/bin/pip install --no-deps --no-index --no-compile --target /opt/grasp \
        /wheels/*.whl \
    && /opt/tools/bin/python -m compileall -q /opt/grasp

# ---------------------------------------------------------------------------------------------
FROM ${BASE_IMAGE} AS runtime

# The project's version (keep it pyproject.toml's; tests/deploy checks) and where its source is.
ARG VERSION=0.1.0
ARG SOURCE_URL=""
LABEL org.opencontainers.image.title="grasp-service" \
      org.opencontainers.image.description="Fast grasp configurations for multi-fingered hands by wrist-position parameterization (Suarez & Farber, IFAC 2006)" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.licenses="BSD-2-Clause" \
      org.opencontainers.image.source="${SOURCE_URL}"

# An unprivileged user with a fixed uid/gid (10001), so that a host folder or a volume can be
# prepared for it and Kubernetes' runAsNonRoot can check it. It owns only /data.
RUN groupadd --gid 10001 grasp \
    && useradd --no-log-init --uid 10001 --gid 10001 --home-dir /app --no-create-home \
        --shell /usr/sbin/nologin grasp \
    && mkdir -p /data \
    && chown 10001:10001 /data \
    && chmod 0750 /data

# Alembic's configuration and migrations; the service runs them at start, from /app.
WORKDIR /app
COPY alembic.ini ./
COPY migrations ./migrations
COPY scripts/container-entrypoint.sh /usr/local/bin/grasp-entrypoint

# PATH is spelt out, since the local stand-in base sets no PATH of its own. Nothing writes .pyc
# at run time (the root may be read-only; every module was compiled at install).
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    VIRTUAL_ENV=/opt/venv \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    GRASP_DATABASE_URL=sqlite:////data/grasp.db \
    GRASP_HOST=0.0.0.0 \
    GRASP_PORT=8000 \
    GRASP_WORKERS=1

# The dependencies (cached while the lock is unchanged), then the project (a source edit
# rebuilds only from here). A tiny build then runs every kernel the server and the builder use,
# so that the image carries their compiled cache (/opt/numba-cache, read-only, named by a digest
# of its files): the entrypoint copies it to the /data volume (see
# scripts/container-entrypoint.sh), where a new container loads it instead of compiling it.
COPY --from=deps /opt/venv /opt/venv
COPY --from=app /opt/grasp /opt/grasp
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN NUMBA_CACHE_DIR=/opt/numba-cache python -m offline build \
        --database-url sqlite:////tmp/warm.db \
        --resolution 0.01 --height-max 0.03 --width-min 0.04 --width-max 0.06 --workers 1 \
        --off-grid-samples 5 --physics-samples 0 > /dev/null \
    && rm -f /tmp/warm.db* \
    && find /opt/numba-cache -type f -print0 | sort -z | xargs -0 sha256sum | sha256sum \
        | cut -c1-16 > /tmp/seed-id \
    && mv /tmp/seed-id /opt/numba-cache/.seed-id

USER 10001:10001
VOLUME ["/data"]
EXPOSE 8000

# /healthz through bash's /dev/tcp (the slim image has no curl): no interpreter started per
# check, 4 ms of CPU a check instead of 75 ms for Python's urllib (measured in this image).
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
    CMD ["bash", "-c", "exec 3<>/dev/tcp/127.0.0.1/${GRASP_PORT:-8000} && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && read -r -t 4 status <&3 && [[ $status == 'HTTP/1.'?' 200'* ]]"]

# SIGTERM: dumb-init passes it on; uvicorn finishes in-flight requests and the service marks a
# running build cancelled before it exits.
STOPSIGNAL SIGTERM
ENTRYPOINT ["dumb-init", "--", "grasp-entrypoint"]
CMD ["python", "-m", "service"]
