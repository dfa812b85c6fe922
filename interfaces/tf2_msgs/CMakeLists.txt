# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Stand-in for tf2_msgs (TFMessage only), used ONLY where the distro's tf2_msgs is absent
# (plain-Python venv set-up by scripts/setup_venv.sh). The message definition is identical to
# upstream tf2_msgs/msg/TFMessage, so its type hash and wire format are identical too.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
