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
# The ONE place that defines how ROS 2 runs on a machine without a ROS distro (dev, CI):
# all DDS traffic stays on loopback, each run gets a ROS domain of its own, and logs go to a
# temporary folder. Source it (do not execute it):
#
#   source scripts/ros_env.sh
#
# test/conftest.py applies the same settings (setdefault) so that running pytest directly is
# equally safe. Values already set in the environment are kept, except that
# ROS_AUTOMATIC_DISCOVERY_RANGE is always LOCALHOST: no ROS traffic may leave this machine.

_hk_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# Discovery only with participants on this host (Kilted; ROS_LOCALHOST_ONLY is deprecated).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# No static peers: they could name another host.
export ROS_STATIC_PEERS=''

# Second guard: Fast DDS transports restricted to 127.0.0.1. Fast DDS 3 (Kilted) reads
# FASTDDS_DEFAULT_PROFILES_FILE; the old name FASTRTPS_DEFAULT_PROFILES_FILE still works but
# makes rmw_fastrtps print a deprecation warning for every participant, so it is not set here.
export FASTDDS_DEFAULT_PROFILES_FILE="${FASTDDS_DEFAULT_PROFILES_FILE:-$_hk_root/config/fastdds_loopback.xml}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# A domain of its own per run (1..100 are valid on Linux and clear of the usual default 0).
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
    ROS_DOMAIN_ID=$(( (RANDOM % 100) + 1 ))
fi
export ROS_DOMAIN_ID
# Logs and ROS home in a temporary folder, never in ~/.ros.
if [ -z "${ROS_HOME:-}" ]; then
    ROS_HOME="$(mktemp -d "${TMPDIR:-/tmp}/hand_kinematics-ros.XXXXXX")"
fi
export ROS_HOME
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROS_HOME/log}"
mkdir -p "$ROS_LOG_DIR"
# Outside a sourced ROS distro, the venv is the ament prefix (messages, rmw, hand_kinematics).
if [ -z "${AMENT_PREFIX_PATH:-}" ] && [ -d "${HK_VENV:-$_hk_root/.venv}/share/ament_index" ]; then
    export AMENT_PREFIX_PATH="${HK_VENV:-$_hk_root/.venv}"
fi
unset _hk_root
