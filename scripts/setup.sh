#!/usr/bin/env bash
# Installs everything beamviz needs on a fresh Debian/Ubuntu machine: the Mesa OpenGL stack
# (llvmpipe through EGL works without a GPU), Xvfb for the windowed viewer and its tests, and
# the Python package itself. `--test` also installs the test extra (which holds Ray, so the
# cluster tests run) and the reference-renderer extra.
set -euo pipefail
cd "$(dirname "$0")/.."
sudo_cmd=""
[ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
# libopengl0 (libOpenGL.so.0, GLVND's GL entry points without GLX) lets
# tests/gpu/test_surface_pass.py query block member offsets through ctypes.
packages="libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libopengl0 libglfw3 xvfb xauth"
missing=""
for p in $packages; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
if [ -n "$missing" ]; then
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq $missing >/dev/null
fi
extras=""
[ "${1:-}" = "--test" ] && extras="[test,reference]"
python3 -m pip install -q --disable-pip-version-check -e ".${extras}"
