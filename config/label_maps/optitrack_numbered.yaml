# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Example label map: a numbered marker set, as OptiTrack Motive names the markers of a
# marker-set asset "Hand" that were never renamed ("Hand_1" ... "Hand_25", in the order they
# were placed). The order below is the canonical LANDMARKS order (docs/conventions.md): place
# the markers in that order, or reorder the entries to match your placement.
# Node: --ros-args --params-file <this file>; tool: --label-map <this file>.
/**:
  ros__parameters:
    label_prefix: ''
    label_map: ['Hand_1=BH0',
                'Hand_2=BHx',
                'Hand_3=BHy',
                'Hand_4=BT0',
                'Hand_5=BTx',
                'Hand_6=BTy',
                'Hand_7=MCP1',
                'Hand_8=IP1',
                'Hand_9=Tip1',
                'Hand_10=MCP2',
                'Hand_11=PIP2',
                'Hand_12=DIP2',
                'Hand_13=Tip2',
                'Hand_14=MCP3',
                'Hand_15=PIP3',
                'Hand_16=DIP3',
                'Hand_17=Tip3',
                'Hand_18=MCP4',
                'Hand_19=PIP4',
                'Hand_20=DIP4',
                'Hand_21=Tip4',
                'Hand_22=MCP5',
                'Hand_23=PIP5',
                'Hand_24=DIP5',
                'Hand_25=Tip5']
