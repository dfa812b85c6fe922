# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
"""
Pure, batch-first kinematics on numpy arrays (no ROS, no I/O).

Arrays are batch-first: a point set has shape ``(N, ..., 3)``, a homogeneous transform
``(N, 4, 4)``. Units are SI (metres, radians). Transforms are named ``A2B``: they map
coordinates in frame A to coordinates in frame B.
"""
