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
Human hand kinematics from motion-capture markers.

The package maps marker positions to the hand base frame {BH} and thumb base frame {BT},
surface angles Q, centres of rotation (CoRs) x and skeletal joint angles q, and (in its ROS
layer) publishes them as ``sensor_msgs/JointState`` and TF.

Nothing at this level imports ``rclpy`` or any message package: the kinematics is plain
NumPy and can be used without ROS.
"""

__version__ = '0.1.0'
