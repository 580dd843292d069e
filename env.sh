# Source me: `. ./env.sh` gives a shell with the venv active and the colcon install sourced.
_pa_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ ! -x "$_pa_root/.venv/bin/python" ] || [ ! -f "$_pa_root/install/setup.bash" ]; then
    echo "env.sh: run 'make setup' in $_pa_root first." >&2
    return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
. "$_pa_root/.venv/bin/activate"
# The ROS 2 wheels keep their ament index in the venv's share/: put it on the path before the overlay.
export AMENT_PREFIX_PATH="$_pa_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# shellcheck disable=SC1091
. "$_pa_root/install/setup.bash"
# The installed executables live in lib/pneumatic_arc (the `ros2 run` layout); put them on PATH too.
export PATH="$_pa_root/install/pneumatic_arc/lib/pneumatic_arc:$PATH"
export PNEUMATIC_ARC_ROOT="$_pa_root"
echo "pneumatic_arc environment ready: $(python --version), install/ sourced"
unset _pa_root
