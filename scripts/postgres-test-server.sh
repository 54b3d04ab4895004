#!/usr/bin/env bash
# Start a local PostgreSQL for the store's PostgreSQL tests and print its URL (idempotent).
# Needs root and Debian's packages; prints nothing and exits 1 where it cannot.
set -euo pipefail
if ! command -v pg_ctlcluster >/dev/null 2>&1; then
  "$(dirname "$0")/apt-install.sh" postgresql >&2
fi
version=$(ls /etc/postgresql | sort -n | tail -n 1)
pg_ctlcluster "$version" main start >&2 2>/dev/null || true
for _ in $(seq 30); do
  su postgres -c "pg_isready -q" && break
  sleep 1
done
su postgres -c "psql -tAc \"SELECT 1 FROM pg_roles WHERE rolname='grasp_test'\"" | grep -q 1 \
  || su postgres -c "psql -q -c \"CREATE USER grasp_test WITH PASSWORD 'grasp_test'\"" >&2
su postgres -c "psql -tAc \"SELECT 1 FROM pg_database WHERE datname='grasp_test'\"" | grep -q 1 \
  || su postgres -c "psql -q -c 'CREATE DATABASE grasp_test OWNER grasp_test'" >&2
echo "postgresql+psycopg://grasp_test:grasp_test@127.0.0.1:5432/grasp_test"
