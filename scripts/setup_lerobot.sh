#!/usr/bin/env bash
# The environment in which lerobot (0.4.4, the newest for Python 3.11) reads our LeRobot exports:
# .venv-lerobot, from requirements-lerobot.lock (pinned, hashed). The tests find it via LEROBOT_PYTHON.
set -euo pipefail
cd "$(dirname "$0")/.."

# torchcodec (lerobot's default video decoder, used by lerobot-dataset-viz) loads the system's FFmpeg
# libraries: Debian 12's FFmpeg 5.1.
DEBIAN_PACKAGES=(libavcodec59 libavformat59 libavutil57 libswscale6 libswresample4 libavdevice59 libavfilter8)
missing=()
for pkg in "${DEBIAN_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -eq 0 ]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    echo "setup: these Debian packages are missing: ${missing[*]}" >&2
    echo "setup: run this, then run the same make command again:" >&2
    echo "  sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
fi
[ -x .venv-lerobot/bin/python ] || .venv/bin/uv venv --quiet --python .venv/bin/python .venv-lerobot
.venv/bin/uv pip sync --quiet --python .venv-lerobot/bin/python requirements-lerobot.lock
touch .venv-lerobot/.installed
echo "setup: done (.venv-lerobot)"
