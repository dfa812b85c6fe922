# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Retargeting configuration shadow_left: Shadow Dexterous Hand, left (5 fingers, 22 joints in
# the hand, 2 in the wrist). The URDF is given at run time (parameter robot_urdf /
# --robot-urdf), e.g. the dex-urdf file shadow_hand/shadow_hand_left.urdf. See
# docs/retargeting.md for every key.
# The wrist joints WRJ1 and WRJ2 lie above the palm (base_link): they are not in any finger
# chain and stay at rest (our hand model has no wrist). The real hand couples J1 and J2 of
# each finger (J1 <= J2); this URDF leaves them independent, and so does the mapping.
# The left URDF's joint names are the same for both sides; its mirrored axes make the same
# human angle move the mirrored way, so the gains are those of the other side.
name: shadow_left
description: Shadow Dexterous Hand, left (5 fingers x 4-5 joints)
side: left
base_link: palm
# null = identified: robot at its zero pose vs the human S1 hand (similarity fit).
scale: null
fingers:
  thumb: {human: thumb, tip_link: thtip}
  index: {human: index, tip_link: fftip}
  middle: {human: middle, tip_link: mftip}
  ring: {human: ring, tip_link: rftip}
  little: {human: little, tip_link: lftip}
# Joint mapping: q_robot = offset + sum(gain * q_human) (rad), then clipped to limits.
# Unlisted independent joints stay at rest. Mimic joints are never listed.
joint_mapping:
  'FFJ4': {offset: 0.0, gains: {index_mcp_abd: -1.0}}
  'FFJ3': {offset: 0.0, gains: {index_mcp_flex: 1.0}}
  'FFJ2': {offset: 0.0, gains: {index_pip_flex: 1.0}}
  'FFJ1': {offset: 0.0, gains: {index_dip_flex: 1.0}}
  'MFJ4': {offset: 0.0, gains: {middle_mcp_abd: -1.0}}
  'MFJ3': {offset: 0.0, gains: {middle_mcp_flex: 1.0}}
  'MFJ2': {offset: 0.0, gains: {middle_pip_flex: 1.0}}
  'MFJ1': {offset: 0.0, gains: {middle_dip_flex: 1.0}}
  'RFJ4': {offset: 0.0, gains: {ring_mcp_abd: 1.0}}
  'RFJ3': {offset: 0.0, gains: {ring_mcp_flex: 1.0}}
  'RFJ2': {offset: 0.0, gains: {ring_pip_flex: 1.0}}
  'RFJ1': {offset: 0.0, gains: {ring_dip_flex: 1.0}}
  'LFJ5': {offset: 0.0, gains: {little_cmc_flex: 1.0, ring_cmc_flex: 0.5}}
  'LFJ4': {offset: 0.0, gains: {little_mcp_abd: 1.0}}
  'LFJ3': {offset: 0.0, gains: {little_mcp_flex: 1.0}}
  'LFJ2': {offset: 0.0, gains: {little_pip_flex: 1.0}}
  'LFJ1': {offset: 0.0, gains: {little_dip_flex: 1.0}}
  'THJ5': {offset: 0.0, gains: {thumb_cmc_abd: 1.0}}
  'THJ4': {offset: 0.0, gains: {thumb_cmc_flex: 1.0}}
  'THJ3': {offset: 0.0, gains: {thumb_mcp_abd: 1.0}}
  'THJ2': {offset: 0.0, gains: {thumb_mcp_flex: 1.0}}
  'THJ1': {offset: 0.0, gains: {thumb_ip_flex: 1.0}}
