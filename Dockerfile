# Grasp-configuration service: HTTP server plus the offline table builder it starts.
#
#   docker build -t grasp-service .
#   docker run -d -p 8000:8000 -v grasp-data:/data grasp-service
#
# BASE_IMAGE is any Debian-like image with Python 3.11+ where `python -m venv` works: the
# official slim image by default; scripts/container-runtime.sh builds a local stand-in
# (localhost/python-base:bookworm) where no image registry can be reached.
ARG BASE_IMAGE=python:3.11.11-slim-bookworm

# ---------------------------------------------------------------------------------------------
# deps: a virtual environment with the project's dependencies, from pyproject.toml alone, so
# that this (large, slow) layer is rebuilt only when pyproject.toml changes, never on a source
# edit. The build backend goes in too, so that the project installs without build isolation.
# dumb-init (a 9 kB static binary from PyPI) will be PID 1: it passes SIGTERM on and reaps
# the table builder's orphaned processes.
FROM ${BASE_IMAGE} AS deps

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore

RUN python -m venv /opt/venv

WORKDIR /src
COPY pyproject.toml ./
RUN python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); print('\n'.join(p['project']['dependencies'] + p['build-system']['requires']))" > /tmp/requirements.txt \
    && /opt/venv/bin/pip install --no-cache-dir -r /tmp/requirements.txt dumb-init==1.2.5.post1

# ---------------------------------------------------------------------------------------------
# wheel: the project itself as a wheel (no dependencies, no index). migrations/ is copied too,
# for when pyproject.toml ships it as a package (the runtime stage also has it in /app).
FROM deps AS wheel

COPY README.md ./
COPY service ./service
COPY offline ./offline
COPY migrations ./migrations
RUN /opt/venv/bin/pip wheel --no-cache-dir --no-deps --no-build-isolation --wheel-dir /wheels .

# ---------------------------------------------------------------------------------------------
FROM ${BASE_IMAGE} AS runtime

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

# PATH is spelt out, since the local stand-in base sets no PATH of its own.
# The compiled kernels are cached at image build time in /opt/numba-cache (a tiny build runs
# every kernel the server and the builder use), owned by the user (numba needs its cache folder
# writable even to read it, and compiles into it on another CPU, before /readyz says ready), so
# a new container loads them in a second instead of compiling for ~30 s; matplotlib caches
# into /tmp.
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    VIRTUAL_ENV=/opt/venv \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/numba-cache \
    MPLCONFIGDIR=/tmp/matplotlib \
    GRASP_DATABASE_URL=sqlite:////data/grasp.db \
    GRASP_HOST=0.0.0.0 \
    GRASP_PORT=8000 \
    GRASP_WORKERS=1

# The dependencies (cached while pyproject.toml is unchanged), then the project's wheel (a
# source edit rebuilds only from here).
COPY --from=deps /opt/venv /opt/venv
COPY --from=wheel /wheels /tmp/wheels
RUN /opt/venv/bin/pip install --no-cache-dir --no-deps --no-index /tmp/wheels/*.whl \
    && rm -rf /tmp/wheels \
    && /opt/venv/bin/python -m offline build --database-url sqlite:////tmp/warm.db \
        --resolution 0.01 --height-max 0.03 --width-min 0.04 --width-max 0.06 --workers 1 \
        --off-grid-samples 5 --physics-samples 0 > /dev/null \
    && rm -f /tmp/warm.db* \
    && chown -R 10001:10001 /opt/numba-cache

USER 10001:10001
VOLUME ["/data"]
EXPOSE 8000

# The slim image has no curl: ask /healthz with Python's own urllib (non-2xx raises: unhealthy).
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request as u; u.urlopen('http://127.0.0.1:' + os.environ.get('GRASP_PORT', '8000') + '/healthz', timeout=4)"]

# SIGTERM: dumb-init passes it on; uvicorn finishes in-flight requests and the service marks a
# running build cancelled before it exits.
STOPSIGNAL SIGTERM
ENTRYPOINT ["dumb-init", "--"]
CMD ["python", "-m", "service"]
