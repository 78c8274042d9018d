#!/usr/bin/env bash
# Create or update .venv with the pinned dependencies and an editable install of cog_ros.
# Called by `make venv` (and so by `make demo` / `make test`) only when requirements.txt or setup.py changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3.11}"
VENV=.venv

# open3d needs libusb at import time; install it when missing and we are allowed to.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo '[bootstrap] installing libusb-1.0-0 (needed by open3d)'
    apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }
  else
    echo '[bootstrap] WARNING: libusb-1.0-0 is missing and we are not root; open3d will not import' >&2
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "[bootstrap] creating $VENV with $PY"
  "$PY" -m venv "$VENV"
fi
# The ROS wheels re-exec python through a .pth bootstrap; an inherited marker would break it.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE PYTHONPATH || true
pip_install() {
  # pip's exit status must survive the filter that hides noisy "Location ... ignored" warnings.
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check "$@" 2>&1 \
    | { grep -v '^WARNING: Location' || true; }
  return "${PIPESTATUS[0]}"
}
pip_install --upgrade 'pip>=24' 'setuptools>=70' wheel
echo '[bootstrap] installing pinned dependencies (requirements.txt)'
pip_install -r requirements.txt
pip_install --no-deps --no-build-isolation -e .
# Check from another directory, so the imports come from the venv, not from the work tree.
(cd / && "$OLDPWD/$VENV/bin/python" -c 'import rclpy, cv2, numpy, scipy, rosbags, mcap_ros2, open3d, cog_ros, msg_adapters') \
  || { echo '[bootstrap] import check failed' >&2; exit 1; }
touch "$VENV/.installed"
echo '[bootstrap] .venv ready'
