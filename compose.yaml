# Two replicas of the grasp service on one PostgreSQL server (the shared table store).
#
#   docker compose up -d --build       # or: podman-compose up -d (README: Compose)
#   curl -s localhost:8001/readyz; curl -s localhost:8002/readyz
#   docker compose down                # -v also drops the database and kernel-cache volumes
#
# Each replica migrates the store at start (Alembic, serialised by a PostgreSQL advisory lock),
# asks for the default build (job creation's lock lets exactly one replica run it; the other
# follows the active pointer) and serves the same table set. Each has its own /data volume,
# which holds only its compiled-kernel cache here, and a read-only root.
#
# Variables (shell or .env): GRASP_IMAGE [grasp-service], GRASP_POSTGRES_IMAGE
# [docker.io/library/postgres:16-bookworm], GRASP_DB_PASSWORD [grasp: change it],
# GRASP_PORT_1 / GRASP_PORT_2 [8001 / 8002], GRASP_BUILD_RESOLUTION [0.001].
name: grasp

# podman-compose: no pod (the replicas would share one network namespace and port 8000); each
# container on the project's network, where the service names resolve.
x-podman:
  in_pod: false

x-grasp: &grasp
  image: ${GRASP_IMAGE:-grasp-service}
  build: .
  read_only: true
  tmpfs:
    - /tmp
  cap_drop:
    - ALL
  security_opt:
    - no-new-privileges
  environment:
    GRASP_DATABASE_URL: postgresql+psycopg://grasp:${GRASP_DB_PASSWORD:-grasp}@db:5432/grasp
    GRASP_BUILD_RESOLUTION: ${GRASP_BUILD_RESOLUTION:-0.001}
  depends_on:
    db:
      condition: service_healthy
  # A replica that finds the database not yet accepting connections exits; it is started again
  # (engines that cannot wait for the database's health check, e.g. podman < 4.6, rely on it).
  restart: on-failure

services:
  db:
    image: ${GRASP_POSTGRES_IMAGE:-docker.io/library/postgres:16-bookworm}
    environment:
      POSTGRES_USER: grasp
      POSTGRES_PASSWORD: ${GRASP_DB_PASSWORD:-grasp}
      POSTGRES_DB: grasp
    volumes:
      - db-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "grasp", "-d", "grasp"]
      interval: 5s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  grasp-1:
    <<: *grasp
    ports:
      - "${GRASP_PORT_1:-8001}:8000"
    volumes:
      - grasp-1-data:/data

  grasp-2:
    <<: *grasp
    ports:
      - "${GRASP_PORT_2:-8002}:8000"
    volumes:
      - grasp-2-data:/data

volumes:
  db-data:
  grasp-1-data:
  grasp-2-data:
