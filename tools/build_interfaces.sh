#!/bin/sh
# Generate the ROS 2 interface packages of interfaces/ (tf2_msgs, control_msgs) into a venv.
#
# PyPI has wheels of the Jazzy message packages rclpy needs, but not of tf2_msgs (live /tf) or
# control_msgs (FollowJointTrajectory). It does have wheels of ament_cmake and of the rosidl
# generators (pinned in requirements.txt), so the two are generated here from their interface
# definitions, the way a ROS build farm does it:
#   1. the wheels' exported CMake targets name the Python and NumPy include directories of
#      the machine they were built on; they are pointed at this venv's interpreter;
#   2. colcon builds interfaces/<pkg> (CMake, C and C++ compilers: cmake and g++ on PATH)
#      with the venv as the only prefix, the build tree in VENV/ros-interfaces/;
#   3. the packages are installed into the venv's own prefix, as the wheels are: the Python
#      packages in its site-packages, the libraries in VENV/lib. The wheels' start-up hook
#      (ros_wheels_bootstrapper) puts VENV/lib on LD_LIBRARY_PATH, which is where rclpy's
#      typesupport loading (dlopen by library name) finds the generated libraries, so
#      VENV/bin/python imports and uses them without anything sourced or set. (colcon also
#      leaves its setup.sh and local_setup.sh in VENV: nothing needs them.)
# Running it again rebuilds only what changed. interfaces/ holds a COLCON_IGNORE, so a
# `colcon build` of this repository in a ROS workspace never builds duplicates of the
# distribution's packages; here they are built by explicit path, which colcon still accepts.
#
# Usage: tools/build_interfaces.sh VENV   (VENV: a Python 3.12 venv with requirements.txt)

set -eu

if [ $# -ne 1 ]; then
    echo "usage: $0 VENV" >&2
    exit 2
fi
repo=$(cd "$(dirname "$0")/.." && pwd)
venv=$(cd "$1" && pwd)
py=$venv/bin/python
work=$venv/ros-interfaces
packages="tf2_msgs control_msgs"

fail() {
    printf 'error: %s\n' "$*" >&2
    exit 1
}

"$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null \
    || fail "$py is not a working Python 3.12"
for tool in cmake c++ cc; do
    command -v "$tool" >/dev/null 2>&1 \
        || fail "'$tool' not found: generating the interfaces needs CMake and a C/C++" \
            "compiler (Debian/Ubuntu: apt-get install cmake g++)"
done
for config in ament_cmake/cmake/ament_cmakeConfig.cmake \
        rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake; do
    [ -f "$venv/share/$config" ] \
        || fail "$venv/share/$config is missing: install requirements.txt into $venv first"
done
[ -x "$venv/bin/colcon" ] || fail "$venv/bin/colcon is missing: install requirements.txt first"

# 1. The include directories of the wheels' generated-Python targets, for this interpreter.
py_include=$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_include=$("$py" -c 'import numpy; print(numpy.get_include())')
[ -f "$py_include/Python.h" ] \
    || fail "no Python.h in $py_include: the Python 3.12 development headers are needed"
# A file is rewritten only where it changes: CMake reconfigures when a file it read is newer.
for file in "$venv"/share/*/cmake/*__rosidl_generator_pyExport.cmake; do
    sed -e "/INTERFACE_INCLUDE_DIRECTORIES/s#[^\"; ]*/include/python3\.12#$py_include#g" \
        -e "/INTERFACE_INCLUDE_DIRECTORIES/s#[^\"; ]*/numpy/_core/include#$np_include#g" \
        "$file" >"$file.new"
    if cmp -s "$file" "$file.new"; then rm -f "$file.new"; else mv "$file.new" "$file"; fi
done

# 2. and 3. Build and install into the venv, with nothing from the caller's ROS environment.
paths=''
for package in $packages; do
    paths="$paths $repo/interfaces/$package"
done
start=$(date +%s)
echo "Generating$(printf ' %s' $packages) into $venv (build log: $work/build.log)"
# The build's output goes to a log file, whose end is shown when the build fails.
log=$work/build.log
mkdir -p "$work"
# shellcheck disable=SC2086  # $paths: one word per package directory
if ! env -u PYTHONPATH -u LD_LIBRARY_PATH -u COLCON_DEFAULTS_FILE -u COLCON_LOG_PATH \
        -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
        PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" \
        COLCON_HOME="$work/colcon_home" \
        "$venv/bin/colcon" --log-base "$work/log" build \
            --paths $paths \
            --build-base "$work/build" --install-base "$venv" --merge-install \
            --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$py" \
        >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    fail "generating the interface packages failed (the whole output: $log)"
fi
echo "Generated in $(( $(date +%s) - start )) s"

# What the project relies on, checked as a user would run it: this interpreter alone.
(cd / && env -i PATH=/usr/bin:/bin HOME="${HOME:-/}" "$py" -c \
    'from tf2_msgs.msg import TFMessage; from control_msgs.action import FollowJointTrajectory') \
    || fail "the generated packages do not import with $py"
