# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Retargeting configuration inspire_left: Inspire dexterous hand (RH56 family), left (5 fingers,
# 6 actuated joints, 6 mimic joints). The URDF is given at run time (parameter robot_urdf /
# --robot-urdf), e.g. the dex-urdf file inspire_hand/inspire_hand_left.urdf. It is not shipped
# with this package: its licence file grants no licence (docs/retargeting.md, "Robot hands").
# The joint and link names below are those of that file (dex-urdf 93505db), checked by
# test_retargeting.py against test/data/robot_hands/inspire_hand/names.yaml.
# Coupled joints: each finger's intermediate joint follows its proximal one (x 1.064), the
# thumb's intermediate and distal joints follow its pitch (x 1.334, x 0.667); the gains
# divide the human flexion sum by the chain's total multiplier, as for the SVH.
name: inspire_left
description: Inspire dexterous hand, left (5 fingers, 6 actuated joints)
side: left
base_link: hand_base_link
# null = identified: robot at its zero pose vs the human S1 hand (similarity fit).
scale: null
fingers:
  thumb: {human: thumb, tip_link: thumb_tip}
  index: {human: index, tip_link: index_tip}
  middle: {human: middle, tip_link: middle_tip}
  ring: {human: ring, tip_link: ring_tip}
  little: {human: little, tip_link: pinky_tip}
# Joint mapping: q_robot = offset + sum(gain * q_human) (rad), then clipped to limits.
# Unlisted independent joints stay at rest. Mimic joints are never listed.
joint_mapping:
  'thumb_proximal_yaw_joint': {offset: 0.0, gains: {thumb_cmc_abd: 1.0, thumb_cmc_flex: 0.5}}
  'thumb_proximal_pitch_joint': {offset: 0.0, gains: {thumb_mcp_flex: 0.33, thumb_ip_flex: 0.33}}
  'index_proximal_joint': {offset: 0.0, gains: {index_mcp_flex: 0.48, index_pip_flex: 0.48, index_dip_flex: 0.48}}
  'middle_proximal_joint': {offset: 0.0, gains: {middle_mcp_flex: 0.48, middle_pip_flex: 0.48, middle_dip_flex: 0.48}}
  'ring_proximal_joint': {offset: 0.0, gains: {ring_mcp_flex: 0.48, ring_pip_flex: 0.48, ring_dip_flex: 0.48}}
  'pinky_proximal_joint': {offset: 0.0, gains: {little_mcp_flex: 0.48, little_pip_flex: 0.48, little_dip_flex: 0.48}}
