#!/usr/bin/env bash
# Source ROS 2 Jazzy and the built workspace (install/setup.bash: colcon-bash, pinned in requirements.txt,
# writes it; tests/test_graph_colcon.py checks it is there and puts `lilo` on PATH), then run the bringup script (arguments pass through).
# `docker run ... lilodriver bash` (or any command that is not an option) runs that command instead.
set -e
source /opt/ros/jazzy/setup.bash
source /lilodriver/install/setup.bash
cd /lilodriver
if [[ $# -gt 0 && $1 != --* ]]; then
  exec "$@"
fi
exec scripts/bringup.sh --ros "$@"
