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
# The end-to-end demo on a fresh machine (no ROS distro needed):
#
#   bash scripts/demo.sh [--duration-scale F] [--subject random|table] [--oblique]
#                        [--ruler-error MM] [--refine-steps N] [--rate HZ] [--output DIR]
#                        [--seed N]
#
# Builds (or re-uses) the project venv, applies the loopback-only ROS environment, then runs
# the mocap simulator (a random subject by default) and hand_kinematics_node as separate
# processes over loopback DDS: S1 and ~/identify (table-based), a judging phase, the
# calibration protocol between ~/start_recording and ~/stop_recording (identification from
# motion), the judging phase again, and once more with refine_steps. One status line per
# second; at the end a comparison table of the calibrations. The report (PNG figures,
# summary.txt, calibrations) goes to ./demo_report or --output. About 2 min by default.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_venv.sh"
# shellcheck source=scripts/ros_env.sh
source "$root/scripts/ros_env.sh"
exec "${HK_VENV:-$root/.venv}/bin/python" -m hand_kinematics.tools.demo "$@"
