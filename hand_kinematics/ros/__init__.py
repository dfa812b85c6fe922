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
ROS 2 interface of hand_kinematics: everything that imports rclpy or message types.

The nodes are real-time processes: unless the environment says otherwise, numpy's BLAS uses
one thread in them (set here, before numpy is first imported through this package). Two BLAS
threads spinning on a two-core machine slowed an identification from motion in the node's
worker thread four-fold and stalled the marker stream (measured, docs/node.md).
"""

import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
