#!/usr/bin/env bash
# Build the msg_defs rosidl package with plain cmake and install it into the venv.
# Usage: scripts/build_msgs.sh VENV
set -euo pipefail
venv=$(cd "$1" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
build="$root/build/msg_defs"
mkdir -p "$build"
export AMENT_PREFIX_PATH="$venv"
export PATH="$venv/bin:$PATH"
cmake -S "$root/msg_defs" -B "$build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
  -DCMAKE_PREFIX_PATH="$venv" -DCMAKE_INSTALL_PREFIX="$venv" \
  -DPython3_EXECUTABLE="$venv/bin/python" \
  -DCMAKE_PROJECT_INCLUDE="$root/scripts/fix_manylinux_includes.cmake" >"$build/configure.log" 2>&1 \
  || { tail -40 "$build/configure.log"; echo "msg_defs: cmake configure failed (log: $build/configure.log)"; exit 1; }
cmake --build "$build" -j2 >"$build/build.log" 2>&1 \
  || { grep -m20 -iE "error" "$build/build.log"; echo "msg_defs: build failed (log: $build/build.log)"; exit 1; }
cmake --install "$build" >"$build/install.log" 2>&1 \
  || { tail -20 "$build/install.log"; echo "msg_defs: install failed"; exit 1; }
