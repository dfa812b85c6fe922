#!/usr/bin/env bash
# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# The end-to-end demo on a fresh machine (no ROS distro needed):
#
#   bash scripts/demo.sh [--duration-scale F] [--rate HZ] [--output DIR] [--seed N]
#
# Builds (or re-uses) the project venv, applies the loopback-only ROS environment, then runs
# the mocap simulator and hand_kinematics_node as separate processes over loopback DDS,
# identifies the hand in S1 and prints one status line per second. The report (PNG figures,
# summary.txt, calibration.yaml) goes to ./demo_report or --output. ~30-40 s by default.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_venv.sh"
# shellcheck source=scripts/ros_env.sh
source "$root/scripts/ros_env.sh"
exec "${HK_VENV:-$root/.venv}/bin/python" -m hand_kinematics.tools.demo "$@"
