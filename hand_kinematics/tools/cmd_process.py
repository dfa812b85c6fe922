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
``hand_kinematics_tool process``: joint angles, CoRs and marker errors of a trial.

``--refine-steps N`` (default ``refinement.DEFAULT_ITERATIONS``): at most N Gauss-Newton steps
per frame refine the paper's closed form on the marker residual (``hand_kinematics.refinement``;
a frame stops once converged, most after one or two); 0 keeps the closed form, whose marker
error is the paper's independent validation. With refinement the marker error is a fitted
residual.
"""

import argparse
from typing import Dict, List, Optional

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io import load_label_map, read_markers
from hand_kinematics.io.results_csv import write_result_csv
from hand_kinematics.model.names import CORS, DIGITS
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.refinement import DEFAULT_ITERATIONS
from hand_kinematics.subject import GAP_TOLERANCE
from hand_kinematics.tools import error_stats
import numpy as np

HELP = 'process a marker trial with a calibration and write the result CSV'

#: Default of ``--refine-steps``: refined (docs/method.md, "Refinement", for the measurement).
DEFAULT_REFINE_STEPS = DEFAULT_ITERATIONS
#: Most ``--refine-steps`` (``HandPipeline``'s limit).
MAX_REFINE_STEPS = 50


def _refine_steps(text):
    """``argparse`` type of ``--refine-steps``: an integer in [0, MAX_REFINE_STEPS]."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_REFINE_STEPS:
        raise argparse.ArgumentTypeError(
            f'expected an integer in [0, {MAX_REFINE_STEPS}], got {text!r}')
    return value


def add_refine_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--refine-steps`` to ``parser`` (``process`` and ``evaluate``)."""
    parser.add_argument('--refine-steps', type=_refine_steps, default=DEFAULT_REFINE_STEPS,
                        metavar='N',
                        help='Gauss-Newton steps per frame on the marker residual after the '
                             f'closed form (default {DEFAULT_REFINE_STEPS}, at most '
                             f'{MAX_REFINE_STEPS}). 0: '
                             "the paper's closed form, whose marker error is its independent "
                             'validation; with refinement the marker error is a fitted '
                             'residual')


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
    add_refine_argument(parser)


def load_and_process(calibration_path, input_path, label_map_path: Optional[str] = None,
                     topic: Optional[str] = None, refine_steps: int = DEFAULT_REFINE_STEPS):
    """
    Load a calibration and a trial and process it.

    Parameters
    ----------
    calibration_path, input_path : str or path
        The calibration file and the marker trial.
    label_map_path : str, optional
        ``{their_label: canonical_label}`` YAML.
    topic : str, optional
        rosbag2 input: the MarkerArray topic.
    refine_steps : int
        ``HandPipeline(..., refine_steps=)``: 0 = the closed form.

    Returns
    -------
    time : ndarray, shape (N,)
        s.
    markers : ndarray, shape (N, 25, 3)
        m, as read.
    result : HandResult

    """
    cal = load_calibration(calibration_path)
    pipeline = HandPipeline(cal, refine_steps=refine_steps)
    label_map = load_label_map(label_map_path) if label_map_path else None
    time, markers = read_markers(input_path, label_map, topic)
    if not len(time):
        raise ValueError(f'{input_path}: no frames')
    return time, markers, pipeline.process(markers)


def estimate_line(fitted: bool, refine_steps: int) -> str:
    """Return the line that says which estimate was used (``HandResult.fitted``: refined)."""
    if fitted:
        return (f'estimate: refined (at most {refine_steps} Gauss-Newton step(s) per frame on '
                'the marker residual after the closed form, each frame to convergence; '
                '--refine-steps 0 for the closed form)')
    return "estimate: closed form (the paper's method; --refine-steps 0)"


def marker_error_caption(fitted: bool) -> str:
    """Return the caption of the marker error: fitted residual or independent validation."""
    if fitted:
        return ('marker error |X - X_hat| (mm; a fitted residual of the refinement, not the '
                'independent validation: --refine-steps 0 gives that)')
    return 'marker error |X - X_hat| (mm; the independent validation of the closed form)'


def cor_gaps(result) -> Dict[str, Dict[str, float]]:
    """
    Count, per CoR, the frames whose two circles did not meet.

    Returns
    -------
    dict
        ``{cor_name: {'frames': n, 'max_mm': largest gap}}`` for every name of ``CORS``;
        a gap counts above ``subject.GAP_TOLERANCE``.

    """
    gap = result.cor_gap
    if gap is None:
        gap = np.zeros((result.q.shape[0], len(CORS)))
    gap = np.nan_to_num(np.asarray(gap, dtype=float))
    out = {}
    for i, cor in enumerate(CORS):
        column = gap[:, i]
        out[cor] = {'frames': int((column > GAP_TOLERANCE).sum()),
                    'max_mm': float(1000 * column.max()) if len(column) else 0.0}
    return out


def cor_gap_lines(gaps: Dict[str, Dict[str, float]]) -> List[str]:
    """
    Return one line per CoR whose circles did not meet, or one line saying they all met.

    The circles are the closed form's (any refinement starts from it). A CoR whose two
    circles (marker circle and bone circle) do not meet is their nearest tangency: its bone
    length or skin offset does not fit the subject in that posture.

    Parameters
    ----------
    gaps : dict
        ``cor_gaps(result)``.

    """
    missed = [(c, g) for c, g in gaps.items() if g['frames']]
    if not missed:
        return ['circles (closed form): the circles met at every CoR in every frame']
    return [f'circles (closed form): {c}: the circles did not meet in {g["frames"]} frames '
            f'(largest gap {g["max_mm"]:.3f} mm)' for c, g in missed]


def summary(result, refine_steps: int = DEFAULT_REFINE_STEPS) -> str:
    """
    Format the processing summary.

    The estimate used, frames skipped per digit, the marker error (mm) and the CoRs whose
    circles did not meet.
    """
    n = result.q.shape[0]
    lines = [f'frames: {n}', estimate_line(result.fitted, refine_steps)]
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
    lines.append(f'{marker_error_caption(result.fitted)}: mean {s["mean"]:.3f}, '
                 f'RMS {s["rms"]:.3f}, max {s["max"]:.3f} ({s["n"]} marker samples)')
    lines += cor_gap_lines(cor_gaps(result))
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Process, write the result CSV and print the summary; return 0."""
    time, _, result = load_and_process(args.calibration, args.input, args.label_map,
                                       args.topic, args.refine_steps)
    write_result_csv(args.output, time, result)
    print(summary(result, args.refine_steps))
    print(f'result: {args.output}')
    return 0
