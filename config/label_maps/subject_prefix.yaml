# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Example label map: the canonical marker names with a subject prefix, as Vicon Nexus and
# Qualisys write them for a subject or body named RHand ("RHand:BH0", ..., "RHand:Tip5").
# Only the prefix is needed: labels of another subject ("LHand:BH0") are then ignored.
# Use it with the node (ros2 run hand_kinematics hand_kinematics_node --ros-args
# --params-file <this file>) or with the tool (hand_kinematics_tool process --label-map
# <this file>). How to write one: docs/conventions.md, "Labels".
/**:
  ros__parameters:
    label_prefix: 'RHand:'
    label_map: ['']
