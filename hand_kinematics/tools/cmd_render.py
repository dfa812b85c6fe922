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
``hand_kinematics_tool render``: a headless PNG of the skeletal hand (see docs/urdf.md).

Examples::

    hand_kinematics_tool render --calibration subject.yaml --output s1.png
    hand_kinematics_tool render --urdf hand.urdf --joints result.csv --time 2.5 --output t.png
    hand_kinematics_tool render --calibration subject.yaml --markers trial.csv --time 2.5 -o t.png

Joint angles q: the row of ``--joints`` (a result CSV of ``process``) nearest ``--time``
(default: its first row); else, with ``--markers`` and ``--calibration``, q processed from
the marker frame nearest ``--time``; else q = 0 (the reference posture S1). With
``--markers`` the measured markers of that frame are drawn in {BH}, and with a calibration
also the model's reconstructed markers X-hat (``pipeline.model_forward`` at q).
"""

import logging

import numpy as np

HELP = 'render the skeletal hand (and optionally a trial frame) to a PNG picture'

_LOG = logging.getLogger(__name__)


def add_arguments(parser):
    """Add the arguments of ``render`` to an ``argparse`` (sub)parser."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument('--urdf', metavar='HAND.urdf', help='hand URDF (from "urdf")')
    src.add_argument('--calibration', metavar='CALIB.yaml',
                     help='subject calibration (its URDF is generated on the fly)')
    parser.add_argument('--joints', metavar='RESULT.csv',
                        help='result CSV (from "process") to take the joint angles from')
    parser.add_argument('--markers', metavar='TRIAL.csv', help='marker CSV of the trial')
    parser.add_argument('--time', type=float, default=None, metavar='T',
                        help='time (s) of the frame to show (nearest row; default first)')
    parser.add_argument('--title', default=None, help='picture title')
    parser.add_argument('--output', '-o', required=True, metavar='HAND.png',
                        help='PNG file to write')


def _nearest(times, t):
    times = np.asarray(times, dtype=float)
    if len(times) == 0:
        raise ValueError('the file has no rows')
    if t is None:
        return 0
    return int(np.nanargmin(np.abs(times - t)))


def read_joints(path):
    """
    Return ``(time (N,), q (N, 26))`` (s, rad) from a result CSV.

    Uses ``hand_kinematics.io.results_csv.read_result_csv``; the columns needed are ``time``
    and the 26 joint names.

    Raises
    ------
    ValueError
        If a column is missing.

    """
    from hand_kinematics.io.results_csv import read_result_csv
    from hand_kinematics.model.names import JOINTS
    data = read_result_csv(path)
    missing = [c for c in ('time',) + JOINTS if c not in data]
    if missing:
        raise ValueError(f'{path}: result CSV lacks the columns {missing}')
    return (np.asarray(data['time'], dtype=float),
            np.column_stack([np.asarray(data[j], dtype=float) for j in JOINTS]))


def run(args):
    """Render the picture; return 0."""
    from hand_kinematics.model.names import JOINTS
    from hand_kinematics.render import load_urdf, markers_in_bh, render_urdf
    cal = None
    if args.calibration:
        from hand_kinematics.calibration import load_calibration
        from hand_kinematics.urdf import urdf_from_calibration
        cal = load_calibration(args.calibration)
        urdf = load_urdf(urdf_from_calibration(cal))
        what = f'{cal.side} hand, HL {cal.hand_length * 1000:.1f} mm'
    else:
        urdf = load_urdf(args.urdf)
        what = args.urdf
    q = None
    t_shown = args.time
    if args.joints:
        times, qs = read_joints(args.joints)
        i = _nearest(times, args.time)
        q, t_shown = qs[i], float(times[i])
    markers = hat = None
    if args.markers:
        from hand_kinematics.io.markers_csv import read_marker_csv
        times, frames = read_marker_csv(args.markers)
        i = _nearest(times, t_shown)
        frame = np.asarray(frames[i], dtype=float)
        if t_shown is None or not args.joints:
            t_shown = float(times[i])
        markers = markers_in_bh(frame)
        if cal is not None:
            from hand_kinematics.pipeline import HandPipeline, model_forward
            if q is None:
                q = HandPipeline(cal).process(frame).q[0]
    if q is not None:
        bad = [j for j, v in zip(JOINTS, q) if not np.isfinite(v)]
        if bad:
            _LOG.warning('no valid angle for %d joints at t = %s s (drawn at 0): %s',
                         len(bad), t_shown, ', '.join(bad))
            q = np.nan_to_num(q)
    if markers is not None and cal is not None:
        hat = model_forward(cal, np.zeros(len(JOINTS)) if q is None else q)[3][0]
    title = args.title or ('hand_kinematics: ' + what
                           + ('' if t_shown is None else f', t = {t_shown:.3f} s')
                           + ('' if q is not None else ', q = 0 (S1)'))
    render_urdf(args.output, urdf, q, markers, hat, title)
    print(f'wrote {args.output}')
    return 0
