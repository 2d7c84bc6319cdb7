# Source this file from the repository root for a shell with the suite on it:
#   source env.sh
# (the venv, the ROS 2 prefix it holds, and the colcon install space).
_needle_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)
# shellcheck disable=SC1091
source "$_needle_root/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
# shellcheck disable=SC1091
source "$_needle_root/install/setup.bash"
unset _needle_root
