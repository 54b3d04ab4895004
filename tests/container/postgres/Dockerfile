# A local stand-in for the official PostgreSQL image (docker.io/library/postgres), for the
# compose test where no image registry can be reached: Debian's postgresql package on the same
# base as the service's image (BASE_IMAGE: scripts/container-runtime.sh's stand-in under podman),
# with the official image's interface as compose.yaml uses it: POSTGRES_USER, POSTGRES_PASSWORD,
# POSTGRES_DB, the data folder /var/lib/postgresql/data (a volume), port 5432, pg_isready.
# The server's own binaries go first on PATH (Debian's wrappers in /usr/bin look for the
# package's default cluster, which is dropped).
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}

# hadolint ignore=DL3008
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends postgresql \
    && rm -rf /var/lib/apt/lists/* \
    && { pg_dropcluster --stop "$(ls /usr/lib/postgresql)" main 2>/dev/null || true; } \
    && ln -s /usr/lib/postgresql/*/bin/* /usr/local/bin/ \
    && mkdir -p /var/lib/postgresql/data /var/run/postgresql \
    && chown -R postgres:postgres /var/lib/postgresql /var/run/postgresql \
    && chmod 0700 /var/lib/postgresql/data

COPY entrypoint.sh /usr/local/bin/postgres-entrypoint
ENV PGDATA=/var/lib/postgresql/data \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
# hadolint ignore=DL3066
USER postgres
VOLUME ["/var/lib/postgresql/data"]
EXPOSE 5432
STOPSIGNAL SIGINT
ENTRYPOINT ["postgres-entrypoint"]
