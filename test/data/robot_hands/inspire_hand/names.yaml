# Names (and joint types, parents, ranges, couplings) of the Inspire hand URDFs of dex-urdf
# (github.com/dexsuite/dex-urdf, commit 93505db, robots/hands/inspire_hand/
# inspire_hand_{right,left}.urdf), the same for both sides. The URDF files themselves are not
# included: their licence file grants no licence. No geometry is recorded here; the tests
# build a kinematic stand-in of this tree (made-up link offsets) to check the shipped
# configurations inspire_right and inspire_left against these names.
links: [base, hand_base_link, thumb_proximal_base, thumb_proximal, thumb_intermediate,
        thumb_distal, index_proximal, index_intermediate, middle_proximal,
        middle_intermediate, ring_proximal, ring_intermediate, pinky_proximal,
        pinky_intermediate, thumb_tip, index_tip, middle_tip, ring_tip, pinky_tip]
# name: [type, parent, child, lower, upper, mimic of, multiplier, offset]
joints:
  base_joint: [fixed, base, hand_base_link]
  thumb_proximal_yaw_joint: [revolute, hand_base_link, thumb_proximal_base, 0.0, 1.308]
  thumb_proximal_pitch_joint: [revolute, thumb_proximal_base, thumb_proximal, 0.0, 0.6]
  thumb_intermediate_joint: [revolute, thumb_proximal, thumb_intermediate, 0.0, 0.8,
                             thumb_proximal_pitch_joint, 1.334, 0.0]
  thumb_distal_joint: [revolute, thumb_intermediate, thumb_distal, 0.0, 0.4,
                       thumb_proximal_pitch_joint, 0.667, 0.0]
  index_proximal_joint: [revolute, hand_base_link, index_proximal, 0.0, 1.47]
  index_intermediate_joint: [revolute, index_proximal, index_intermediate, -0.04545, 1.56,
                             index_proximal_joint, 1.06399, -0.04545]
  middle_proximal_joint: [revolute, hand_base_link, middle_proximal, 0.0, 1.47]
  middle_intermediate_joint: [revolute, middle_proximal, middle_intermediate, -0.04545, 1.56,
                              middle_proximal_joint, 1.06399, -0.04545]
  ring_proximal_joint: [revolute, hand_base_link, ring_proximal, 0.0, 1.47]
  ring_intermediate_joint: [revolute, ring_proximal, ring_intermediate, -0.04545, 1.56,
                            ring_proximal_joint, 1.06399, -0.04545]
  pinky_proximal_joint: [revolute, hand_base_link, pinky_proximal, 0.0, 1.47]
  pinky_intermediate_joint: [revolute, pinky_proximal, pinky_intermediate, -0.04545, 1.56,
                             pinky_proximal_joint, 1.06399, -0.04545]
  thumb_tip_joint: [fixed, thumb_distal, thumb_tip]
  index_tip_joint: [fixed, index_intermediate, index_tip]
  middle_tip_joint: [fixed, middle_intermediate, middle_tip]
  ring_tip_joint: [fixed, ring_intermediate, ring_tip]
  pinky_tip_joint: [fixed, pinky_intermediate, pinky_tip]
