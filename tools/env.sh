# Source this file (bash or zsh) to use the dac-ros workspace in a shell:
#     source tools/env.sh
# It activates the project's venv (ROS 2 Jazzy from PyPI wheels), sources the
# colcon install space, and puts the venv's own ROS packages back on the ament
# index (install/setup.bash alone leaves only the workspace's packages there).
# Run `make setup` first.

if [ -n "${BASH_SOURCE[0]:-}" ]; then _dac_here="${BASH_SOURCE[0]}"; else _dac_here="$0"; fi
_dac_root="$(cd "$(dirname "$_dac_here")/.." && pwd)"

if [ ! -f "$_dac_root/install/setup.sh" ] || [ ! -x "$_dac_root/.venv/bin/python" ]; then
    echo "dac-ros: the workspace is not set up; run 'make setup' in $_dac_root" >&2
    unset _dac_here _dac_root
    return 1 2>/dev/null || exit 1
fi

VIRTUAL_ENV="$_dac_root/.venv"
export VIRTUAL_ENV
case ":$PATH:" in *":$VIRTUAL_ENV/bin:"*) ;; *) PATH="$VIRTUAL_ENV/bin:$PATH" ;; esac
export PATH

# The colcon install space (sets AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH
# for our packages). COLCON_CURRENT_PREFIX makes the POSIX script relocatable.
COLCON_CURRENT_PREFIX="$_dac_root/install"
. "$_dac_root/install/setup.sh"
unset COLCON_CURRENT_PREFIX

case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV" ;;
esac
export AMENT_PREFIX_PATH

case ":$PATH:" in *":$_dac_root/tools/bin:"*) ;; *) PATH="$_dac_root/tools/bin:$PATH" ;; esac
export PATH
export DAC_ROS_ROOT="$_dac_root"
unset _dac_here _dac_root
