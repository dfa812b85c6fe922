# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Retargeting configuration allegro_right: Wonik Allegro Hand, right (4 fingers x 4 joints).
# The URDF is given at run time (parameter robot_urdf / --robot-urdf), e.g. the dex-urdf
# file allegro_hand/allegro_hand_right.urdf. See docs/retargeting.md for every key.
# The robot has four fingers: the human little finger is not retargeted (ignored).
name: allegro_right
description: Wonik Allegro Hand, right (4 fingers x 4 joints)
side: right
base_link: palm
# null = identified: robot at its zero pose vs the human S1 hand (similarity fit).
scale: null
fingers:
  thumb: {human: thumb, tip_link: link_15.0_tip}
  index: {human: index, tip_link: link_3.0_tip}
  middle: {human: middle, tip_link: link_7.0_tip}
  ring: {human: ring, tip_link: link_11.0_tip}
# Joint mapping: q_robot = offset + sum(gain * q_human) (rad), then clipped to limits.
# Unlisted independent joints stay at rest. Mimic joints are never listed.
# Offsets are the open posture (rest: the zero pose clipped to the limits; joint_12.0
# starts at 0.263), so that the flat human hand (every angle 0) gives the open hand.
joint_mapping:
  'joint_0.0': {offset: 0.0, gains: {index_mcp_abd: -1.0}}
  'joint_1.0': {offset: 0.0, gains: {index_mcp_flex: 1.0}}
  'joint_2.0': {offset: 0.0, gains: {index_pip_flex: 1.0}}
  'joint_3.0': {offset: 0.0, gains: {index_dip_flex: 1.0}}
  'joint_4.0': {offset: 0.0, gains: {middle_mcp_abd: -1.0}}
  'joint_5.0': {offset: 0.0, gains: {middle_mcp_flex: 1.0}}
  'joint_6.0': {offset: 0.0, gains: {middle_pip_flex: 1.0}}
  'joint_7.0': {offset: 0.0, gains: {middle_dip_flex: 1.0}}
  'joint_8.0': {offset: 0.0, gains: {ring_mcp_abd: -1.0}}
  'joint_9.0': {offset: 0.0, gains: {ring_mcp_flex: 1.0}}
  'joint_10.0': {offset: 0.0, gains: {ring_pip_flex: 1.0}}
  'joint_11.0': {offset: 0.0, gains: {ring_dip_flex: 1.0}}
  'joint_12.0': {offset: 0.263, gains: {thumb_cmc_flex: 1.0, thumb_cmc_abd: 0.5}}
  'joint_13.0': {offset: 0.0, gains: {thumb_mcp_abd: 1.0, thumb_cmc_abd: 0.5}}
  'joint_14.0': {offset: 0.0, gains: {thumb_mcp_flex: 1.0}}
  'joint_15.0': {offset: 0.0, gains: {thumb_ip_flex: 1.0}}
