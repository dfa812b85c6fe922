# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Example label map: Vicon-style hand marker names (side letter, segment, number), as a lab
# might name its own hand template in Vicon Nexus: RPLM0/X/Y the palm cluster, RTHB0/X/Y
# the thumb-base cluster, RTHM/RTHI/RTHT the thumb MCP, IP and tip, and R<IDX|MID|RNG|LTL>1-4
# each finger's MCP, PIP, DIP and tip. Nexus writes them with the subject name as prefix
# ("Subject01:RIDX2"): set label_prefix to it, or leave it '' to strip any "<subject>:".
# Adapt the left-hand side of each entry to your template's names (L... for a left hand).
# Node: --ros-args --params-file <this file>; tool: --label-map <this file>.
/**:
  ros__parameters:
    label_prefix: ''
    label_map: ['RPLM0=BH0',
                'RPLMX=BHx',
                'RPLMY=BHy',
                'RTHB0=BT0',
                'RTHBX=BTx',
                'RTHBY=BTy',
                'RTHM=MCP1',
                'RTHI=IP1',
                'RTHT=Tip1',
                'RIDX1=MCP2',
                'RIDX2=PIP2',
                'RIDX3=DIP2',
                'RIDX4=Tip2',
                'RMID1=MCP3',
                'RMID2=PIP3',
                'RMID3=DIP3',
                'RMID4=Tip3',
                'RRNG1=MCP4',
                'RRNG2=PIP4',
                'RRNG3=DIP4',
                'RRNG4=Tip4',
                'RLTL1=MCP5',
                'RLTL2=PIP5',
                'RLTL3=DIP5',
                'RLTL4=Tip5']
