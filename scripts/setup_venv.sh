#!/usr/bin/env bash
# Copyright 2026 hand_kinematics contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
#
# SPDX-License-Identifier: Apache-2.0
#
# Creates .venv at the repository root for machines WITHOUT a ROS 2 distro (this dev machine
# kind, CI, plain-Python users):
#   1. the pinned ROS 2 Kilted wheels (rclpy, messages), numpy, scipy, ... and the test tools
#      from requirements/venv.txt (a complete lock, installed with --no-deps);
#   2. the tf2_msgs and mocap4r2_msgs stand-ins (interfaces/tf2_msgs, interfaces/mocap4r2_msgs),
#      built with cmake against the venv, only because the distro's packages are absent here;
#   3. this package, editable, with its console scripts in .venv/bin/;
#   4. the venv made an ament prefix for it, laid out as colcon installs an ament_python
#      package (scripts/ament_prefix.py): the ament index marker, real copies of package.xml,
#      launch/, config/, urdf/ in share/hand_kinematics/, and lib/hand_kinematics/<executable>,
#      so that ros2 launch, ros2 run and launch_ros find the package (where they exist).
#
# Idempotent: a stamp (.venv/.setup-stamp) holds hashes of everything the venv is built from
# (requirements/*.txt, the interface sources, this script, the Python used; setup.py/setup.cfg;
# the files copied into the prefix). When it matches and the venv imports rclpy, tf2_msgs.msg,
# mocap4r2_msgs.msg and hand_kinematics, it exits in a second. A changed pin, interface or
# script -> the venv is rebuilt from scratch (under a minute); only setup.py/setup.cfg changed
# -> just this package is re-installed (seconds); only a launch/config/urdf file or
# package.xml changed -> just the prefix copy is redone (well under a second).
#
# Usage: bash scripts/setup_venv.sh [--force]
# Environment: PYTHON (interpreter to build the venv from, default python3; must be 3.11),
#              HK_VENV (venv location, default <repo>/.venv).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${HK_VENV:-$ROOT/.venv}"
PYTHON="${PYTHON:-python3}"
STAMP="$VENV/.setup-stamp"
BUILD_DIR="$ROOT/build/setup_venv"
LOG="$BUILD_DIR/setup_venv.log"
IMPORT_CHECK='import rclpy, tf2_msgs.msg, mocap4r2_msgs.msg, hand_kinematics'

FORCE=0
for arg in "$@"; do
    case "$arg" in
        --force) FORCE=1 ;;
        -h|--help) sed -n '17,40p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup_venv.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
    esac
done

die() {
    echo "" >&2
    echo "setup_venv.sh: ERROR: $*" >&2
    exit 1
}

info() { echo "setup_venv.sh: $*"; }

# Run one named step, output to the log; on failure show the end of the log and stop.
step() {
    local name="$1"
    shift
    local t0=$SECONDS
    info "$name ..."
    echo "===== $name: $*" >>"$LOG"
    if ! "$@" >>"$LOG" 2>&1; then
        echo "----- last lines of $LOG -----" >&2
        grep -v "is ignored: it is neither a file nor a directory" "$LOG" | tail -n 25 >&2
        echo "------------------------------" >&2
        die "step '$name' failed (full log: $LOG). The venv is incomplete; fix the cause and re-run."
    fi
    info "$name done ($((SECONDS - t0)) s)"
}

command -v "$PYTHON" >/dev/null 2>&1 || die "Python interpreter '$PYTHON' not found (set PYTHON=...)."

# ---- the stamp: what this venv is built from --------------------------------------------
# Three parts: "base" (Python, pins, interface sources, this script) -> a change rebuilds the
# venv; "pkg" (setup.py, setup.cfg) -> a change only re-installs this package (seconds);
# "data" (what is copied into the prefix, and the script that copies it) -> a change only
# redoes the prefix layout.
compute_base_stamp() {
    (
        cd "$ROOT"
        echo "python: $("$PYTHON" -c 'import sys; print(sys.version)')"
        echo "python-exe: $("$PYTHON" -c 'import sys; print(sys.executable)')"
        echo "venv: $VENV"
        find requirements interfaces/tf2_msgs interfaces/mocap4r2_msgs -type f \
            \( -name '*.txt' -o -name '*.xml' -o -name '*.msg' -o -name '*.srv' \) -print \
            | LC_ALL=C sort \
            | while read -r f; do sha256sum "$f"; done
        sha256sum scripts/setup_venv.sh
    ) | sha256sum | cut -d' ' -f1
}
compute_pkg_stamp() {
    (cd "$ROOT" && sha256sum setup.py setup.cfg) | sha256sum | cut -d' ' -f1
}
compute_data_stamp() {
    (
        cd "$ROOT"
        find package.xml resource launch config urdf scripts/ament_prefix.py -type f -print \
            | LC_ALL=C sort \
            | while read -r f; do sha256sum "$f"; done
    ) | sha256sum | cut -d' ' -f1
}

# ---- locking: several shells (or engineers) may share this work tree ----------------------
# A shared lock while checking, an exclusive one while changing the venv. scripts/test.sh holds
# the shared lock while its tests run, so a rebuild waits for running test sessions.
LOCK="$BUILD_DIR/setup_venv.lock"
mkdir -p "$BUILD_DIR"
lock() {  # lock -s|-x
    command -v flock >/dev/null 2>&1 || return 0
    exec 9>"$LOCK"
    if ! flock -n "$1" 9; then
        info "waiting for another set-up or test run using $VENV (lock $LOCK) ..."
        flock -w 1800 "$1" 9 || die "timed out waiting for the lock $LOCK"
    fi
}
unlock() { command -v flock >/dev/null 2>&1 && flock -u 9 || true; }

WANT_BASE="$(compute_base_stamp)"
WANT_PKG="$(compute_pkg_stamp)"
WANT="base=$WANT_BASE pkg=$WANT_PKG data=$(compute_data_stamp)"
VPY="$VENV/bin/python"
up_to_date() {
    [ "$FORCE" = 0 ] && [ "$(cat "$STAMP" 2>/dev/null || true)" = "$WANT" ] \
        && [ -f "$VENV/share/hand_kinematics/package.xml" ] \
        && "$VPY" -c "$IMPORT_CHECK" >/dev/null 2>&1
}
lock -s
if up_to_date; then
    info "$VENV is up to date ($WANT); nothing to do."
    exit 0
fi
unlock
lock -x
if up_to_date; then  # built by another run meanwhile
    info "$VENV is up to date ($WANT); nothing to do."
    exit 0
fi
HAVE="$(cat "$STAMP" 2>/dev/null || true)"
if [ "$FORCE" = 1 ]; then
    info "--force: rebuilding."
    HAVE=""
elif [ "$HAVE" = "$WANT" ]; then
    info "stamp matches but '$IMPORT_CHECK' fails: rebuilding."
    HAVE=""
fi
# ONLY_PACKAGE=1: the base is unchanged, re-install this package (2: only the prefix layout).
ONLY_PACKAGE=0
if [ "$FORCE" = 0 ] && [ "${HAVE%% *}" = "base=$WANT_BASE" ] && [ -x "$VPY" ]; then
    ONLY_PACKAGE=1
    HAVE_PKG="${HAVE#* }"
    if [ "${HAVE_PKG%% *}" = "pkg=$WANT_PKG" ] && "$VPY" -c "$IMPORT_CHECK" >/dev/null 2>&1; then
        ONLY_PACKAGE=2
    fi
fi

# ---- the ament prefix layout (also the whole job when only data files changed) -------------
install_prefix_layout() {
    # Make the venv an ament prefix for this package, laid out as colcon installs an
    # ament_python package (not --symlink-install: ros2launch's os.walk does not enter folder
    # links): the ament index marker, real copies of setup.py's data_files under
    # share/hand_kinematics/, and lib/hand_kinematics/<executable> for every console script.
    # scripts/ros_env.sh and test/conftest.py set AMENT_PREFIX_PATH to the venv, so
    # ament_index_python, ros2 launch / ros2 run and launch_ros find hand_kinematics there.
    step "lay out hand_kinematics in the venv's ament prefix (share/, lib/)" \
        "$VPY" "$ROOT/scripts/ament_prefix.py" "$VENV" --python "$VPY"
    verify_layout() {
        local share="$VENV/share/hand_kinematics"
        [ -f "$VENV/share/ament_index/resource_index/packages/hand_kinematics" ] \
            || { echo "ament index marker missing"; return 1; }
        for f in package.xml launch/hand_kinematics.launch.py; do
            [ -f "$share/$f" ] && [ ! -L "$share/$f" ] || { echo "$share/$f missing or a link"; return 1; }
        done
        [ -x "$VENV/lib/hand_kinematics/hand_kinematics_node" ] \
            || { echo "lib/hand_kinematics/hand_kinematics_node missing"; return 1; }
        find "$share" "$VENV/lib/hand_kinematics" -type l | grep . && { echo "links in the layout"; return 1; }
        (cd / && env AMENT_PREFIX_PATH="$VENV" "$VPY" -c "
from ament_index_python.packages import get_package_share_directory as share
assert share('hand_kinematics') == '$share', share('hand_kinematics')
print('ament index ok:', share('hand_kinematics'))")
    }
    step "verify the prefix layout" verify_layout
}

# ---- this package (also the whole job when only setup.py / setup.cfg changed) ---------------
install_package() {
    # This package, editable. pip's PEP 660 editable install writes the console scripts itself,
    # into $VENV/bin; setup.cfg's [develop] script_dir (lib/hand_kinematics, for colcon on a
    # distro) only applies to the legacy `setup.py develop` and does not redirect them here.
    # --no-build-isolation: build with the pinned setuptools above instead of fetching one.
    step "install hand_kinematics (editable)" \
        "$VPY" -m pip install --no-deps --no-build-isolation --disable-pip-version-check \
        --no-input -e "$ROOT"

    install_prefix_layout
    verify() {
        (cd / && "$VPY" -c "$IMPORT_CHECK; print('imports ok:', rclpy.__file__)") || return 1
        [ -x "$VENV/bin/hand_kinematics_tool" ] || { echo "console script missing in $VENV/bin"; return 1; }
    }
    step "verify (imports, console scripts in .venv/bin)" verify
}

if [ "$ONLY_PACKAGE" != 0 ]; then
    : >"$LOG"
    rm -f "$STAMP"
    if [ "$ONLY_PACKAGE" = 2 ]; then
        info "only files copied into the prefix changed: laying them out again (log: $LOG)"
        install_prefix_layout
    else
        info "only setup.py / setup.cfg changed: re-installing hand_kinematics (log: $LOG)"
        install_package
    fi
    echo "$WANT" >"$STAMP"
    info "ready: $VENV"
    exit 0
fi

# ---- prerequisites (checked before anything is deleted) ---------------------------------
PYVER="$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
[ "$PYVER" = "3.11" ] || die "Python 3.11 is required (the ROS 2 wheels are cp311); '$PYTHON' is $PYVER. Set PYTHON=/path/to/python3.11."
"$PYTHON" -c 'import venv, ensurepip' 2>/dev/null \
    || die "'$PYTHON' lacks the venv/ensurepip modules (Debian: apt-get install python3.11-venv)."
command -v cmake >/dev/null 2>&1 \
    || die "cmake (>= 3.16) is required to build the message stand-ins (Debian: apt-get install cmake)."
CMAKE_VER="$(cmake --version | sed -n '1s/[^0-9]*\([0-9][0-9.]*\).*/\1/p')"
printf '%s\n3.16\n' "$CMAKE_VER" | sort -V -C -r 2>/dev/null \
    || die "cmake >= 3.16 is required, found $CMAKE_VER."
command -v cc >/dev/null 2>&1 && command -v c++ >/dev/null 2>&1 \
    || die "a C and a C++ compiler (cc, c++) are required (Debian: apt-get install build-essential)."
if command -v ninja >/dev/null 2>&1; then
    GENERATOR=(-G Ninja)
else
    command -v make >/dev/null 2>&1 || die "make or ninja is required (Debian: apt-get install make)."
    GENERATOR=(-G "Unix Makefiles")
fi

# ---- build from scratch -------------------------------------------------------------------
T_START=$SECONDS
: >"$LOG"
info "building $VENV (log: $LOG)"
rm -f "$STAMP"
rm -rf "$VENV" || die "could not remove the old $VENV (is another process writing into it?)"

step "create venv" "$PYTHON" -m venv "$VENV"

# --no-deps: requirements/venv.txt is a complete lock; pip check below proves it consistent.
step "install pinned wheels (requirements/venv.txt)" \
    "$VPY" -m pip install --no-deps --disable-pip-version-check --no-input \
    -r "$ROOT/requirements/venv.txt"
step "check installed requirements (pip check)" "$VPY" -m pip check

# The rosidl Python-generator cmake exports in the wheels name the wheel builder's Python
# and numpy include folders (/opt/python/cp311-cp311/...): point them at this venv's.
rewrite_wheel_paths() {
    local py_inc np_inc files
    py_inc="$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    np_inc="$("$VPY" -c 'import numpy; print(numpy.get_include())')"
    [ -f "$py_inc/Python.h" ] || { echo "Python.h not found in $py_inc (install python3.11-dev)"; return 1; }
    files="$(grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake || true)"
    [ -n "$files" ] || { echo "no wheel cmake file names /opt/python; nothing to rewrite"; return 0; }
    echo "$files" | while read -r f; do
        sed -i \
            -e "s#/opt/python/cp311-cp311/include/python3\.11#$py_inc#g" \
            -e "s#/opt/python/cp311-cp311/lib/python3\.11/site-packages/numpy/_core/include#$np_inc#g" \
            "$f"
        echo "rewrote $f"
    done
    if grep -l '/opt/python/cp311-cp311' "$VENV"/share/*/cmake/*.cmake; then
        echo "paths to /opt/python remain in the files above (unknown form); refusing to go on"
        return 1
    fi
}
step "point wheel cmake exports at this venv" rewrite_wheel_paths

# The stand-ins tf2_msgs and mocap4r2_msgs: real rosidl-generated interface packages from
# interfaces/<name>, installed into the venv (tf2_msgs first; mocap4r2_msgs needs only the
# wheels' std_msgs and geometry_msgs).
build_stand_in() {
    local name="$1" build="$BUILD_DIR/$1"
    rm -rf "$build"
    step "configure $name stand-in (cmake)" \
        env PATH="$VENV/bin:$PATH" cmake -S "$ROOT/interfaces/$name" -B "$build" \
        "${GENERATOR[@]}" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_PREFIX_PATH="$VENV" \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$VPY" \
        -DPython3_FIND_VIRTUALENV=ONLY \
        -DBUILD_TESTING=OFF
    step "build and install $name stand-in" \
        env PATH="$VENV/bin:$PATH" cmake --build "$build" --target install --parallel 2
}
build_stand_in tf2_msgs
build_stand_in mocap4r2_msgs

install_package

echo "$WANT" >"$STAMP"
info "ready: $VENV ($(du -sh "$VENV" | cut -f1), $((SECONDS - T_START)) s). Try: $VPY -c 'import rclpy, hand_kinematics'"
