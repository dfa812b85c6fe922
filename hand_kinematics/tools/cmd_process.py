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
"""``hand_kinematics_tool process``: joint angles, CoRs and marker errors of a trial."""

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io import load_label_map, read_markers
from hand_kinematics.io.results_csv import write_result_csv
from hand_kinematics.model.names import DIGITS
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.tools import error_stats
import numpy as np

HELP = 'process a marker trial with a calibration and write the result CSV'


def add_arguments(parser):
    """Add the ``process`` options to ``parser``."""
    parser.add_argument('--calibration', required=True, metavar='YAML',
                        help='calibration file from `identify`')
    parser.add_argument('--input', required=True, metavar='FILE',
                        help='marker trial: CSV, C3D or rosbag2 (folder, .db3 or .mcap)')
    parser.add_argument('--output', required=True, metavar='CSV', help='result CSV to write')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 input: the MarkerArray topic (default: the only one)')
    parser.add_argument('--label-map', metavar='YAML',
                        help='{their_label: canonical_label} for C3D/CSV labels')


def load_and_process(calibration_path, input_path, label_map_path=None, topic=None):
    """
    Load a calibration and a trial and process it.

    Returns
    -------
    time : ndarray, shape (N,)
        s.
    markers : ndarray, shape (N, 25, 3)
        m, as read.
    result : HandResult

    """
    cal = load_calibration(calibration_path)
    label_map = load_label_map(label_map_path) if label_map_path else None
    time, markers = read_markers(input_path, label_map, topic)
    if not len(time):
        raise ValueError(f'{input_path}: no frames')
    return time, markers, HandPipeline(cal).process(markers)


def summary(result):
    """Format the processing summary: frames skipped per digit, marker error (mm)."""
    n = result.q.shape[0]
    lines = [f'frames: {n}']
    bh_bad = int((~result.bh_valid).sum())
    if bh_bad:
        lines.append(f'hand base {{BH}}: {bh_bad} frames invalid (BH0/BHx/BHy missing or '
                     'degenerate): every digit skipped there')
    skipped = False
    for j, digit in enumerate(DIGITS):
        count = int((result.bh_valid & ~result.digit_valid[:, j]).sum())
        if count:
            skipped = True
            lines.append(f'{digit}: {count} frames skipped (missing markers)')
    if not skipped and not bh_bad:
        lines.append('every digit valid in every frame')
    s = error_stats(result.errors * 1000.0)
    lines.append(f'marker error |X - X_hat| (mm): mean {s["mean"]:.3f}, RMS {s["rms"]:.3f}, '
                 f'max {s["max"]:.3f} ({s["n"]} marker samples)')
    gap = result.gap[np.isfinite(result.gap)]
    if len(gap):
        lines.append(f'largest circle-intersection gap: {1000 * gap.max():.3f} mm')
    return '\n'.join(lines)


def run(args):
    """Process, write the result CSV and print the summary; return 0."""
    time, _, result = load_and_process(args.calibration, args.input, args.label_map,
                                       args.topic)
    write_result_csv(args.output, time, result)
    print(summary(result))
    print(f'result: {args.output}')
    return 0
