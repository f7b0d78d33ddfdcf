#!/usr/bin/env bash
# Build the workspace with colcon (from PyPI, in the project venv), as on a ROS 2 Jazzy machine:
# install/<pkg>/lib/<pkg>/<exe> and install/setup.bash, so `ros2 run` finds the nodes.
#   scripts/colcon_build.sh [BUILD_BASE INSTALL_BASE]   (default ros2_ws/build ros2_ws/install)
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
build_base="${1:-$REPO/ros2_ws/build}"
install_base="${2:-$REPO/ros2_ws/install}"
cd "$REPO/ros2_ws"
colcon --log-base "$build_base/log" build --symlink-install --base-paths src \
    --build-base "$build_base" --install-base "$install_base" --event-handlers console_direct-
echo "built: source $install_base/setup.bash, then ros2 run heli_sim plant (with ros2cli installed)" >&2
