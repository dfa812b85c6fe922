# Copyright 2026 hand_kinematics contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
#
# SPDX-License-Identifier: Apache-2.0
"""
Independent simulated human hand: the ground truth for tests and benchmarks.

This module is deliberately built WITHOUT the project's D-H code (``hand_kinematics.kinematics``
and ``hand_kinematics.model.dh_tables`` are never imported): every joint is an anatomical
rotation about a named axis of its bone's local frame (``scipy.spatial.transform.Rotation``),
every bone has a known constant length, and every marker is placed on a bone head at a dorsal
offset ``||h||`` from its centre of rotation (CoR). See ``shared/design/model.md``
("Test data: honest ground truth").

Frames and conventions
----------------------
Hand frame H (a RIGHT hand is built first): origin at the base (CMC) of the 3rd metacarpal,
x distal along the 3rd metacarpal, y radial (toward the thumb), z dorsal. Metres throughout.

Every bone (segment) has a local frame: x along the bone (distal), z its VOLAR normal (for the
thumb: toward the thumb pad), y = z x x. A 2-DoF joint sets the child frame
``R_child = R_parent @ Rz(first) @ Ry(-flex)`` (``first`` = ab/ad, or the passive thumb IP
"pron" DoF), a 1-DoF joint ``R_child = R_parent @ Ry(-flex)`` (ideal axes; a subject may tilt
them, see "Oblique, non-ideal joint axes" below). Flexion is therefore positive
toward volar; positive ab/ad is a right-handed rotation about the volar normal, which moves a
right-hand finger toward the ulnar (little) side. At all-zero angles every digit is straight and
collinear with its metacarpal (posture S1).

Markers: the marker of a joint sits at ``CoR + ||h|| * (-z of the bone whose head it is)``
(MCP marker on the metacarpal head, PIP marker on the proximal phalanx head, ...). Tip markers
are at the tip (no offset). BH0/BHx/BHy are a rigid cluster on the dorsum over the 3rd
metacarpal; BT0/BTx/BTy a rigid cluster on the thumb metacarpal base, with
``BT0 = thumb_cmc + ||h_thumb_cmc|| * (dorsal normal of the thumb metacarpal)``. Both clusters
are slightly non-orthogonal on purpose.

LEFT hand: the right hand is built in H and then reflected ``y -> -y`` (a physical mirror
image) before it is placed in the world, so world points are
``hand2world @ diag(1, -1, 1, 1) @ p_H``. ``hand2world`` is always a proper rigid transform
(of the un-mirrored H). Joint angles are the same numbers for both sides. Only positions are
reported, so no mirrored (det = -1) rotation ever leaves this module.

Tasks (Ma'touq et al. 2018, Figure 5)
-------------------------------------
``S1`` static flat relaxed reference (all angles zero); ``S2`` static thumb-little opposition
(paper clip); ``D1`` MCP ab/ad spread/close; ``D2`` grasp/release an 80 mm cylinder; ``D3``
grasp/release a 40 mm cylinder. Angles are smooth (raised-cosine ramps, C1). Each dynamic task
starts and ends at zero angles and at the base world pose, so tasks concatenate continuously
(:func:`simulate_sequence`). ``S2`` alone holds its posture for the whole trial; inside a
sequence it ramps in from zero and back out to zero (0.5 s each, or a quarter of the phase).

Calibration protocol and range of motion (``shared/design/identification.md``)
------------------------------------------------------------------------------
``PROTOCOL_TASKS`` are motions that move few joints at a time, so that the subject's bone
lengths and skin offsets can be told apart; ``ROM`` moves all joints independently (a judging
trial). Each one starts and ends at zero angles and at the base pose, like D1-D3, and has the
same slow world motion. Amplitudes are the peak joint angles; "bump" is one raised-cosine cycle
0 -> peak -> 0 (C1).

- ``MCP`` (16 s): the fingers in turn (index, middle, ring, little; a quarter of the trial
  each) flex at the MCP 0 -> 70 deg -> 0, two bumps per finger, IPs straight and the other
  digits still; the ring and little CMC flex with their finger (3 and 5 deg peak). Excites
  each finger's MCP CoR, proximal-phalanx length and MCP/PIP offsets with the distal chain
  rigid.
- ``CURL`` (16 s): the fingers in turn curl the PIP (peak 90 deg) and DIP (peak 60 deg, lagging
  the PIP by 15 % of a cycle) with the MCP still, two cycles per finger; then the thumb IP flexes
  (peak 60 deg, two bumps; the thumb's slot is 0.6 of a finger's). Excites the PIP/DIP CoRs,
  the middle and distal phalanx lengths and the PIP/DIP offsets.
- ``SPREAD`` (8 s): first half, fingers straight: MCP ab/ad spread and close, two cycles of
  ``w = 0.65 sin + 0.35 sin^2`` (spread peak 1, close -0.3) x amplitudes index -18, middle -8,
  ring +15, little +20 deg (+ = ulnar); second half the same with the MCPs flexed to 30 deg
  (ramped in and out over 1 s), so ab/ad is excited at two flexions.
- ``THUMB`` (12 s): opposition, 7/12 of the trial: one bump each to the index, middle, ring and
  little fingertip (thumb CMC ab/ad -8 ... -19, flex 28 ... 55, MCP ab/ad -4 ... -14, flex
  12 ... 21, IP pronation 4 ... 12, IP flex 12 ... 25 deg; the target finger flexes to meet it,
  MCP/PIP/DIP 50/55/25 deg, little 40/35/15 deg; tips 11-12 mm apart at the peak), with the palm
  arc (ring and little CMC flex up to 5 and 8 deg, ab/ad up to -3 and -4 deg) for the ring and
  little targets; then circumduction, 5/12: the CMC traces a cone of +-25 deg (ab/ad
  ``25 sin phi``, flex ``25 (1 - cos phi)``, two loops, phi starting and stopping smoothly)
  while the MCP flexes (25 deg, three bumps) and ab/adducts (+-10 deg, two cycles), and the IP
  flexes (45 deg, four bumps) and pronates (+-5 deg, three cycles). Thumb ab/ad and MCP/IP
  motions do not move together, so the thumb's CMC, MCP and IP CoRs and its three bone lengths
  are excited separately (out of the plane, too).
- ``ROM`` (30 s): free range of motion. Each of the 26 joints moves as its own sum of two
  sinusoids ``q = env(t) (c + a (sin(2 pi f1 t + p1) + sin(2 pi f2 t + p2)) / 2)`` that spans
  the joint's range ``[c - a, c + a]`` (``ROM_RANGES``: flexions from 0 or -5 deg up to
  MCP 75, PIP 90, DIP 60 deg, ab/ad symmetric +-10 ... +-20 deg, thumb IP pronation +-5 deg,
  ring/little CMC a few deg); ``env`` is a 1 s raised-cosine ramp at both ends. The 52
  frequencies lie in 0.1-0.7 Hz (to within the detuning) on the grid ``k / 30 Hz``
  (k = 3 ... 21), each grid frequency shared by at most three joints and no two joints sharing
  both; each is detuned by a distinct amount below 0.0005 Hz, so all 52 differ. The phases are
  drawn from the trial seed: one uniform phase per grid frequency, and the joints sharing it
  are 120 deg apart (in a seeded order). Over the default 30 s this bounds the pairwise
  correlation of any two joint angles to about 0.35 (shorter trials correlate more: in 20 s the
  band holds too few independent signals). Excites every parameter at once: a judging trial.

Subjects (``SimulatedSubject``, :func:`random_subject`)
-------------------------------------------------------
A subject fixes hand length, every bone length, the 15 skin offsets ``||h||`` and optional
joint axis tilts; ``simulate(..., subject=...)`` uses them instead of ``hand_length``,
``offsets`` and ``bone_mismatch`` and reports them as the trial's truth. :func:`random_subject`
draws each bone as the Buchholz fraction x HL x (1 + N(0, bone_sd)), the normal deviate clipped
to +-3, and each ``||h||`` as the packaged default + N(0, offset_sd), clipped into
[4, 15] mm.

Oblique, non-ideal joint axes (``axis_tilts``)
----------------------------------------------
Every joint DoF turns about a unit axis fixed in the frame it acts in: the parent bone's frame,
or for the flexion of a 2-DoF joint the frame after its first (ab/ad or pronation) rotation.
The ideal axes are ``-y`` for every flexion (so ``Ry(-flex)``) and ``+z`` for every first DoF
(``Rz``). A subject's ``axis_tilts[joint] = (tilt_a, tilt_b)`` (rad) turns that joint's axis:

- a flexion joint (``*_flex``): ``u = Rz(tilt_b) Rx(tilt_a) (-y)`` -- ``tilt_a`` about the bone's
  long axis x (the axis leaves the palm plane), ``tilt_b`` about the volar normal z (the axis is
  no longer perpendicular to the bone: the digit converges or diverges as it flexes);
- a first DoF (``*_abd``, ``thumb_ip_pron``): ``u = Rx(tilt_a) Ry(tilt_b) (+z)`` -- ``tilt_a``
  about the bone's long axis (toward the flexion axis: the two axes of the joint are no longer
  perpendicular), ``tilt_b`` about y (the axis leans along the bone).

Each rotation is ``Rotation.from_rotvec(angle * u)``; the truth ``q`` is the angle about the
joint's own tilted axis, zero angles are still S1 (straight digits), and a joint with both
tilts zero uses the ideal code path unchanged (bit-identical). ``random_subject(...,
oblique=True)`` draws, each with a random sign (seeded): for every flexion axis ``|tilt_a|``
and ``|tilt_b|`` uniform in [2, 6] deg; for every first-DoF axis ``|tilt_b|`` in [2, 6] deg
and ``tilt_a`` solved so that the angle between the joint's two axes is exactly
``90 deg - delta``, ``|delta|`` uniform in [3, 8] deg; the ring and little CMC and MCP (flexion
and ab/ad axes) use [5, 10] deg instead of [2, 6] deg.

Randomness: one ``seed`` feeds a ``numpy.random.SeedSequence`` whose independent children
drive the base world pose, the bone-length mismatch, the world-motion phases, the marker
noise and the ROM phases (so changing ``noise`` never changes the pose). A subject is drawn
from its own seed (independent children for bones, offsets and axes). Every generator is
``numpy.random.default_rng``.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Dict, Optional, Sequence, Union

from hand_kinematics.model.anthropometry import (
    BONE_FRACTIONS, bone_lengths_from_hand_length, DEFAULT_HAND_LENGTH)
from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS
from hand_kinematics.model.offsets import default_offsets, validate_offsets
import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    'DEFAULT_DURATIONS', 'DEFAULT_HAND_LENGTH', 'DEFAULT_TRANSLATION', 'PROTOCOL_TASKS',
    'ROM_RANGES', 'S2_POSTURE', 'SimulatedSubject', 'SimulatedTrial', 'TASKS', 'random_subject',
    'simulate', 'simulate_sequence',
]

TASKS = ('S1', 'S2', 'D1', 'D2', 'D3', 'MCP', 'CURL', 'SPREAD', 'THUMB', 'ROM')
#: Calibration protocol: motions that separate the subject's parameters (module docstring).
PROTOCOL_TASKS = ('MCP', 'CURL', 'SPREAD', 'THUMB')
SIDES = ('right', 'left')
STATIC_TASKS = ('S1', 'S2')

#: Default trial duration per task (s).
DEFAULT_DURATIONS = {'S1': 2.0, 'S2': 2.0, 'D1': 6.0, 'D2': 8.0, 'D3': 8.0,
                     'MCP': 16.0, 'CURL': 16.0, 'SPREAD': 8.0, 'THUMB': 12.0, 'ROM': 30.0}

#: Translation of the default base world pose W_T_H (m).
DEFAULT_TRANSLATION = (0.3, -0.1, 1.0)

_DEG = np.pi / 180.0

# ---------------------------------------------------------------------------------------------
# Hand layout in H for the default hand length (scaled by hand_length / DEFAULT_HAND_LENGTH).
# Positions in m, angles in rad.
# ---------------------------------------------------------------------------------------------

#: Metacarpal base (CMC) position in H (m) at the default hand length.
_MC_BASE = {
    'index': np.array([0.000, 0.0105, 0.000]),
    'middle': np.array([0.000, 0.000, 0.000]),
    'ring': np.array([-0.004, -0.0110, 0.000]),
    'little': np.array([-0.008, -0.0210, 0.000]),
}
#: In-plane direction of each metacarpal at zero angles, + toward radial (rad).
_MC_YAW = {'index': 8.0 * _DEG, 'middle': 0.0, 'ring': -7.0 * _DEG, 'little': -14.0 * _DEG}
#: Volar tilt of each metacarpal at zero angles (resting transverse arch), + = head volar (rad).
_MC_PITCH = {'index': 0.0, 'middle': 0.0, 'ring': 2.0 * _DEG, 'little': 5.5 * _DEG}

#: Thumb CMC (trapeziometacarpal) CoR in H (m): radial, volar, proximal of the 2nd MC base.
_THUMB_CMC = np.array([-0.012, 0.026, -0.010])
#: Thumb metacarpal direction at zero angles: radial from x, then volar (rad).
_THUMB_YAW = 35.0 * _DEG
_THUMB_PITCH = 8.0 * _DEG
#: Rotation of the thumb frame about its long axis: its volar normal (pad) turns from the palm
#: normal toward ulnar by this angle (rad).
_THUMB_ROLL = 60.0 * _DEG

#: BH cluster in H (m): BH0 at 1/3 of the 3rd metacarpal, 12 mm dorsal; BHx 35 mm distal;
#: BHy 30 mm radial but 4 deg off orthogonal (tilted proximally) and 1 mm higher.
_BH_FRACTION = 1.0 / 3.0
_BH_HEIGHT = 0.012
_BHX = np.array([0.035, 0.0, 0.0])
_BHY = np.array([-0.030 * np.sin(4.0 * _DEG), 0.030 * np.cos(4.0 * _DEG), 0.001])
#: BT cluster in the thumb metacarpal frame (m, relative to BT0): BTx 25 mm distal; BTy 20 mm
#: along +y (toward the index side), 5 deg off orthogonal (tilted distally), 1 mm dorsal.
_BTX = np.array([0.025, 0.0, 0.0])
_BTY = np.array([0.020 * np.sin(5.0 * _DEG), 0.020 * np.cos(5.0 * _DEG), -0.001])

# ---------------------------------------------------------------------------------------------
# Task angle amplitudes (rad), by JOINTS name. Unlisted joints stay zero.
# ---------------------------------------------------------------------------------------------

#: S2: thumb-little opposition (paper clip). Thumb CMC/MCP angles tuned numerically so that
#: the thumb and little tips are ~12 mm apart at the default hand length.
S2_POSTURE = {
    'thumb_cmc_abd': -23.2 * _DEG, 'thumb_cmc_flex': 51.5 * _DEG,
    'thumb_mcp_abd': -18.1 * _DEG, 'thumb_mcp_flex': 24.0 * _DEG,
    'thumb_ip_pron': 12.0 * _DEG, 'thumb_ip_flex': 15.0 * _DEG,
    'ring_cmc_abd': -3.0 * _DEG, 'ring_cmc_flex': 10.0 * _DEG,
    'ring_mcp_flex': 20.0 * _DEG, 'ring_pip_flex': 25.0 * _DEG, 'ring_dip_flex': 10.0 * _DEG,
    'little_cmc_abd': -5.0 * _DEG, 'little_cmc_flex': 20.0 * _DEG,
    'little_mcp_abd': -5.0 * _DEG, 'little_mcp_flex': 45.0 * _DEG,
    'little_pip_flex': 35.0 * _DEG, 'little_dip_flex': 15.0 * _DEG,
}

#: D1: MCP ab/ad amplitudes of the spread/close oscillation (+ = ulnar), and thumb CMC.
_D1_SPREAD = {
    'index_mcp_abd': -14.0 * _DEG, 'middle_mcp_abd': -3.0 * _DEG,
    'ring_mcp_abd': 10.0 * _DEG, 'little_mcp_abd': 15.0 * _DEG,
    'thumb_cmc_abd': 8.0 * _DEG,
}
_D1_PERIOD = 2.0
#: D1: slight flexion held during the task (ramped in/out).
_D1_FLEX = {}
for _d in ('index', 'middle', 'ring', 'little'):
    _D1_FLEX.update({f'{_d}_mcp_flex': 10.0 * _DEG, f'{_d}_pip_flex': 8.0 * _DEG,
                     f'{_d}_dip_flex': 4.0 * _DEG})


def _grasp(mcp, pip, dip, arc_ring, arc_little, thumb):
    posture = {}
    converge = {'index': 2.0, 'middle': 0.0, 'ring': -2.0, 'little': -4.0}
    for d in ('index', 'middle', 'ring', 'little'):
        posture.update({f'{d}_mcp_abd': converge[d] * _DEG, f'{d}_mcp_flex': mcp * _DEG,
                        f'{d}_pip_flex': pip * _DEG, f'{d}_dip_flex': dip * _DEG})
    posture.update({'ring_cmc_flex': arc_ring * _DEG, 'little_cmc_flex': arc_little * _DEG})
    posture.update({f'thumb_{k}': v * _DEG for k, v in thumb.items()})
    return posture


#: D2 (80 mm cylinder) and D3 (40 mm cylinder) grasp postures; cycles of grasp/release.
_D2_GRASP = _grasp(35.0, 45.0, 25.0, 3.0, 6.0, {
    'cmc_abd': -8.0, 'cmc_flex': 25.0, 'mcp_flex': 15.0, 'ip_pron': 10.0, 'ip_flex': 15.0})
_D3_GRASP = _grasp(55.0, 75.0, 45.0, 5.0, 10.0, {
    'cmc_abd': -12.0, 'cmc_flex': 40.0, 'mcp_flex': 25.0, 'ip_pron': 15.0, 'ip_flex': 30.0})
_GRASP_PERIOD = 4.0

_FINGERS = ('index', 'middle', 'ring', 'little')

#: MCP task: peak MCP flexion, bumps per finger, CMC flexion that goes with it (rad).
_MCP_FLEX = 70.0 * _DEG
_MCP_CYCLES = 2
_MCP_ARC = {'ring': 3.0 * _DEG, 'little': 5.0 * _DEG}

#: CURL task: peak PIP and DIP flexion, DIP lag (fraction of a cycle), thumb IP flexion (rad),
#: cycles per digit and the relative slot length of each digit (fingers, then the thumb).
_CURL_PIP = 90.0 * _DEG
_CURL_DIP = 60.0 * _DEG
_CURL_LAG = 0.15
_CURL_THUMB_IP = 60.0 * _DEG
_CURL_CYCLES = 2
_CURL_SLOTS = (1.0, 1.0, 1.0, 1.0, 0.6)

#: SPREAD task: MCP ab/ad peak of the spread (+ = ulnar), cycles per half, MCP flexion of the
#: second half (rad).
_SPREAD_ABD = {'index_mcp_abd': -18.0 * _DEG, 'middle_mcp_abd': -8.0 * _DEG,
               'ring_mcp_abd': 15.0 * _DEG, 'little_mcp_abd': 20.0 * _DEG}
_SPREAD_CYCLES = 2
_SPREAD_FLEX = 30.0 * _DEG

#: THUMB task: opposition postures (rad): the thumb and the target finger meet, thumb tip to
#: fingertip 11-12 mm at the default hand (thumb angles fitted numerically, rounded to 1 deg),
#: with the palm arc for the ring and little targets.
_OPPOSITION = {
    target: {name: value * _DEG for name, value in posture.items()}
    for target, posture in {
        'index': {'thumb_cmc_abd': -8.0, 'thumb_cmc_flex': 28.0, 'thumb_mcp_abd': -4.0,
                  'thumb_mcp_flex': 18.0, 'thumb_ip_pron': 4.0, 'thumb_ip_flex': 25.0,
                  'index_mcp_flex': 50.0, 'index_pip_flex': 55.0, 'index_dip_flex': 25.0},
        'middle': {'thumb_cmc_abd': -13.0, 'thumb_cmc_flex': 43.0, 'thumb_mcp_abd': -6.0,
                   'thumb_mcp_flex': 12.0, 'thumb_ip_pron': 7.0, 'thumb_ip_flex': 12.0,
                   'middle_mcp_flex': 50.0, 'middle_pip_flex': 55.0, 'middle_dip_flex': 25.0,
                   'ring_cmc_flex': 2.0},
        'ring': {'thumb_cmc_abd': -19.0, 'thumb_cmc_flex': 42.0, 'thumb_mcp_abd': -14.0,
                 'thumb_mcp_flex': 21.0, 'thumb_ip_pron': 10.0, 'thumb_ip_flex': 17.0,
                 'ring_mcp_flex': 50.0, 'ring_pip_flex': 55.0, 'ring_dip_flex': 25.0,
                 'ring_cmc_abd': -2.0, 'ring_cmc_flex': 4.0, 'little_cmc_abd': -2.0,
                 'little_cmc_flex': 4.0},
        'little': {'thumb_cmc_abd': -18.0, 'thumb_cmc_flex': 55.0, 'thumb_mcp_abd': -9.0,
                   'thumb_mcp_flex': 21.0, 'thumb_ip_pron': 12.0, 'thumb_ip_flex': 12.0,
                   'little_mcp_flex': 40.0, 'little_pip_flex': 35.0, 'little_dip_flex': 15.0,
                   'ring_cmc_abd': -3.0, 'ring_cmc_flex': 5.0, 'little_cmc_abd': -4.0,
                   'little_cmc_flex': 8.0},
    }.items()}
#: THUMB task: share of the trial for opposition (the rest is circumduction); cone radius,
#: loops; MCP flex peak / bumps, MCP ab/ad amplitude / cycles, IP flex peak / bumps, IP
#: pronation amplitude / cycles (rad).
_THUMB_OPPOSITION_SHARE = 7.0 / 12.0
_CONE = 25.0 * _DEG
_CONE_LOOPS = 2
_CIRC_MCP_FLEX, _CIRC_MCP_FLEX_CYCLES = 25.0 * _DEG, 3
_CIRC_MCP_ABD, _CIRC_MCP_ABD_CYCLES = 10.0 * _DEG, 2
_CIRC_IP_FLEX, _CIRC_IP_FLEX_CYCLES = 45.0 * _DEG, 4
_CIRC_IP_PRON, _CIRC_IP_PRON_CYCLES = 5.0 * _DEG, 3


def _rom_ranges():
    deg = {'thumb_cmc_abd': (-20.0, 20.0), 'thumb_cmc_flex': (-5.0, 40.0),
           'thumb_mcp_abd': (-10.0, 10.0), 'thumb_mcp_flex': (-5.0, 45.0),
           'thumb_ip_pron': (-5.0, 5.0), 'thumb_ip_flex': (-5.0, 60.0),
           'ring_cmc_abd': (-2.0, 2.0), 'ring_cmc_flex': (0.0, 5.0),
           'little_cmc_abd': (-3.0, 3.0), 'little_cmc_flex': (0.0, 8.0)}
    abd = {'index': 15.0, 'middle': 15.0, 'ring': 12.0, 'little': 15.0}
    for d in _FINGERS:
        deg.update({f'{d}_mcp_abd': (-abd[d], abd[d]), f'{d}_mcp_flex': (-5.0, 75.0),
                    f'{d}_pip_flex': (0.0, 90.0), f'{d}_dip_flex': (0.0, 60.0)})
    return MappingProxyType({j: (deg[j][0] * _DEG, deg[j][1] * _DEG) for j in JOINTS})


#: ROM task: range ``(lo, hi)`` (rad) each joint sweeps, by ``JOINTS`` name.
ROM_RANGES = _rom_ranges()
#: ROM task: the frequency grid (Hz) and the two grid indices of each joint (``JOINTS`` order):
#: bins 0 ... 18 are (3 + k) / 30 Hz = 0.1 ... 0.7 Hz; joint j uses the grid pair j of
#: {k, k + 7 (mod 19)} (k = 0 ... 18), then {k, k + 9 (mod 19)} (k = 0 ... 6), so that every
#: frequency is shared by at most three joints and no two joints share both.
_ROM_GRID = 1.0 / 30.0
_ROM_FIRST_BIN = 3
_ROM_N_BINS = 19
_ROM_BINS = np.array([(k, (k + 7) % 19) for k in range(19)]
                     + [(k, (k + 9) % 19) for k in range(7)])
#: ROM task: each of the 52 frequencies detuned by a distinct amount below 0.0005 Hz.
_ROM_DETUNE = 0.0005 * (2.0 * np.mod(np.arange(52) * 0.5 * (np.sqrt(5.0) - 1.0), 1.0)
                        - 1.0).reshape(26, 2)
_ROM_FREQ = (_ROM_FIRST_BIN + _ROM_BINS) * _ROM_GRID + _ROM_DETUNE
_ROM_RAMP = 1.0

#: World motion of dynamic tasks: translation amplitude (m), rotation-vector amplitude per
#: axis (rad; the total angle stays within 20 deg), frequencies (Hz).
_MOTION_TRANSLATION = 0.05
_MOTION_ROTATION = 20.0 * _DEG / np.sqrt(3.0)
_MOTION_FREQ_T = np.array([0.11, 0.17, 0.13])
_MOTION_FREQ_R = np.array([0.09, 0.15, 0.12])

_MIRROR = np.diag([1.0, -1.0, 1.0])


@dataclass
class SimulatedTrial:
    """
    One simulated trial: noisy markers and the clean ground truth, all in the world frame.

    Attributes
    ----------
    task : str
        Task name (``'S1'`` ... ``'D3'``), or ``'+'``-joined names for a sequence.
    side : str
        ``'right'`` or ``'left'``.
    rate : float
        Sample rate (Hz).
    hand_length : float
        Hand length HL (m).
    time : numpy.ndarray, shape (N,)
        Sample times (s), starting at 0.
    markers : numpy.ndarray, shape (N, 25, 3)
        Marker positions (m), world frame, ``LANDMARKS`` order; noisy if ``noise > 0``.
    cors : numpy.ndarray, shape (N, 15, 3)
        True centres of rotation (m), world frame, ``CORS`` order (noise-free).
    tips : numpy.ndarray, shape (N, 5, 3)
        True fingertip end points (m), world frame, ``DIGITS`` order (noise-free).
    cmc : numpy.ndarray, shape (N, 2, 3)
        True ring and little CMC joint centres (m), world frame.
    q : numpy.ndarray, shape (N, 26)
        True joint angles (rad), ``JOINTS`` order; zero is posture S1.
    hand2world : numpy.ndarray, shape (N, 4, 4)
        W_T_H, a proper rigid transform (m). For the left hand it is the pose of the
        un-mirrored H: world = hand2world @ diag(1, -1, 1, 1) @ p_H.
    bone_lengths : dict
        ``{digit: {bone: m}}`` as simulated (after any mismatch, or the subject's), every bone
        of ``BONE_FRACTIONS`` (including the index and middle metacarpals).
    offsets : dict
        ``{cor_name: m}`` marker-to-CoR distances as simulated.
    phases : list of tuple
        ``(task, t_start, t_end)`` (s) of each phase; one entry for :func:`simulate`.
    axis_tilts : dict
        ``{joint: (tilt_a, tilt_b)}`` (rad) joint axis tilts as simulated (the subject's; see
        the module docstring); empty = ideal axes.

    """

    task: str
    side: str
    rate: float
    hand_length: float
    time: np.ndarray
    markers: np.ndarray
    cors: np.ndarray
    tips: np.ndarray
    cmc: np.ndarray
    q: np.ndarray
    hand2world: np.ndarray
    bone_lengths: dict
    offsets: dict
    phases: list = field(default_factory=list)
    axis_tilts: dict = field(default_factory=dict)

    def chain_points(self, digit):
        """
        Return the true chain points of one digit, proximal to distal.

        Parameters
        ----------
        digit : str
            One of ``DIGITS``.

        Returns
        -------
        points : numpy.ndarray, shape (N, n_bones + 1, 3)
            World positions (m): thumb CMC, MCP, IP, tip; index/middle MCP, PIP, DIP, tip;
            ring/little CMC, MCP, PIP, DIP, tip.

        """
        if digit not in DIGITS:
            raise ValueError(f'digit must be one of {DIGITS}, got {digit!r}')
        chain = DIGIT_CHAINS[digit]
        pts = []
        if digit in ('ring', 'little'):
            pts.append(self.cmc[:, ('ring', 'little').index(digit)])
        for name in chain.cor_names:
            if name is not None:
                pts.append(self.cors[:, CORS.index(name)])
        pts.append(self.tips[:, DIGITS.index(digit)])
        return np.stack(pts, axis=1)

    def bone_vectors(self):
        """
        Return the true bone vectors of every digit.

        Returns
        -------
        vectors : dict
            ``{digit: array (N, n_bones, 3)}`` world vectors (m) from each bone's proximal to
            its distal point, bones in ``DIGIT_CHAINS[digit].bones`` order (thumb: mc, pp, dp;
            index/middle: pp, mp, dp; ring/little: mc, pp, mp, dp).

        """
        return {d: np.diff(self.chain_points(d), axis=1) for d in DIGITS}


# ---------------------------------------------------------------------------------------------
# Time profiles
# ---------------------------------------------------------------------------------------------

def _ramp(x):
    """Raised-cosine step: 0 for x <= 0, 1 for x >= 1, C1 in between."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


def _envelope(t, duration, ramp):
    """Return 0 -> 1 (raised cosine over ``ramp`` s) ... 1 -> 0 at ``duration``; shape of t."""
    ramp = min(ramp, 0.5 * duration)
    return _ramp(t / ramp) * _ramp((duration - t) / ramp)


def _n_cycles(duration, period):
    return max(1, int(round(duration / period)))


def _grasp_profile(t, duration):
    """Grasp/release cycles: close (35 %), hold (15 %), open (35 %), rest (15 %); 0 at ends."""
    n = _n_cycles(duration, _GRASP_PERIOD)
    tau = np.mod(t * n / duration, 1.0)
    tau = np.where(t >= duration, 0.0, tau)
    return _ramp(tau / 0.35) - _ramp((tau - 0.5) / 0.35)


def _bump(s):
    """One raised-cosine cycle: 0 -> 1 (at s = 0.5) -> 0 over s in [0, 1], 0 outside; C1."""
    return np.where((s > 0.0) & (s < 1.0), 0.5 * (1.0 - np.cos(2.0 * np.pi * s)), 0.0)


def _slots(t, duration, weights):
    """Split [0, duration] into slots proportional to ``weights``: (local time, length) each."""
    edges = np.concatenate([[0.0], np.cumsum(weights)]) * (duration / float(np.sum(weights)))
    return [(t - a, b - a) for a, b in zip(edges[:-1], edges[1:])]


def _bumps(t, length, n):
    """``n`` bumps over [0, length] (local time t, s), 0 outside."""
    inside = (t > 0.0) & (t < length)
    return np.where(inside, _bump(np.mod(t * (n / length), 1.0)), 0.0)


def _add(angles, name, values):
    angles[name] = angles.get(name, 0.0) + values


def _mcp_angles(t, duration):
    angles = {}
    for digit, (tl, length) in zip(_FINGERS, _slots(t, duration, (1.0,) * 4)):
        s = _bumps(tl, length, _MCP_CYCLES)
        angles[f'{digit}_mcp_flex'] = _MCP_FLEX * s
        if digit in _MCP_ARC:
            angles[f'{digit}_cmc_flex'] = _MCP_ARC[digit] * s
    return angles


def _curl_angles(t, duration):
    angles = {}
    for digit, (tl, length) in zip(_FINGERS + ('thumb',), _slots(t, duration, _CURL_SLOTS)):
        if digit == 'thumb':
            angles['thumb_ip_flex'] = _CURL_THUMB_IP * _bumps(tl, length, _CURL_CYCLES)
            continue
        inside = (tl > 0.0) & (tl < length)
        cycle = np.mod(tl * (_CURL_CYCLES / length), 1.0)
        lead = np.where(inside, _bump(cycle / (1.0 - _CURL_LAG)), 0.0)
        lagged = np.where(inside, _bump((cycle - _CURL_LAG) / (1.0 - _CURL_LAG)), 0.0)
        angles[f'{digit}_pip_flex'] = _CURL_PIP * lead
        angles[f'{digit}_dip_flex'] = _CURL_DIP * lagged
    return angles


def _spread_angles(t, duration):
    angles = {}
    for half, (tl, length) in enumerate(_slots(t, duration, (1.0, 1.0))):
        sin = np.sin(2.0 * np.pi * _SPREAD_CYCLES * tl / length)
        w = (0.65 * sin + 0.35 * sin ** 2) * _envelope(tl, length, min(0.5, 0.25 * length))
        for name, amplitude in _SPREAD_ABD.items():
            _add(angles, name, amplitude * w)
        if half == 1:
            hold = _SPREAD_FLEX * _envelope(tl, length, min(1.0, 0.25 * length))
            for digit in _FINGERS:
                angles[f'{digit}_mcp_flex'] = hold
    return angles


def _thumb_angles(t, duration):
    angles = {}
    share = _THUMB_OPPOSITION_SHARE
    (t_opp, len_opp), (t_circ, len_circ) = _slots(t, duration, (share, 1.0 - share))
    for target, (tl, length) in zip(_FINGERS, _slots(t_opp, len_opp, (1.0,) * 4)):
        s = _bumps(tl, length, 1)
        for name, value in _OPPOSITION[target].items():
            _add(angles, name, value * s)
    tau = np.clip(t_circ / len_circ, 0.0, 1.0)
    phi = 2.0 * np.pi * _CONE_LOOPS * (tau - np.sin(2.0 * np.pi * tau) / (2.0 * np.pi))
    env = _envelope(t_circ, len_circ, min(0.5, 0.25 * len_circ))
    _add(angles, 'thumb_cmc_abd', _CONE * np.sin(phi))
    _add(angles, 'thumb_cmc_flex', _CONE * (1.0 - np.cos(phi)))
    _add(angles, 'thumb_mcp_flex', _CIRC_MCP_FLEX * _bumps(t_circ, len_circ,
                                                           _CIRC_MCP_FLEX_CYCLES))
    _add(angles, 'thumb_mcp_abd', _CIRC_MCP_ABD * env * np.sin(
        2.0 * np.pi * _CIRC_MCP_ABD_CYCLES * tau))
    _add(angles, 'thumb_ip_flex', _CIRC_IP_FLEX * _bumps(t_circ, len_circ,
                                                         _CIRC_IP_FLEX_CYCLES))
    _add(angles, 'thumb_ip_pron', _CIRC_IP_PRON * env * np.sin(
        2.0 * np.pi * _CIRC_IP_PRON_CYCLES * tau))
    return angles


def _rom_phases(rng):
    """Phases (26, 2) rad of the ROM sinusoids: per grid frequency, uniform + 120 deg steps."""
    base = 2.0 * np.pi * rng.random(_ROM_N_BINS)
    order = [rng.permutation(3) for _ in range(_ROM_N_BINS)]
    used = np.zeros(_ROM_N_BINS, dtype=int)
    phases = np.empty((len(JOINTS), 2))
    for j in range(len(JOINTS)):
        for m in range(2):
            k = _ROM_BINS[j, m]
            phases[j, m] = base[k] + 2.0 * np.pi / 3.0 * order[k][used[k]]
            used[k] += 1
    return phases


def _rom_angles(t, duration, rng):
    phases = _rom_phases(rng)
    env = _envelope(t, duration, min(_ROM_RAMP, 0.1 * duration))
    angles = {}
    for j, name in enumerate(JOINTS):
        lo, hi = ROM_RANGES[name]
        raw = 0.5 * np.sum(np.sin(2.0 * np.pi * _ROM_FREQ[j] * t[:, None] + phases[j]), axis=1)
        angles[name] = env * (0.5 * (hi + lo) + 0.5 * (hi - lo) * raw)
    return angles


def _task_angles(task, t, duration, in_sequence, rng=None):
    """
    Return ``{joint: (n,) rad}`` of one task phase at phase-relative times t (s).

    ``rng`` (a ``numpy.random.Generator``) draws the ROM phases; other tasks ignore it.
    """
    angles = {}
    if task == 'S2':
        if in_sequence:
            s = _envelope(t, duration, min(0.5, 0.25 * duration))
        else:
            s = np.ones_like(t)
        angles = {k: v * s for k, v in S2_POSTURE.items()}
    elif task == 'D1':
        n = _n_cycles(duration, _D1_PERIOD)
        osc = np.sin(2.0 * np.pi * n * t / duration) * _envelope(t, duration, 0.5)
        hold = _envelope(t, duration, min(1.0, 0.25 * duration))
        angles = {k: v * osc for k, v in _D1_SPREAD.items()}
        angles.update({k: v * hold for k, v in _D1_FLEX.items()})
    elif task in ('D2', 'D3'):
        posture = _D2_GRASP if task == 'D2' else _D3_GRASP
        s = _grasp_profile(t, duration)
        angles = {k: v * s for k, v in posture.items()}
    elif task == 'MCP':
        angles = _mcp_angles(t, duration)
    elif task == 'CURL':
        angles = _curl_angles(t, duration)
    elif task == 'SPREAD':
        angles = _spread_angles(t, duration)
    elif task == 'THUMB':
        angles = _thumb_angles(t, duration)
    elif task == 'ROM':
        angles = _rom_angles(t, duration, rng)
    return angles


def _world_motion(t, duration, phases):
    """Return (rotvec (n, 3) rad, translation (n, 3) m) of the smooth slow world motion."""
    env = _envelope(t, duration, min(1.0, 0.25 * duration))[:, None]
    phase_t, phase_r = phases
    trans = _MOTION_TRANSLATION * np.sin(2.0 * np.pi * _MOTION_FREQ_T * t[:, None] + phase_t)
    rot = _MOTION_ROTATION * np.sin(2.0 * np.pi * _MOTION_FREQ_R * t[:, None] + phase_r)
    return rot * env, trans * env


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------

def _frame(yaw, pitch, roll=0.0):
    """
    Bone frame (3, 3) in H: x along Rz(yaw) Ry(pitch) x_H, z volar (-z_H) turned by roll.

    ``yaw`` > 0 turns x radially (+y_H), ``pitch`` > 0 tilts it volar, ``roll`` > 0 turns the
    volar normal toward ulnar about the bone's own x axis.
    """
    flat = np.diag([1.0, -1.0, -1.0])  # x = x_H, y = -y_H (ulnar), z = -z_H (volar)
    return (Rotation.from_euler('ZY', [yaw, pitch]).as_matrix() @ flat
            @ Rotation.from_euler('X', -roll).as_matrix())


def _joint(first, flex):
    """Joint rotations (n, 3, 3): Rz(first) @ Ry(-flex), or Ry(-flex) if first is None."""
    if first is None:
        return Rotation.from_euler('Y', -np.asarray(flex)[:, None]).as_matrix()
    return Rotation.from_euler('ZY', np.column_stack([first, -flex])).as_matrix()


_E = np.eye(3)
#: Ideal axes: first DoF (ab/ad, thumb IP pronation) +z, flexion -y (so Ry(-flex)).
_IDEAL_FIRST_AXIS = _E[2]
_IDEAL_FLEX_AXIS = -_E[1]


def _flex_axis(tilt_a, tilt_b):
    """Return the unit flexion axis (3,): Rz(tilt_b) Rx(tilt_a) (-y) (tilts in rad)."""
    return (Rotation.from_rotvec(tilt_b * _E[2])
            * Rotation.from_rotvec(tilt_a * _E[0])).apply(_IDEAL_FLEX_AXIS)


def _first_axis(tilt_a, tilt_b):
    """Return the unit first-DoF (ab/ad, pronation) axis (3,): Rx(tilt_a) Ry(tilt_b) (+z)."""
    return (Rotation.from_rotvec(tilt_a * _E[0])
            * Rotation.from_rotvec(tilt_b * _E[1])).apply(_IDEAL_FIRST_AXIS)


def _joint_axis(joint, tilts):
    """Return the unit axis (3,) of one JOINTS name for its ``(tilt_a, tilt_b)`` (rad)."""
    return _flex_axis(*tilts) if joint.endswith('_flex') else _first_axis(*tilts)


def _joint_tilted(first, flex, axes):
    """Return joint rotations (n, 3, 3) about unit axes: R(first u_first) @ R(flex u_flex)."""
    u_first, u_flex = axes
    rot = Rotation.from_rotvec(np.asarray(flex)[:, None] * u_flex).as_matrix()
    if first is None:
        return rot
    return Rotation.from_rotvec(np.asarray(first)[:, None] * u_first).as_matrix() @ rot


def _chain(r_parent, p0, joints, lengths):
    """
    Forward-compose one digit chain.

    Parameters
    ----------
    r_parent : numpy.ndarray, shape (3, 3)
        Frame of the (fixed) parent bone, in H.
    p0 : numpy.ndarray, shape (3,)
        First joint centre (m), in H.
    joints : list of tuple
        ``(first or None, flex)`` per joint, each an (n,) array (rad), optionally followed by
        ``axes``: None (ideal axes) or ``(u_first, u_flex)`` unit vectors (3,).
    lengths : list of float
        Length (m) of the bone distal to each joint.

    Returns
    -------
    points : list of numpy.ndarray, each (n, 3)
        P0 ... Pn (m), in H.
    frames : list of numpy.ndarray, each (n, 3, 3)
        R0 (the parent, broadcast) ... Rn: frame of the bone ending at each point.

    """
    n = len(joints[0][1])
    frame = np.broadcast_to(r_parent, (n, 3, 3))
    point = np.broadcast_to(p0, (n, 3))
    points, frames = [point], [frame]
    for joint, length in zip(joints, lengths):
        first, flex = joint[:2]
        axes = joint[2] if len(joint) > 2 else None
        if axes is None:
            frame = frame @ _joint(first, flex)
        else:
            frame = frame @ _joint_tilted(first, flex, axes)
        point = point + length * frame[:, :, 0]
        points.append(point)
        frames.append(frame)
    return points, frames


def _hand_in_h(q, lengths, offsets, scale, axes=None):
    """
    Simulate the right hand in H.

    Parameters
    ----------
    q : dict
        ``{joint: (n,) rad}`` for every name of ``JOINTS``.
    lengths : dict
        ``{digit: {bone: m}}``.
    offsets : dict
        ``{cor: m}``.
    scale : float
        hand_length / DEFAULT_HAND_LENGTH (scales the layout positions).
    axes : dict or None
        ``{joint: unit axis (3,)}`` of the tilted joints (others are ideal).

    Returns
    -------
    markers : numpy.ndarray, shape (n, 25, 3)
    cors : numpy.ndarray, shape (n, 15, 3)
    tips : numpy.ndarray, shape (n, 5, 3)
    cmc : numpy.ndarray, shape (n, 2, 3)
        All positions in H (m), right hand, noise-free.

    """
    marks, cor_pts, tip_pts, cmc_pts = {}, {}, {}, {}
    n = len(q[JOINTS[0]])

    axes = {} if axes is None else axes

    def dorsal(point, frame, h):
        return point - h * frame[:, :, 2]

    def dof(first, flex):
        """(first angles or None, flex angles, axes or None) of one joint by JOINTS names."""
        values = (None if first is None else q[first], q[flex])
        if first not in axes and flex not in axes:
            return values
        return values + ((axes.get(first, _IDEAL_FIRST_AXIS), axes.get(flex, _IDEAL_FLEX_AXIS)),)

    # Thumb: parent = the zero-angle thumb metacarpal frame, chain starts at its CMC CoR.
    r0 = _frame(_THUMB_YAW, _THUMB_PITCH, _THUMB_ROLL)
    lt = lengths['thumb']
    pts, frs = _chain(r0, scale * _THUMB_CMC, [
        dof('thumb_cmc_abd', 'thumb_cmc_flex'),
        dof('thumb_mcp_abd', 'thumb_mcp_flex'),
        dof('thumb_ip_pron', 'thumb_ip_flex')], [lt['mc'], lt['pp'], lt['dp']])
    cor_pts.update(thumb_cmc=pts[0], thumb_mcp=pts[1], thumb_ip=pts[2])
    tip_pts['thumb'] = pts[3]
    r_mc = frs[1]
    bt0 = dorsal(pts[0], r_mc, offsets['thumb_cmc'])
    marks['BT0'] = bt0
    marks['BTx'] = bt0 + r_mc @ _BTX
    marks['BTy'] = bt0 + r_mc @ _BTY
    marks['MCP1'] = dorsal(pts[1], frs[1], offsets['thumb_mcp'])
    marks['IP1'] = dorsal(pts[2], frs[2], offsets['thumb_ip'])
    marks['Tip1'] = pts[3]

    for k, digit in enumerate(('index', 'middle', 'ring', 'little'), start=2):
        ld = lengths[digit]
        r_mc0 = _frame(_MC_YAW[digit], _MC_PITCH[digit])
        base = scale * _MC_BASE[digit]
        if digit in ('index', 'middle'):
            # Rigid CMC: the chain starts at the MCP, on the fixed metacarpal.
            p_mcp = base + ld['mc'] * r_mc0[:, 0]
            pts, frs = _chain(r_mc0, p_mcp, [
                dof(f'{digit}_mcp_abd', f'{digit}_mcp_flex'),
                dof(None, f'{digit}_pip_flex'),
                dof(None, f'{digit}_dip_flex')], [ld['pp'], ld['mp'], ld['dp']])
        else:
            # Mobile CMC (palm arc): the chain starts at the metacarpal base.
            pts, frs = _chain(np.asarray(r_mc0), base, [
                dof(f'{digit}_cmc_abd', f'{digit}_cmc_flex'),
                dof(f'{digit}_mcp_abd', f'{digit}_mcp_flex'),
                dof(None, f'{digit}_pip_flex'),
                dof(None, f'{digit}_dip_flex')], [ld['mc'], ld['pp'], ld['mp'], ld['dp']])
            cmc_pts[digit] = pts[0]
            pts, frs = pts[1:], frs[1:]
        for j, joint in enumerate(('mcp', 'pip', 'dip')):
            cor_pts[f'{digit}_{joint}'] = pts[j]
            marks[f'{joint.upper()}{k}'] = dorsal(pts[j], frs[j], offsets[f'{digit}_{joint}'])
        tip_pts[digit] = pts[3]
        marks[f'Tip{k}'] = pts[3]

    bh0 = np.array([_BH_FRACTION * lengths['middle']['mc'], 0.0, _BH_HEIGHT])
    for name, p in (('BH0', bh0), ('BHx', bh0 + _BHX), ('BHy', bh0 + _BHY)):
        marks[name] = np.broadcast_to(p, (n, 3))

    markers = np.stack([marks[m] for m in LANDMARKS], axis=1)
    cors = np.stack([cor_pts[c] for c in CORS], axis=1)
    tips = np.stack([tip_pts[d] for d in DIGITS], axis=1)
    cmc = np.stack([cmc_pts['ring'], cmc_pts['little']], axis=1)
    return markers, cors, tips, cmc


# ---------------------------------------------------------------------------------------------
# Subjects
# ---------------------------------------------------------------------------------------------

#: Largest accepted axis tilt (rad).
_MAX_TILT = 30.0 * _DEG
#: A subject's bone may differ from the anthropometric length by this factor at most.
_BONE_FACTOR_RANGE = (0.5, 1.5)
#: random_subject: skin offsets are clipped into this range (m).
_OFFSET_CLIP = (0.004, 0.015)
#: random_subject(oblique=True): tilt magnitude ranges (rad), see the module docstring.
_TILT_RANGE = (2.0 * _DEG, 6.0 * _DEG)
_TILT_RANGE_LARGE = (5.0 * _DEG, 10.0 * _DEG)
_LARGE_TILT_JOINTS = ('ring_cmc', 'ring_mcp', 'little_cmc', 'little_mcp')
_SKEW_RANGE = (3.0 * _DEG, 8.0 * _DEG)


def _subject_hand_length(value):
    try:
        hl = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'hand_length must be a number (m), got {value!r}') from None
    if not np.isfinite(hl):
        raise ValueError(f'hand_length must be finite (m), got {value!r}')
    bone_lengths_from_hand_length(hl)  # raises ValueError naming hand_length
    return hl


def _subject_bones(bones, hand_length):
    if not isinstance(bones, Mapping):
        raise ValueError('bone_lengths must be a mapping {digit: {bone: m}}, '
                         f'got {type(bones).__name__}')
    if set(bones) != set(BONE_FRACTIONS):
        raise ValueError(f'bone_lengths must have exactly the digits {tuple(BONE_FRACTIONS)}, '
                         f'got {sorted(bones)}')
    nominal = bone_lengths_from_hand_length(hand_length)
    out = {}
    for digit, names in BONE_FRACTIONS.items():
        given = bones[digit]
        if not isinstance(given, Mapping) or set(given) != set(names):
            raise ValueError(f'bone_lengths[{digit!r}] must map exactly the bones {tuple(names)} '
                             f'to metres, got {given!r}')
        out[digit] = {}
        for bone in names:
            try:
                length = float(given[bone])
            except (TypeError, ValueError):
                raise ValueError(f'bone_lengths[{digit!r}][{bone!r}] must be a number (m), '
                                 f'got {given[bone]!r}') from None
            lo, hi = (f * nominal[digit][bone] for f in _BONE_FACTOR_RANGE)
            if not np.isfinite(length) or not lo <= length <= hi:
                raise ValueError(f'bone_lengths[{digit!r}][{bone!r}] = {given[bone]!r} m is '
                                 f'outside [{lo:.4f}, {hi:.4f}] m (0.5-1.5 x the anthropometric '
                                 f'length for hand_length {hand_length} m)')
            out[digit][bone] = length
    return MappingProxyType({d: MappingProxyType(b) for d, b in out.items()})


def _subject_offsets(offsets):
    if not isinstance(offsets, Mapping):
        raise ValueError('offsets must be a mapping {cor_name: m}, '
                         f'got {type(offsets).__name__}')
    return MappingProxyType(validate_offsets(dict(offsets), source='offsets'))


def _subject_tilts(tilts):
    if not isinstance(tilts, Mapping):
        raise ValueError('axis_tilts must be a mapping {joint: (tilt_a, tilt_b)} (rad), '
                         f'got {type(tilts).__name__}')
    unknown = sorted(set(tilts) - set(JOINTS))
    if unknown:
        raise ValueError(f'axis_tilts: unknown joint name(s) {unknown}; expected names of '
                         f'{list(JOINTS)}')
    out = {}
    for name in JOINTS:
        if name not in tilts:
            continue
        try:
            pair = tuple(float(v) for v in tilts[name])
        except (TypeError, ValueError):
            pair = ()
        if len(pair) != 2 or not all(np.isfinite(pair)):
            raise ValueError(f'axis_tilts[{name!r}] must be a pair (tilt_a, tilt_b) of finite '
                             f'angles (rad), got {tilts[name]!r}')
        if max(abs(v) for v in pair) > _MAX_TILT:
            raise ValueError(f'axis_tilts[{name!r}] = {tilts[name]!r} rad: each tilt must be '
                             f'within +-{np.degrees(_MAX_TILT):.0f} deg (radians, not degrees?)')
        out[name] = pair
    return MappingProxyType(out)


@dataclass(frozen=True)
class SimulatedSubject:
    """
    One simulated person: the ground-truth parameters of a hand.

    Attributes
    ----------
    hand_length : float
        Hand length HL (m); the hand layout (metacarpal bases, thumb CMC) scales with
        HL / ``DEFAULT_HAND_LENGTH``.
    bone_lengths : mapping
        ``{digit: {bone: m}}`` for every digit and bone of ``BONE_FRACTIONS`` (including the
        index and middle metacarpals, which place the MCP), each within 0.5-1.5 x the
        anthropometric length of ``hand_length``.
    offsets : mapping
        ``{cor_name: m}`` marker-to-CoR distances ``||h||``, all 15 names of ``CORS``.
    axis_tilts : mapping
        ``{joint: (tilt_a, tilt_b)}`` (rad, each within +-30 deg) for any names of ``JOINTS``;
        missing joints (or an empty mapping) have ideal axes. See the module docstring for
        what each tilt turns.

    Raises
    ------
    ValueError
        From ``__post_init__``, naming the bad field. The stored mappings are read-only copies.

    """

    hand_length: float
    bone_lengths: Mapping
    offsets: Mapping
    axis_tilts: Mapping = field(default_factory=dict)

    def __post_init__(self):
        """Validate every field and freeze the mappings (ValueError naming the field)."""
        hl = _subject_hand_length(self.hand_length)
        object.__setattr__(self, 'hand_length', hl)
        object.__setattr__(self, 'bone_lengths', _subject_bones(self.bone_lengths, hl))
        object.__setattr__(self, 'offsets', _subject_offsets(self.offsets))
        object.__setattr__(self, 'axis_tilts', _subject_tilts(self.axis_tilts))

    def _key(self):
        return (self.hand_length,
                tuple((d, tuple(b.items())) for d, b in self.bone_lengths.items()),
                tuple(self.offsets.items()), tuple(self.axis_tilts.items()))

    def __hash__(self):
        """Hash of the field values."""
        return hash(self._key())

    def joint_axis(self, joint: str) -> np.ndarray:
        """
        Return the unit rotation axis of one joint DoF.

        Parameters
        ----------
        joint : str
            A name of ``JOINTS``.

        Returns
        -------
        axis : numpy.ndarray, shape (3,)
            Unit axis in the frame the DoF acts in (the parent bone's frame; for the flexion of
            a 2-DoF joint, the frame after its first rotation): ``-y`` (flexion) or ``+z``
            (ab/ad, pronation) when ideal.

        """
        if joint not in JOINTS:
            raise ValueError(f'joint must be one of {JOINTS}, got {joint!r}')
        return _joint_axis(joint, self.axis_tilts.get(joint, (0.0, 0.0)))

    def axes(self) -> Dict[str, np.ndarray]:
        """Return ``{joint: unit axis (3,)}`` of the joints with a non-zero tilt."""
        return {j: _joint_axis(j, t) for j, t in self.axis_tilts.items() if any(t)}


def _signed_uniform(rng, bounds):
    magnitude = rng.uniform(*bounds)
    return magnitude if rng.random() < 0.5 else -magnitude


def _random_tilts(rng):
    """Draw oblique axis tilts (module docstring): flexion axes first, then first DoFs."""
    tilts = {}
    for joint in JOINTS:
        if joint.endswith('_flex'):
            bounds = (_TILT_RANGE_LARGE if joint[:-len('_flex')] in _LARGE_TILT_JOINTS
                      else _TILT_RANGE)
            tilts[joint] = (_signed_uniform(rng, bounds), _signed_uniform(rng, bounds))
    for joint in JOINTS:
        if joint.endswith('_flex'):
            continue
        prefix = joint.rsplit('_', 1)[0]
        bounds = _TILT_RANGE_LARGE if prefix in _LARGE_TILT_JOINTS else _TILT_RANGE
        tilt_b = _signed_uniform(rng, bounds)
        skew = _signed_uniform(rng, _SKEW_RANGE)
        # Solve u_first(tilt_a, tilt_b) . u_flex = sin(skew), with u_first =
        # (sin b, -sin a cos b, cos a cos b): sin b u_x + cos b (P sin a + Q cos a) = sin skew.
        u_flex = _flex_axis(*tilts[f'{prefix}_flex'])
        p, q = -u_flex[1], u_flex[2]
        c = (np.sin(skew) - np.sin(tilt_b) * u_flex[0]) / np.cos(tilt_b)
        tilt_a = np.arcsin(c / np.hypot(p, q)) - np.arctan2(q, p)
        tilts[joint] = (float(tilt_a), tilt_b)
    return {j: tilts[j] for j in JOINTS}


def random_subject(seed: int, hand_length: float = DEFAULT_HAND_LENGTH, bone_sd: float = 0.05,
                   offset_sd: float = 0.002, oblique: bool = False) -> SimulatedSubject:
    """
    Draw a simulated subject whose bones and skin offsets deviate from the tables.

    Parameters
    ----------
    seed : int
        Seed of a ``numpy.random.SeedSequence``; its independent children draw the bones, the
        offsets and the axis tilts (so ``oblique`` never changes the bones or offsets).
    hand_length : float
        Hand length HL (m).
    bone_sd : float
        Relative standard deviation of each bone length: Buchholz fraction x HL x
        (1 + bone_sd * z), z ~ N(0, 1) clipped to +-3, drawn per bone (``BONE_FRACTIONS``
        order); within [0, 0.15].
    offset_sd : float
        Standard deviation (m) of each ``||h||`` about its packaged default (``CORS`` order),
        clipped into [0.004, 0.015] m; within [0, 0.005] m.
    oblique : bool
        Also draw non-ideal joint axes (module docstring: flexion axes tilted 2-6 deg about
        the bone and the volar normal, 2-DoF axes 3-8 deg off perpendicular, ring and little
        CMC/MCP axes 5-10 deg); False -> ideal axes (empty ``axis_tilts``).

    Returns
    -------
    SimulatedSubject

    Raises
    ------
    ValueError
        Naming the bad argument (hand_length, bone_sd, offset_sd).

    """
    nominal = bone_lengths_from_hand_length(_subject_hand_length(hand_length))
    for name, value, hi, unit in (('bone_sd', bone_sd, 0.15, ''), ('offset_sd', offset_sd,
                                                                   0.005, ' m')):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f'{name} must be a number, got {value!r}') from None
        if not np.isfinite(v) or not 0.0 <= v <= hi:
            raise ValueError(f'{name} must be within [0, {hi}]{unit}, got {value!r}')
    ss_bones, ss_offsets, ss_axes = np.random.SeedSequence(seed).spawn(3)
    names = [(d, b) for d, bones in BONE_FRACTIONS.items() for b in bones]
    z = np.clip(np.random.default_rng(ss_bones).standard_normal(len(names)), -3.0, 3.0)
    bones = {d: {} for d in BONE_FRACTIONS}
    for (digit, bone), dz in zip(names, z):
        bones[digit][bone] = nominal[digit][bone] * (1.0 + float(bone_sd) * float(dz))
    defaults = default_offsets()
    draws = np.random.default_rng(ss_offsets).standard_normal(len(CORS))
    offsets = {c: float(np.clip(defaults[c] + float(offset_sd) * dz, *_OFFSET_CLIP))
               for c, dz in zip(CORS, draws)}
    tilts = _random_tilts(np.random.default_rng(ss_axes)) if oblique else {}
    return SimulatedSubject(hand_length=float(hand_length), bone_lengths=bones, offsets=offsets,
                            axis_tilts=tilts)


# ---------------------------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------------------------

def _check_task(task, name='task'):
    if not isinstance(task, str) or task not in TASKS:
        raise ValueError(f'{name} must be one of {TASKS}, got {task!r}')


def _check_positive(value, name, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number ({unit}), got {value!r}') from None
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f'{name} must be > 0 ({unit}), got {value!r}')
    return v


def _check_offsets(offsets):
    if offsets is None:
        return default_offsets()
    if not isinstance(offsets, dict):
        raise ValueError(f'offsets must be a dict {{cor_name: m}}, got {type(offsets).__name__}')
    unknown = sorted(set(offsets) - set(CORS))
    if unknown:
        raise ValueError(f'offsets: unknown CoR name(s) {unknown}; expected {list(CORS)}')
    merged = dict(default_offsets())
    merged.update(offsets)
    return validate_offsets(merged, source='offsets')


def _bone_lengths(hand_length, bone_mismatch, rng):
    nominal = bone_lengths_from_hand_length(hand_length)
    if isinstance(bone_mismatch, dict):
        out = {d: dict(b) for d, b in nominal.items()}
        for key, factor in bone_mismatch.items():
            if (not isinstance(key, tuple) or len(key) != 2 or key[0] not in BONE_FRACTIONS
                    or key[1] not in BONE_FRACTIONS[key[0]]):
                bones = {d: tuple(b) for d, b in BONE_FRACTIONS.items()}
                raise ValueError(f'bone_mismatch: unknown key {key!r}; expected (digit, bone) '
                                 f'with bones {bones}')
            f = float(factor)
            if not np.isfinite(f) or not 0.5 <= f <= 1.5:
                raise ValueError(f'bone_mismatch[{key!r}] = {factor!r} must be a length '
                                 'multiplier within [0.5, 1.5] (e.g. 1.05 for +5 %)')
            out[key[0]][key[1]] *= f
        return out
    try:
        m = float(bone_mismatch)
    except (TypeError, ValueError):
        raise ValueError('bone_mismatch must be a float >= 0 or a dict {(digit, bone): factor}, '
                         f'got {bone_mismatch!r}') from None
    if not np.isfinite(m) or not 0.0 <= m < 0.5:
        raise ValueError(f'bone_mismatch must be within [0, 0.5), got {bone_mismatch!r}')
    if m == 0.0:
        return nominal
    return {d: {b: length * (1.0 + rng.uniform(-m, m)) for b, length in bones.items()}
            for d, bones in nominal.items()}


def _check_world_pose(world_pose):
    try:
        pose = np.asarray(world_pose, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('world_pose must be a 4x4 homogeneous transform') from None
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f'world_pose must be a finite 4x4 array, got shape {pose.shape}')
    rot = pose[:3, :3]
    if (not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(
            rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) <= 0.0):
        raise ValueError('world_pose must be a proper rigid transform (orthonormal rotation, '
                         'det +1, last row [0, 0, 0, 1])')
    return pose


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------

def _check_subject(subject, hand_length, offsets, bone_mismatch):
    """Reject a subject that is not one, or one given together with its own parameters."""
    if subject is None:
        return
    if not isinstance(subject, SimulatedSubject):
        raise ValueError('subject must be a SimulatedSubject (see random_subject) or None, '
                         f'got {type(subject).__name__}')
    clash = []
    if not (isinstance(hand_length, (int, float)) and hand_length == DEFAULT_HAND_LENGTH):
        clash.append('hand_length')
    if offsets is not None:
        clash.append('offsets')
    if not (bone_mismatch == {} if isinstance(bone_mismatch, dict) else (
            isinstance(bone_mismatch, (int, float)) and bone_mismatch == 0.0)):
        clash.append('bone_mismatch')
    if clash:
        raise ValueError(f'subject supplies hand length, bones, offsets and axes: do not also '
                         f'give {", ".join(clash)}')


def _simulate_phases(tasks, durations, side, rate, noise, seed, hand_length, offsets,
                     bone_mismatch, world_motion, world_pose, subject=None):
    if side not in SIDES:
        raise ValueError(f'side must be one of {SIDES}, got {side!r}')
    rate = _check_positive(rate, 'rate', 'Hz')
    try:
        noise = float(noise)
    except (TypeError, ValueError):
        raise ValueError(f'noise must be a number >= 0 (m), got {noise!r}') from None
    if not np.isfinite(noise) or noise < 0.0:
        raise ValueError(f'noise must be >= 0 (m), got {noise!r}')
    if noise > 0.05:
        raise ValueError(f'noise must be in metres (<= 0.05), got {noise!r}')
    _check_subject(subject, hand_length, offsets, bone_mismatch)
    ss_pose, ss_length, ss_motion, ss_noise, ss_rom = np.random.SeedSequence(seed).spawn(5)
    if subject is None:
        try:
            hl = float(hand_length)
        except (TypeError, ValueError):
            raise ValueError(f'hand_length must be a number (m), got {hand_length!r}') from None
        offsets = _check_offsets(offsets)
        lengths = _bone_lengths(hl, bone_mismatch, np.random.default_rng(ss_length))
        tilts, axes = {}, None
    else:
        hl = subject.hand_length
        offsets = dict(subject.offsets)
        lengths = {d: dict(b) for d, b in subject.bone_lengths.items()}
        tilts, axes = dict(subject.axis_tilts), subject.axes()
    if world_pose is None:
        base = np.eye(4)
        base[:3, :3] = Rotation.random(random_state=np.random.default_rng(ss_pose)).as_matrix()
        base[:3, 3] = DEFAULT_TRANSLATION
    else:
        base = _check_world_pose(world_pose)
    motion_rng = np.random.default_rng(ss_motion)
    rom_rng = np.random.default_rng(ss_rom)

    total = float(sum(durations))
    n = int(round(total * rate)) + 1
    time = np.arange(n) / rate
    q = np.zeros((n, len(JOINTS)))
    rotvec = np.zeros((n, 3))
    trans = np.zeros((n, 3))
    phases = []
    t0 = 0.0
    in_sequence = len(tasks) > 1
    for k, (task, dur) in enumerate(zip(tasks, durations)):
        t1 = t0 + dur
        last = k == len(tasks) - 1
        mask = (time >= t0 - 1e-9) & ((time <= t1 + 1e-9) if last else (time < t1 - 1e-9))
        tt = np.clip(time[mask] - t0, 0.0, dur)
        for name, values in _task_angles(task, tt, dur, in_sequence, rom_rng).items():
            q[mask, JOINTS.index(name)] = values
        phase = (2.0 * np.pi * motion_rng.random(3), 2.0 * np.pi * motion_rng.random(3))
        if world_motion and task not in STATIC_TASKS:
            rotvec[mask], trans[mask] = _world_motion(tt, dur, phase)
        phases.append((task, t0, t1))
        t0 = t1

    scale = hl / DEFAULT_HAND_LENGTH
    markers, cors, tips, cmc = _hand_in_h({j: q[:, i] for i, j in enumerate(JOINTS)},
                                          lengths, offsets, scale, axes)
    hand2world = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    hand2world[:, :3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ base[:3, :3]
    hand2world[:, :3, 3] = base[:3, 3] + trans

    rot = hand2world[:, :3, :3]
    if side == 'left':
        rot = rot @ _MIRROR  # reflect y_H before placing in the world (positions only)

    def to_world(points):
        return np.einsum('nij,nkj->nki', rot, points) + hand2world[:, None, :3, 3]

    markers, cors, tips, cmc = (to_world(a) for a in (markers, cors, tips, cmc))
    if noise > 0.0:
        markers = markers + np.random.default_rng(ss_noise).normal(0.0, noise, markers.shape)
    return SimulatedTrial(
        task='+'.join(tasks), side=side, rate=rate, hand_length=hl, time=time,
        markers=markers, cors=cors, tips=tips, cmc=cmc, q=q, hand2world=hand2world,
        bone_lengths=lengths, offsets=offsets, phases=phases, axis_tilts=tilts)


def simulate(task: str, side: str = 'right', duration: Optional[float] = None,
             rate: float = 100.0, noise: float = 0.0, seed: int = 0,
             hand_length: float = DEFAULT_HAND_LENGTH, offsets: Optional[Dict[str, float]] = None,
             bone_mismatch: Union[float, dict] = 0.0, world_motion: bool = True,
             world_pose: Optional[np.ndarray] = None,
             subject: Optional[SimulatedSubject] = None) -> SimulatedTrial:
    """
    Simulate one task: the paper's Figure 5, the calibration protocol or ROM.

    Parameters
    ----------
    task : str
        One of ``TASKS`` (module docstring: what each one moves).
    side : str
        ``'right'`` or ``'left'`` (a mirror image of the right hand).
    duration : float or None
        Trial duration (s); None -> ``DEFAULT_DURATIONS[task]``. The trial has
        ``round(duration * rate) + 1`` samples, from t = 0 to t = duration.
    rate : float
        Sample rate (Hz).
    noise : float
        Standard deviation (m) of i.i.d. Gaussian noise added to every marker coordinate
        (truth stays clean).
    seed : int
        Seed of every random draw (base pose, bone mismatch, motion phases, noise, ROM
        phases).
    hand_length : float
        Hand length HL (m); bone lengths are the anthropometric model x HL and the layout
        positions scale with HL / DEFAULT_HAND_LENGTH (the marker clusters do not).
    offsets : dict or None
        ``{cor_name: m}`` marker-to-CoR distances; missing names keep the packaged defaults.
    bone_mismatch : float or dict
        Float m >= 0: each bone length is multiplied by (1 + u), u ~ U[-m, m] drawn per bone
        (seeded, in ``DIGITS`` then bone order). Dict ``{(digit, bone): factor}``: those
        lengths are multiplied by ``factor`` exactly (others unchanged).
    world_motion : bool
        Add a smooth slow motion (within +-5 cm, +-20 deg) to the base pose in dynamic tasks.
    world_pose : numpy.ndarray, shape (4, 4), or None
        Base W_T_H; None -> a seeded random rotation and translation ``DEFAULT_TRANSLATION``.
    subject : SimulatedSubject or None
        The simulated person: supplies hand length, every bone length, the offsets and the
        joint axes (then ``hand_length``, ``offsets`` and ``bone_mismatch`` must keep their
        defaults). None -> the arguments above and ideal axes.

    Returns
    -------
    SimulatedTrial
        ``hand_length``, ``bone_lengths``, ``offsets`` and ``axis_tilts`` are the truth used.

    Raises
    ------
    ValueError
        Naming the bad argument (task, side, duration, rate, noise, hand_length, offsets,
        bone_mismatch, world_pose, subject).

    """
    _check_task(task)
    if duration is None:
        duration = DEFAULT_DURATIONS[task]
    duration = _check_positive(duration, 'duration', 's')
    return _simulate_phases((task,), (duration,), side, rate, noise, seed, hand_length,
                            offsets, bone_mismatch, world_motion, world_pose, subject)


def simulate_sequence(tasks: Sequence[str] = ('S1', 'D1', 'D2', 'D3'),
                      durations: Optional[Sequence[float]] = None, **kwargs) -> SimulatedTrial:
    """
    Simulate several tasks as one continuous trial.

    Time keeps running across phases; angles and world motion are continuous because each
    dynamic phase starts and ends at zero angles and at the base pose, and an ``S2`` phase
    ramps in from and out to zero (0.5 s each, at most a quarter of the phase).

    Parameters
    ----------
    tasks : sequence of str
        Task names of ``TASKS``, in order.
    durations : sequence of float or None
        Duration (s) of each phase; None -> ``DEFAULT_DURATIONS``.
    **kwargs
        Any other argument of :func:`simulate` except ``task`` and ``duration`` (including
        ``subject``).

    Returns
    -------
    SimulatedTrial
        ``task`` is ``'+'.join(tasks)``; ``phases`` lists ``(task, t_start, t_end)`` (s).

    """
    if isinstance(tasks, str):
        raise ValueError(f'tasks must be a sequence of task names, got the string {tasks!r}')
    tasks = tuple(tasks)
    if not tasks:
        raise ValueError('tasks must name at least one task')
    for task in tasks:
        _check_task(task, 'tasks')
    if durations is None:
        durations = [DEFAULT_DURATIONS[t] for t in tasks]
    durations = list(durations)
    if len(durations) != len(tasks):
        raise ValueError(f'durations must have one value per task ({len(tasks)}), '
                         f'got {len(durations)}')
    durations = tuple(_check_positive(d, 'durations', 's') for d in durations)
    for bad in ('task', 'duration'):
        if bad in kwargs:
            raise ValueError(f'simulate_sequence takes tasks/durations, not {bad!r}')
    params = {'side': 'right', 'rate': 100.0, 'noise': 0.0, 'seed': 0,
              'hand_length': DEFAULT_HAND_LENGTH, 'offsets': None, 'bone_mismatch': 0.0,
              'world_motion': True, 'world_pose': None, 'subject': None}
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise ValueError(f'simulate_sequence: unknown argument(s) {unknown}')
    params.update(kwargs)
    return _simulate_phases(tasks, durations, **params)
