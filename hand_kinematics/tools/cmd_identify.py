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
"""``hand_kinematics_tool identify``: a subject's calibration from S1 (+ dynamic trials)."""

from hand_kinematics.calibration import (
    BH_FITS, COR_ORDERS, PALM_ARC_MODELS, save_calibration, THUMB_DOFS)
from hand_kinematics.identification import identify
from hand_kinematics.io import load_label_map, read_markers
from hand_kinematics.model.names import JOINTS
from hand_kinematics.model.offsets import load_offsets
from hand_kinematics.tools import text_table
import numpy as np
from scipy.spatial.transform import Rotation

HELP = 'identify a subject model from a reference trial S1 (and dynamic trials)'


def add_arguments(parser):
    """Add the ``identify`` options to ``parser``."""
    parser.add_argument('--reference', required=True, metavar='FILE',
                        help='static reference trial S1: CSV, C3D or rosbag2 '
                             '(folder, .db3 or .mcap)')
    parser.add_argument('--dynamic', nargs='+', action='extend', default=[], metavar='FILE',
                        help='dynamic trials for d(q) fits and the q-Q regression '
                             '(CSV, C3D or rosbag2)')
    parser.add_argument('--hand-length', type=float, required=True, metavar='M',
                        help='hand length (m), wrist crease to middle fingertip')
    parser.add_argument('--side', default='right', choices=('right', 'left'))
    parser.add_argument('--offsets', metavar='YAML',
                        help='marker-to-CoR distances {cor: m}; default the packaged ones')
    parser.add_argument('--degree', type=int, default=2, metavar='K',
                        help='polynomial degree of d(q) (default 2)')
    parser.add_argument('--thumb-dof', type=int, default=6, choices=THUMB_DOFS)
    parser.add_argument('--palm-arc', default='2dof', choices=PALM_ARC_MODELS)
    parser.add_argument('--cor-order', default='proximal', choices=COR_ORDERS,
                        help="order of the CoR passes after the paper's first one: proximal "
                        "(default, better conditioned) or distal (the paper's)")
    parser.add_argument('--bh-fit', default='palm', choices=BH_FITS,
                        help='{BH} each frame by a rigid fit of the palm markers (default) or '
                        'the three-marker cluster construction')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 input: the MarkerArray topic (default: the only one)')
    parser.add_argument('--label-map', metavar='YAML',
                        help='{their_label: canonical_label} for C3D/CSV labels')
    parser.add_argument('--output', required=True, metavar='YAML',
                        help='calibration file to write')


def report(cal, n_reference, n_dynamic_trials):
    """Format the identification report for people (mm, degrees)."""
    lines = [f'identified {cal.side} hand: HL {1000 * cal.hand_length:.1f} mm, thumb '
             f'{cal.thumb_dof} DoF, palm arc {cal.palm_arc}, CoR order {cal.cor_order}, '
             f'{{BH}} by {cal.bh_fit} fit']
    lines.append(f'reference frames used: {cal.info.get("reference_frames")} of {n_reference}'
                 f'; dynamic frames: {cal.info.get("dynamic_frames", 0)} '
                 f'({n_dynamic_trials} trial(s))')
    R = np.asarray(cal.bt2bh)[:3, :3]
    rot = Rotation.from_matrix(R)
    roll, pitch, yaw = rot.as_euler('xyz', degrees=True)
    lines.append(f'BH_R_BT (fixed-axis x-y-z, deg): roll {roll:.2f}, pitch {pitch:.2f}, '
                 f'yaw {yaw:.2f} (rotation angle {np.degrees(rot.magnitude()):.2f})')
    lines.append('identified CMC joints in {BH} (mm):')
    for digit, p in cal.cmc_positions().items():
        lines.append(f'  {digit:<7s} x {1000 * p[0]:8.2f}  y {1000 * p[1]:8.2f}  '
                     f'z {1000 * p[2]:8.2f}')
    if cal.regression:
        lines.append('q-Q regression (q = slope * Q + intercept):')
        rows = []
        for name in JOINTS:
            fit = cal.regression.get(name)
            if fit is None:
                continue
            rows.append([name, float(fit['slope']), float(np.degrees(fit['intercept'])),
                         float(fit['r2']), int(fit['n'])])
        table = text_table(['joint', 'slope', 'intercept (deg)', 'R^2', 'n'], rows, '.4f')
        lines += ['  ' + line for line in table.splitlines()]
    return '\n'.join(lines)


def run(args):
    """Identify, save the calibration atomically and print the report; return 0."""
    label_map = load_label_map(args.label_map) if args.label_map else None
    _, reference = read_markers(args.reference, label_map, args.topic)
    dynamic = [read_markers(path, label_map, args.topic)[1] for path in args.dynamic]
    offsets = load_offsets(args.offsets) if args.offsets else None
    cal = identify(reference, args.hand_length, side=args.side, offsets=offsets,
                   dynamic=dynamic, degree=args.degree, thumb_dof=args.thumb_dof,
                   palm_arc=args.palm_arc, cor_order=args.cor_order, bh_fit=args.bh_fit)
    cal.info['reference_file'] = str(args.reference)
    if args.dynamic:
        cal.info['dynamic_files'] = [str(p) for p in args.dynamic]
    save_calibration(cal, args.output)
    print(report(cal, len(reference), len(dynamic)))
    print(f'calibration: {args.output}')
    return 0
