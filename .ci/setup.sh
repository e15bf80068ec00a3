#!/usr/bin/env bash
# Installs what the full test suite needs beyond cargo: Debian's Chromium (browser tests),
# playwright-core (drives it; no browser download), the Rerun reader (rerun-sdk 0.36.3),
# schemathesis 4.32.5 (tests/openapi.rs fuzzes the server against its OpenAPI document) and
# openapi-python-client 0.29.1 (tests/python_client.rs generates a client from that document
# and drives the server with it; it brings the httpx and attrs the client imports), and Debian's
# slurm-wlm and munge (tests/slurm.rs starts a private one-node cluster with them).
# Idempotent: skips what is already there.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi

if ! command -v sbatch >/dev/null 2>&1 || [ ! -x /usr/sbin/slurmctld ] || [ ! -x /usr/sbin/slurmd ] \
  || [ ! -x /usr/sbin/munged ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

if [ ! -d tests/browser/node_modules/playwright-core ]; then
  (cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)
fi

if ! python3 -c "import rerun, datafusion, pandas" >/dev/null 2>&1 || ! command -v rerun >/dev/null 2>&1; then
  python3 -m pip install --quiet --disable-pip-version-check "rerun-sdk[datafusion]==0.36.3"
fi
rerun analytics disable >/dev/null 2>&1 || true

if ! schemathesis --version 2>/dev/null | grep -q "4\.32\.5"; then
  python3 -m pip install --quiet --disable-pip-version-check "schemathesis==4.32.5"
fi

if ! openapi-python-client --version 2>/dev/null | grep -q "0\.29\.1"; then
  python3 -m pip install --quiet --disable-pip-version-check "openapi-python-client==0.29.1"
fi
