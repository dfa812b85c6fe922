# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
#
# Defaults of hand_kinematics_node (ROS 2 params file). Units: m, s, Hz. See docs/node.md.
# Run: hand_kinematics_node --ros-args --params-file config/hand_kinematics.yaml

hand_kinematics_node:
  ros__parameters:
    side: 'right'                # 'right' | 'left' (next identification)
    prefix: ''                   # '' = 'rh_' / 'lh_' by side (next identification)
    hand_length: 0.1838          # m, [0.05, 0.40] (next identification)
    offsets_file: ''             # '' = packaged config/marker_offsets.yaml
    input_type: 'marker_array'   # 'marker_array' | 'mocap4r2_markers' (read-only)
    label_source: 'ns'           # 'ns' | 'text': MarkerArray field holding the label
    label_prefix: ''             # stripped from labels, e.g. 'RHand:'
    # 'their_label=canonical' entries; '' entries are ignored (an empty list [] is not a
    # valid value in a ROS 2 params file).
    label_map: ['']
    # 'marker_index=label' entries for mocap4r2 markers without a name ('' ignored).
    marker_index_map: ['']
    unit_scale: 1.0              # (0, 1]: 1.0 metres, 0.001 millimetres
    calibration_file: ''         # '' = $ROS_HOME/hand_kinematics/calibration_<side>.yaml;
                                 # any other path must be in an existing folder
    # Node whose robot_description gets the URDF after each identification (relative: in
    # this node's namespace; '' = none).
    robot_state_publisher_node: 'robot_state_publisher'
    reference_window: 1.0        # s, [0.1, 10]: frames ~/identify uses
    stillness_threshold: 0.003   # m: largest marker spread accepted by ~/identify
    thumb_dof: 6                 # 4 | 5 | 6 (next identification)
    palm_arc: '2dof'             # '2dof' | 'static' (next identification)
    cor_order: 'proximal'        # 'proximal' | 'distal' (paper) (next identification)
    bh_fit: 'palm'               # 'palm' | 'cluster' (next identification)
    identification_method: 'motion'  # 'motion' | 'table': what ~/stop_recording identifies
    d_degree: 2                  # [0, 6]: degree of the d_k(q_k) fits ('table' only)
    refine_steps: 0              # [0, 10]: Gauss-Newton steps per frame (0 = closed form)
    plausibility_limit: 0.05     # m, [0, 1]: digits whose markers do not fit (0 = no gate)
    qos_depth: 100               # markers subscription depth (read-only); absorbs OS stalls
    qos_reliability: 'best_effort'  # 'best_effort' | 'reliable' (read-only)
    fast_reader: true            # raw CDR reader (read-only)
    publish_markers_estimated: true
    markers_estimated_rate: 30.0  # Hz, throttle of ~/markers_estimated
    diagnostics_period: 1.0      # s
    max_recording_seconds: 60.0  # s, cap of a dynamic recording (the calibration protocol)
    # Marker-to-CoR distances ||h|| (m, [0.001, 0.04]); 0.0 = from offsets_file.
    offsets.thumb_cmc: 0.0
    offsets.thumb_mcp: 0.0
    offsets.thumb_ip: 0.0
    offsets.index_mcp: 0.0
    offsets.index_pip: 0.0
    offsets.index_dip: 0.0
    offsets.middle_mcp: 0.0
    offsets.middle_pip: 0.0
    offsets.middle_dip: 0.0
    offsets.ring_mcp: 0.0
    offsets.ring_pip: 0.0
    offsets.ring_dip: 0.0
    offsets.little_mcp: 0.0
    offsets.little_pip: 0.0
    offsets.little_dip: 0.0
