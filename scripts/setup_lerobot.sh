#!/usr/bin/env bash
# The environment in which lerobot (0.4.4, the newest for Python 3.11) reads our LeRobot exports:
# .venv-lerobot, from requirements-lerobot.lock (pinned, hashed). The tests find it via LEROBOT_PYTHON.
set -euo pipefail
cd "$(dirname "$0")/.."

# torchcodec (lerobot's default video decoder, used by lerobot-dataset-viz) loads the system's FFmpeg
# libraries: Debian 12's FFmpeg 5.1.
DEBIAN_PACKAGES=(libavcodec59 libavformat59 libavutil57 libswscale6 libswresample4 libavdevice59 libavfilter8)
source scripts/debian.sh
ensure_debian_packages "${DEBIAN_PACKAGES[@]}"

[ -x .venv-lerobot/bin/python ] || .venv/bin/uv venv --quiet --python .venv/bin/python .venv-lerobot
.venv/bin/uv pip sync --quiet --python .venv-lerobot/bin/python requirements-lerobot.lock
touch .venv-lerobot/.installed
echo "setup: done (.venv-lerobot)"
