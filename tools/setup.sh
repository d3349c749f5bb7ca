#!/usr/bin/env bash
# One-command set-up of InterScene on a fresh Debian 12 / Python 3.11 machine (or Ubuntu 24.04 with a
# system ROS 2 Jazzy in /opt/ros/jazzy). Idempotent: every stage is skipped when its inputs are unchanged,
# so a second run with nothing changed takes a few seconds.
#
# Stages: Debian packages (offscreen GL) -> venv -> pinned Python + ROS 2 wheels -> CMake path fix of the
# wheels -> editable project packages -> colcon build (tf2_msgs underlay if missing, then ros_ws) ->
# `ros2` stand-in where no ros2cli exists.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${INTERSCENE_VENV:-$ROOT/.venv}
PYTHON=${PYTHON:-python3.11}
STAMPS=$VENV/.interscene-stamps
SYSTEM_ROS=/opt/ros/jazzy

log() { printf '[setup] %s\n' "$*"; }
hash_of() { { cat "$@" 2>/dev/null || true; } | sha256sum | cut -c1-16; }
stage_done() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
mark_done() { mkdir -p "$STAMPS"; echo "$2" > "$STAMPS/$1"; }

install_debian_packages() {
  local wanted=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6)
  local missing=()
  for p in "${wanted[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then sudo="sudo -n"; else
      log "WARNING: missing Debian packages ${missing[*]} (offscreen rendering) and no root: install them by hand"
      return 0
    fi
  fi
  log "installing Debian packages: ${missing[*]}"
  $sudo apt-get update -qq || log "WARNING: apt-get update failed; trying the install anyway"
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" \
    >/dev/null || log "WARNING: could not install ${missing[*]}: video rendering may not work"
}

create_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
    log "creating venv $VENV with $($PYTHON --version)"
    if [ -d "$SYSTEM_ROS" ]; then
      "$PYTHON" -m venv --system-site-packages "$VENV"
    else
      "$PYTHON" -m venv "$VENV"
    fi
  fi
}

install_python_packages() {
  local reqs=("$ROOT/requirements/python.txt")
  [ -d "$SYSTEM_ROS" ] || reqs+=("$ROOT/requirements/ros.txt")
  local key
  key=$(hash_of "${reqs[@]}" "$ROOT/requirements/lock.txt")
  stage_done pip "$key" && return 0
  log "installing pinned Python packages (first run: a few minutes)"
  local args=()
  for r in "${reqs[@]}"; do args+=(-r "$r"); done
  # The ROS wheels' bootstrap .pth re-executes Python with LD_LIBRARY_PATH set; drop inherited guards.
  # pip warns once per package about index folders of this machine's pip config that do not exist.
  env -u _ROS_WHEELS_BOOTSTRAP_COMPLETE "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
    "${args[@]}" -c "$ROOT/requirements/lock.txt" 2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
  mark_done pip "$key"
}

fix_wheel_cmake_paths() {
  # The wheels' CMake export files name the wheel build machine's Python include and numpy paths.
  [ -d "$SYSTEM_ROS" ] && return 0
  local py_inc np_inc
  py_inc=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
  np_inc=$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')
  local files
  files=$(grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true)
  [ -z "$files" ] && return 0
  log "rewriting wheel build paths in $(echo "$files" | wc -l) CMake export files"
  # shellcheck disable=SC2086
  sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#${np_inc}#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#${py_inc}#g" $files
}

install_project_packages() {
  local key
  key=$(hash_of "$ROOT/core/pyproject.toml" "$ROOT/training/pyproject.toml")
  stage_done project "$key" && return 0
  log "installing the project's Python packages (editable)"
  local pkgs=(-e "$ROOT/core")
  [ -f "$ROOT/training/pyproject.toml" ] && pkgs+=(-e "$ROOT/training")
  env -u _ROS_WHEELS_BOOTSTRAP_COMPLETE "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
    --no-build-isolation --no-deps "${pkgs[@]}"
  mark_done project "$key"
}

colcon_env() {
  # shellcheck disable=SC1091
  source "$VENV/bin/activate"
  set +u
  [ -d "$SYSTEM_ROS" ] && source "$SYSTEM_ROS/setup.bash"
  set -u
  export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
}

build_inputs_hash() {
  # Files whose change needs a rebuild; Python modules are symlinked (--symlink-install) and need none.
  (cd "$ROOT" && find third_party ros_ws/src -type f \( -name package.xml -o -name CMakeLists.txt \
      -o -name setup.py -o -name setup.cfg -o -name '*.msg' -o -name '*.srv' -o -name '*.action' \
      -o -path '*/resource/*' \) -print0 | sort -z | xargs -0 sha256sum) | sha256sum | cut -c1-16
}

build_workspace() {
  local key
  key=$(build_inputs_hash)
  stage_done colcon "$key" && [ -f "$ROOT/ros_ws/install/setup.bash" ] && return 0
  (
    colcon_env
    if ! "$VENV/bin/python" -c 'import tf2_msgs.msg' >/dev/null 2>&1 \
        && [ ! -f "$ROOT/ros_ws/underlay/install/setup.bash" ]; then
      log "building tf2_msgs (not provided by the installed ROS 2)"
      mkdir -p "$ROOT/ros_ws/underlay"
      (cd "$ROOT/ros_ws/underlay" && colcon build --base-paths "$ROOT/third_party" \
         --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" >/dev/null) \
        || { log "tf2_msgs build failed; see ros_ws/underlay/log/latest_build"; exit 1; }
    fi
    set +u
    [ -f "$ROOT/ros_ws/underlay/install/setup.bash" ] && source "$ROOT/ros_ws/underlay/install/setup.bash"
    set -u
    log "colcon build ros_ws"
    cd "$ROOT/ros_ws"
    colcon build --symlink-install --event-handlers console_cohesion- \
      --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" >/dev/null \
      || { log "colcon build failed; see ros_ws/log/latest_build"; exit 1; }
  )
  mark_done colcon "$key"
}

install_ros2_standin() {
  local target=$VENV/bin/ros2
  if [ -d "$SYSTEM_ROS" ] && [ -x "$SYSTEM_ROS/bin/ros2" ]; then
    # A real ros2cli exists: the stand-in must not shadow it.
    [ -L "$target" ] && rm -f "$target"
    return 0
  fi
  [ -L "$target" ] && rm -f "$target"
  printf '#!/usr/bin/env bash\n# ros2 stand-in (no ros2cli installed): run, bag info.\nexec "%s" "%s" "$@"\n' \
    "$VENV/bin/python" "$ROOT/tools/ros2_standin.py" > "$target"
  chmod +x "$target"
}

main() {
  local t0=$SECONDS
  install_debian_packages
  create_venv
  install_python_packages
  fix_wheel_cmake_paths
  install_project_packages
  build_workspace
  install_ros2_standin
  log "ready in $((SECONDS - t0)) s — run: source env.sh"
}

main "$@"
