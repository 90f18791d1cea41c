#!/usr/bin/env bash
# Install everything compose-pipeline needs on a Debian machine with Python 3.11:
# the Debian libraries of the stack, then a virtual environment in .venv from the lock files.
set -euo pipefail
cd "$(dirname "$0")/.."

DEBIAN_PACKAGES=(libosmesa6 libusb-1.0-0 chromium)  # MuJoCo offscreen on CPU, open3d, the report test
PYTHON=${PYTHON:-python3}

source scripts/debian.sh
if ! "$PYTHON" -c "import ensurepip, venv" >/dev/null 2>&1; then
  DEBIAN_PACKAGES+=(python3-venv)
fi
ensure_debian_packages "${DEBIAN_PACKAGES[@]}"

if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "setup: $PYTHON is $("$PYTHON" --version 2>&1); compose-pipeline needs Python >= 3.11 (set PYTHON=...)" >&2
  exit 1
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check --require-hashes -r requirements-bootstrap.lock
.venv/bin/uv pip sync --quiet --compile-bytecode --python .venv/bin/python requirements.lock
.venv/bin/uv pip install --quiet --python .venv/bin/python --no-deps --no-build-isolation --reinstall-package compose-pipeline -e .
rm -rf compose_pipeline.egg-info  # a build by-product; the installed metadata is the one that counts
.venv/bin/python -c "from workers.robot import ik, osc; ik.warm(); osc.warm()"  # the robot checks' compiled kernels, cached
touch .venv/.installed
echo "setup: done (.venv)"
