# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Retargeting configuration svh_left: SCHUNK SVH, left (5 fingers, 9 actuated joints).
# The URDF is given at run time (parameter robot_urdf / --robot-urdf), e.g. the dex-urdf
# file schunk_svh_hand/schunk_svh_hand_left.urdf. See docs/retargeting.md for every key.
# Coupled joints: the URDF mimic joints (distal phalanges, index/ring spread, palm
# curvature j5) follow their masters; the gains divide the human flexion sum by the
# total mimic multiplier of the chain (e.g. Ring_Finger drives 1 + 1.359 + 1.421).
name: svh_left
description: SCHUNK SVH, left (5 fingers, 9 actuated joints)
side: left
base_link: base_link
# null = identified: robot at its zero pose vs the human S1 hand (similarity fit).
scale: null
fingers:
  thumb: {human: thumb, tip_link: thtip}
  index: {human: index, tip_link: fftip}
  middle: {human: middle, tip_link: mftip}
  ring: {human: ring, tip_link: rftip}
  little: {human: little, tip_link: lftip}
# Joint mapping: q_robot = offset + sum(gain * q_human) (rad), then clipped to limits.
# The left URDF mirrors two axes (Thumb_Flexion in [-0.97, 0], Finger_Spread in [-0.58, 0]),
# so their gains have the opposite sign of svh_right's; the human angles of a left hand
# have the right hand's signs (docs/conventions.md).
# Unlisted independent joints stay at rest. Mimic joints are never listed.
joint_mapping:
  'left_hand_Thumb_Opposition': {offset: 0.0, gains: {thumb_cmc_flex: 1.0, thumb_cmc_abd: 0.5}}
  'left_hand_Thumb_Flexion': {offset: 0.0, gains: {thumb_mcp_flex: -0.35, thumb_ip_flex: -0.35}}
  'left_hand_Index_Finger_Proximal': {offset: 0.0, gains: {index_mcp_flex: 1.0}}
  'left_hand_Index_Finger_Distal': {offset: 0.0, gains: {index_pip_flex: 0.5, index_dip_flex: 0.5}}
  'left_hand_Middle_Finger_Proximal': {offset: 0.0, gains: {middle_mcp_flex: 1.0}}
  'left_hand_Middle_Finger_Distal': {offset: 0.0, gains: {middle_pip_flex: 0.5, middle_dip_flex: 0.5}}
  'left_hand_Ring_Finger': {offset: 0.0, gains: {ring_mcp_flex: 0.26, ring_pip_flex: 0.26, ring_dip_flex: 0.26}}
  'left_hand_Pinky': {offset: 0.0, gains: {little_mcp_flex: 0.26, little_pip_flex: 0.26, little_dip_flex: 0.26}}
  'left_hand_Finger_Spread': {offset: 0.0, gains: {index_mcp_abd: 1.0, little_mcp_abd: -1.0}}
