#!/usr/bin/env bash
# The environment in which lerobot (0.4.4, the newest for Python 3.11) reads our LeRobot exports:
# .venv-lerobot, from requirements-lerobot.lock (pinned, hashed). The tests find it via LEROBOT_PYTHON.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv-lerobot/bin/python ] || .venv/bin/uv venv --quiet --python .venv/bin/python .venv-lerobot
.venv/bin/uv pip sync --quiet --python .venv-lerobot/bin/python requirements-lerobot.lock
touch .venv-lerobot/.installed
echo "setup: done (.venv-lerobot)"
