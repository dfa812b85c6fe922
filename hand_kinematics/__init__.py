# Copyright 2026 hand_kinematics contributors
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
