# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 interface of hand_kinematics: everything that imports rclpy or message types."""
