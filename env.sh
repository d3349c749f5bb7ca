# Source this file from bash (not sh) at the repository root: `source env.sh`.
# Gives a shell where `ros2 run ...`, the built interfaces, the core library and training all work.
# Order matters: venv -> system ROS (if any) -> venv on AMENT/CMAKE prefix paths -> tf2_msgs underlay -> ros_ws.
# DDS discovery is kept on this machine unless the caller chose otherwise.

if [ -z "${BASH_VERSION:-}" ]; then
  echo "env.sh must be sourced from bash" >&2
  return 1 2>/dev/null || exit 1
fi

INTERSCENE_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
export INTERSCENE_ROOT
_interscene_venv=${INTERSCENE_VENV:-$INTERSCENE_ROOT/.venv}

if [ ! -x "$_interscene_venv/bin/python" ] || [ ! -f "$INTERSCENE_ROOT/ros_ws/install/setup.bash" ]; then
  echo "env.sh: the project is not set up yet; run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi

_interscene_restore_u=$([[ $- == *u* ]] && echo 1)
set +u
# The ROS wheels' bootstrap re-executes Python once with LD_LIBRARY_PATH extended; an inherited guard
# with a replaced LD_LIBRARY_PATH breaks rclpy, so start clean.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
source "$_interscene_venv/bin/activate"
[ -f /opt/ros/jazzy/setup.bash ] && source /opt/ros/jazzy/setup.bash
export AMENT_PREFIX_PATH="$_interscene_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_interscene_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
[ -f "$INTERSCENE_ROOT/ros_ws/underlay/install/setup.bash" ] && source "$INTERSCENE_ROOT/ros_ws/underlay/install/setup.bash"
source "$INTERSCENE_ROOT/ros_ws/install/setup.bash"
[ -n "$_interscene_restore_u" ] && set -u
unset _interscene_restore_u _interscene_venv

export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-47}
# Shared-memory transport leaves stale segments behind killed processes in containers; UDP on loopback is enough.
export FASTDDS_BUILTIN_TRANSPORTS=${FASTDDS_BUILTIN_TRANSPORTS:-UDPv4}
export MUJOCO_GL=${MUJOCO_GL:-egl}
export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-$MUJOCO_GL}
