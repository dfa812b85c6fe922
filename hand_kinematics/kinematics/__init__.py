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
"""
Pure, batch-first kinematics on numpy arrays (no ROS, no I/O).

Arrays are batch-first: a point set has shape ``(N, ..., 3)``, a homogeneous transform
``(N, 4, 4)``. Units are SI (metres, radians). Transforms are named ``A2B``: they map
coordinates in frame A to coordinates in frame B.
"""
