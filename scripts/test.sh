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
# The test command for machines without a ROS 2 distro (README, CI): set up .venv if needed
# (seconds when nothing changed), then run the whole test suite with ROS 2 kept on loopback.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k ros_env -x`.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_venv.sh"
# shellcheck source=scripts/ros_env.sh
source "$ROOT/scripts/ros_env.sh"

cd "$ROOT"
# One BLAS/OpenMP thread per process: the tests' matrices are small, and on a busy 2-core
# machine multithreaded BLAS spins against the nodes the tests start (measured: an
# identification 4x slower).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
echo "test.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE" \
    "FASTDDS_DEFAULT_PROFILES_FILE=$FASTDDS_DEFAULT_PROFILES_FILE"
# Hold the set-up lock shared while the tests run: a concurrent set-up waits instead of
# rebuilding the venv under our feet.
if command -v flock >/dev/null 2>&1; then
    exec 9>"$ROOT/build/setup_venv/setup_venv.lock"
    flock -s 9
fi
status=0
"${HK_VENV:-$ROOT/.venv}/bin/python" -m pytest test -p no:cacheprovider -ra "$@" 9>&- || status=$?
rm -rf "$ROS_HOME"
exit "$status"
