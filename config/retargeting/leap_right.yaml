# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Retargeting configuration leap_right: LEAP Hand (CMU), right (4 fingers x 4 joints).
# The URDF is given at run time (parameter robot_urdf / --robot-urdf), e.g. the dex-urdf
# file leap_hand/leap_hand_right.urdf. See docs/retargeting.md for every key.
# The robot has four fingers: the human little finger is not retargeted (ignored).
name: leap_right
description: LEAP Hand (CMU), right (4 fingers x 4 joints)
side: right
base_link: base
# null = identified: robot at its zero pose vs the human S1 hand (similarity fit).
scale: null
fingers:
  thumb: {human: thumb, tip_link: thumb_tip_head}
  index: {human: index, tip_link: index_tip_head}
  middle: {human: middle, tip_link: middle_tip_head}
  ring: {human: ring, tip_link: ring_tip_head}
# Joint mapping: q_robot = offset + sum(gain * q_human) (rad), then clipped to limits.
# Unlisted independent joints stay at rest. Mimic joints are never listed.
# Offsets are the open posture (rest: the zero pose clipped to the limits), so that the
# flat human hand (every angle 0) gives the open robot hand.
joint_mapping:
  '0': {offset: 0.0, gains: {index_mcp_abd: 1.0}}
  '1': {offset: 0.0, gains: {index_mcp_flex: 1.0}}
  '2': {offset: 0.0, gains: {index_pip_flex: 1.0}}
  '3': {offset: 0.0, gains: {index_dip_flex: 1.0}}
  '4': {offset: 0.0, gains: {middle_mcp_abd: 1.0}}
  '5': {offset: 0.0, gains: {middle_mcp_flex: 1.0}}
  '6': {offset: 0.0, gains: {middle_pip_flex: 1.0}}
  '7': {offset: 0.0, gains: {middle_dip_flex: 1.0}}
  '8': {offset: 0.0, gains: {ring_mcp_abd: 1.0}}
  '9': {offset: 0.0, gains: {ring_mcp_flex: 1.0}}
  '10': {offset: 0.0, gains: {ring_pip_flex: 1.0}}
  '11': {offset: 0.0, gains: {ring_dip_flex: 1.0}}
  '12': {offset: 0.0, gains: {thumb_cmc_flex: 1.0, thumb_cmc_abd: 0.5}}
  '13': {offset: 0.0, gains: {thumb_mcp_abd: 1.0, thumb_cmc_abd: 0.5}}
  '14': {offset: 0.0, gains: {thumb_mcp_flex: 1.0}}
  '15': {offset: 0.0, gains: {thumb_ip_flex: 1.0}}
