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
``hand_kinematics_tool identify``: a subject's calibration from S1 and dynamic trials.

Two methods (``--method``):

- ``motion`` (the default with ``--dynamic``): ``subject.identify_subject``, a bundle
  adjustment of bone lengths, skin offsets and digit bases over the reference and the dynamic
  trials of the calibration protocol (docs/protocol.md);
- ``table`` (the default without): the paper's identification from the reference alone, bones
  from the anthropometric table x hand length and skin offsets as given (``--offsets``), with
  d(q) fits and the q-Q regression from any ``--dynamic`` trials.

Nothing is written when identification fails: a file already at ``--output`` stays as it was.

On a terminal a progress bar on stderr follows the reading of the trials and the
identification (nothing is printed when stderr is not a terminal).

Labels resolve by the package's one rule (``--label-map``, ``--label-prefix``: see
``process``). A reference trial must hold every marker: one whose file lacks a label (which
the readers otherwise allow, that digit NaN) is refused, naming the labels and their digit.
"""

import argparse
import math
import os
from typing import List, Optional, Sequence

from hand_kinematics import subject
from hand_kinematics.calibration import (
    BH_FITS, COR_ORDERS, PALM_ARC_MODELS, save_calibration, THUMB_DOFS)
from hand_kinematics.identification import identify
from hand_kinematics.io import LabelFile, load_label_file, read_markers
from hand_kinematics.labels import absent_by_digit
from hand_kinematics.model.names import DIGITS, JOINTS, LANDMARKS
from hand_kinematics.model.offsets import load_offsets
from hand_kinematics.tools import text_table
from hand_kinematics.tools.cmd_process import add_label_arguments
from hand_kinematics.tools.progress import progress_bar, ticking
import numpy as np
from scipy.spatial.transform import Rotation

HELP = 'identify a subject model from a reference trial S1 (and dynamic trials)'

#: Identification methods of ``--method``.
METHODS = ('motion', 'table')
#: Default polynomial degree of d(q) (``--method table`` with ``--dynamic``).
DEFAULT_DEGREE = 2
#: A stillness threshold above this (m) is almost certainly millimetres.
MAX_PLAUSIBLE_THRESHOLD = 0.05
#: Where the calibration protocol is described (for messages).
PROTOCOL_DOC = 'docs/protocol.md'


def _positive_int(text):
    """``argparse`` type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text!r}')
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``identify`` options to ``parser``."""
    parser.add_argument('--reference', required=True, metavar='FILE',
                        help='static reference trial S1: CSV, C3D or rosbag2 '
                             '(folder, .db3 or .mcap)')
    parser.add_argument('--dynamic', nargs='+', action='extend', default=[], metavar='FILE',
                        help='dynamic trials of the same hand: the calibration protocol '
                             f'({PROTOCOL_DOC}) for --method motion; d(q) fits and the q-Q '
                             'regression for --method table (CSV, C3D or rosbag2)')
    parser.add_argument('--method', choices=METHODS, default=None,
                        help='motion: bone lengths, skin offsets and digit bases identified '
                             'from the --dynamic trials (bundle adjustment); table: the '
                             "paper's, bones from the anthropometric table x hand length and "
                             'offsets from --offsets. Default: motion with --dynamic, '
                             'otherwise table')
    parser.add_argument('--hand-length', type=float, required=True, metavar='M',
                        help='hand length (m), wrist crease to middle fingertip')
    parser.add_argument('--side', default='right', choices=('right', 'left'))
    parser.add_argument('--offsets', metavar='YAML',
                        help='marker-to-CoR distances {cor: m}; default the packaged ones '
                             '(with --method motion: the prior of the identified offsets)')
    parser.add_argument('--degree', type=int, default=None, metavar='K',
                        help='--method table only: polynomial degree of d(q) fitted to the '
                             f'--dynamic trials (default {DEFAULT_DEGREE}); --method motion '
                             'identifies constant offsets and ignores it')
    parser.add_argument('--max-frames', type=_positive_int, default=subject.MAX_DYNAMIC_FRAMES,
                        metavar='N',
                        help='--method motion: at most N dynamic frames (evenly spaced) enter '
                             f'the bundle adjustment (default {subject.MAX_DYNAMIC_FRAMES})')
    parser.add_argument('--stillness-threshold', type=float,
                        default=subject.STILLNESS_THRESHOLD, metavar='M',
                        help='largest distance (m) of a reference marker from its mean for the '
                             'reference to count as still (default '
                             f'{subject.STILLNESS_THRESHOLD:g} m)')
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
    add_label_arguments(parser)
    parser.add_argument('--output', required=True, metavar='YAML',
                        help='calibration file to write (not touched if identification fails)')


def resolve_method(method: Optional[str], dynamic: Sequence[str]) -> str:
    """
    Return the identification method of ``--method`` and ``--dynamic``.

    Parameters
    ----------
    method : str or None
        ``--method`` (None: not given).
    dynamic : sequence of str
        The ``--dynamic`` files.

    Returns
    -------
    str
        ``'motion'`` or ``'table'``.

    Raises
    ------
    ValueError
        ``motion`` without dynamic trials.

    """
    if method is None:
        return 'motion' if len(dynamic) else 'table'
    if method == 'motion' and not len(dynamic):
        raise ValueError('--method motion needs --dynamic trials (the calibration protocol, '
                         f'{PROTOCOL_DOC}: tasks MCP, CURL, SPREAD and THUMB of the same '
                         'hand); with the reference alone use --method table')
    return method


def _check_threshold(value):
    """Return ``--stillness-threshold`` checked (m)."""
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'--stillness-threshold must be a positive distance (m), got {value}')
    if value > MAX_PLAUSIBLE_THRESHOLD:
        raise ValueError(f'--stillness-threshold {value:g} is in metres; {value:g} m looks '
                         'like millimetres (3 mm is 0.003)')
    return value


def check_reference_complete(reference: np.ndarray, path: str) -> None:
    """
    Refuse a reference trial without some marker in every frame (a label the file lacks).

    Parameters
    ----------
    reference : ndarray, shape (N, 25, 3)
        The reference trial (m).
    path : str
        Its file, for the message.

    Raises
    ------
    ValueError
        Naming the file, the absent labels and their digits.

    """
    present = np.isfinite(np.asarray(reference, dtype=float)).all(axis=-1).any(axis=0)
    absent = [name for name, seen in zip(LANDMARKS, present) if not seen]
    if not absent:
        return
    groups = '; '.join(f'{group}: {list(names)}' for group, names in
                       absent_by_digit(absent).items())
    raise ValueError(f'{path}: the reference has no data for {groups}: identification needs '
                     'every marker of S1 (check the labels: --label-map, --label-prefix)')


def check_reference_still(reference: np.ndarray, path: str, threshold: float) -> None:
    """
    Refuse a reference trial that is not still.

    Parameters
    ----------
    reference : ndarray, shape (N, 25, 3)
        The reference trial (m) in {W}.
    path : str
        Its file, for the message.
    threshold : float
        ``subject.still_reference``'s threshold (m).

    Raises
    ------
    ValueError
        Naming the file and the marker that moved most.

    """
    still, worst, spread = subject.still_reference(reference, threshold)
    if still:
        return
    if not math.isfinite(spread):
        raise ValueError(f'{path}: the reference has no marker present in any frame')
    raise ValueError(f'{path}: the reference is not still: marker {worst} moves '
                     f'{1000 * spread:.1f} mm from its mean (at most {1000 * threshold:.1f} mm, '
                     '--stillness-threshold): record the reference posture S1 with the hand '
                     'still and flat')


def report(cal, n_reference: int, n_dynamic_trials: int) -> str:
    """Format the identification report for people (mm, degrees)."""
    lines = [f'identified {cal.side} hand: HL {1000 * cal.hand_length:.1f} mm, thumb '
             f'{cal.thumb_dof} DoF, palm arc {cal.palm_arc}, CoR order {cal.cor_order}, '
             f'{{BH}} by {cal.bh_fit} fit; method {cal.method}']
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


def _digit_of(name):
    """Return the digit a parameter name (``'index.l_pp'``, ``'ring_cmc.h'``) belongs to."""
    return name.split('.')[0].split('_')[0]


def parameter_table(estimates: Sequence[subject.ParameterEstimate]) -> str:
    """
    Format the identified parameters: one group per digit, lengths in mm.

    Parameters
    ----------
    estimates : sequence of ParameterEstimate
        ``SubjectIdentification.estimates`` (m).

    Returns
    -------
    str
        A text table: parameter, value, posterior sd, prior mean ('-' where the prior is the
        reference-posture estimate), change from the prior (mm) and whether the motion
        determined it.

    """
    rows = []
    groups = {d: [e for e in estimates if _digit_of(e.name) == d] for d in DIGITS}
    groups['other'] = [e for e in estimates if _digit_of(e.name) not in DIGITS]
    for digit, members in groups.items():
        if not members:
            continue
        rows.append([digit, '', '', '', '', ''])
        for e in members:
            rows.append([f'  {e.name}', 1000 * e.value, 1000 * e.sd, 1000 * e.prior,
                         1000 * (e.value - e.prior) if math.isfinite(e.prior) else math.nan,
                         'determined' if e.determined else 'NOT determined'])
    return text_table(['parameter', 'value (mm)', 'sd (mm)', 'prior (mm)', 'change (mm)',
                       'motion'], rows, '.2f')


def reference_line(check: subject.ReferenceCheck) -> str:
    """Return the one-line account of a ``subject.ReferenceCheck`` (degrees, mm)."""
    q = np.abs(np.asarray(check.q_mean, dtype=float))
    if np.isfinite(q).any():
        j = int(np.nanargmax(q))
        angle = f'largest |mean q| {np.degrees(q[j]):.2f} deg ({JOINTS[j]}; 0 expected)'
    else:
        angle = 'no valid frame'
    rms = (f'marker error RMS {1000 * check.marker_rms:.2f} mm, max '
           f'{1000 * check.marker_max:.2f} mm' if math.isfinite(check.marker_rms)
           else 'no marker error')
    return f'reference check (closed form on the reference trial): {angle}, {rms}'


def motion_report(ident: subject.SubjectIdentification) -> str:
    """Format what the motion identification adds to ``report`` (mm, degrees)."""
    cal = ident.calibration
    frames = ident.frames
    lines = ['identified parameters (bundle adjustment; sd: posterior standard deviation):']
    lines += ['  ' + line for line in parameter_table(ident.estimates).splitlines()]
    undetermined = len(ident.undetermined)
    lines.append(f'parameters determined by the motion: {len(ident.estimates) - undetermined} '
                 f'of {len(ident.estimates)}')
    noise = cal.identification.get('marker_noise', math.nan)
    lines.append(f'measured marker noise: {1000 * noise:.3f} mm per coordinate')
    lines.append(f'frames used: {frames.get("reference")} reference, {frames.get("dynamic")} '
                 f'of {frames.get("dynamic_recorded")} dynamic')
    seconds = cal.info.get('identification_seconds', math.nan)
    lines.append(f'identification time: {seconds:.2f} s')
    cover = ident.coverage
    n_checks = len(cover.met) + len(cover.missing)
    if cover.complete:
        lines.append(f'protocol coverage: {cover.summary()}')
    else:
        lines.append(f'protocol coverage: {len(cover.met)} of {n_checks} checks met; '
                     f'record task(s) {", ".join(cover.missing_tasks())} (see the warning)')
    lines.append(reference_line(ident.reference))
    return '\n'.join(lines)


def table_warning(offsets_path: Optional[str], n_dynamic: int) -> str:
    """Return the warning of a table-based identification."""
    offsets = (f'the skin offsets those of {offsets_path}' if offsets_path
               else 'the skin offsets the packaged defaults')
    how = ('identify from motion with --method motion (the --dynamic trials must be the '
           f'calibration protocol, {PROTOCOL_DOC})' if n_dynamic else
           f'identify from motion with --dynamic trials of the calibration protocol '
           f'({PROTOCOL_DOC})')
    return ('table-based identification: the bone lengths are the anthropometric table x hand '
            f"length and {offsets}, not the subject's; {how}")


def _identify_motion(args, reference, dynamic, offsets):
    """Run ``subject.identify_subject``; return (calibration, extra report, warnings)."""
    warnings: List[str] = []
    if args.degree is not None:
        warnings.append('--degree applies to --method table only; ignored')
    ident = subject.identify_subject(
        reference, dynamic, args.hand_length, side=args.side, offsets=offsets,
        thumb_dof=args.thumb_dof, palm_arc=args.palm_arc, cor_order=args.cor_order,
        bh_fit=args.bh_fit, names=[str(p) for p in args.dynamic],
        max_dynamic_frames=args.max_frames, stillness_threshold=args.stillness_threshold)
    warnings += list(ident.warnings)
    return ident.calibration, motion_report(ident), warnings


def _identify_table(args, reference, dynamic, offsets):
    """Run the table-based identification; return (calibration, extra report, warnings)."""
    degree = DEFAULT_DEGREE if args.degree is None else args.degree
    cal = identify(reference, args.hand_length, side=args.side, offsets=offsets,
                   dynamic=dynamic, degree=degree, thumb_dof=args.thumb_dof,
                   palm_arc=args.palm_arc, cor_order=args.cor_order, bh_fit=args.bh_fit)
    check = subject.reference_check(cal, reference)
    warnings = [table_warning(args.offsets, len(dynamic))]
    warnings += subject.reference_warnings(check)
    return cal, reference_line(check), warnings


def run(args: argparse.Namespace) -> int:
    """Identify, print the report and save the calibration atomically; return 0."""
    method = resolve_method(args.method, args.dynamic)
    threshold = _check_threshold(args.stillness_threshold)
    labels = load_label_file(args.label_map) if args.label_map else LabelFile(None)
    label_map = labels.label_map
    # --label-prefix wins; else the file's own (a ROS 2 parameter file may set one).
    prefix = args.label_prefix or labels.label_prefix or ''
    index_map = labels.index_map
    offsets = load_offsets(args.offsets) if args.offsets else None
    run_method = _identify_motion if method == 'motion' else _identify_table
    # Steps: the reference, each dynamic trial, the identification (a terminal only).
    with progress_bar(2 + len(args.dynamic), 'read reference', 'step') as bar:
        _, reference = read_markers(args.reference, label_map, args.topic, prefix, index_map)
        check_reference_complete(reference, str(args.reference))
        check_reference_still(reference, str(args.reference), threshold)
        bar.update(1)
        dynamic = []
        for path in args.dynamic:
            bar.set_description(f'read {os.path.basename(str(path))}')
            dynamic.append(read_markers(path, label_map, args.topic, prefix, index_map)[1])
            bar.update(1)
        bar.set_description(f'identify ({method})')
        with ticking(bar):
            cal, extra, warnings = run_method(args, reference, dynamic, offsets)
        bar.update(1)
    cal.info['reference_file'] = str(args.reference)
    if args.dynamic:
        cal.info['dynamic_files'] = [str(p) for p in args.dynamic]
    # The report is built before anything is written: a failure leaves --output untouched.
    text = '\n'.join([report(cal, len(reference), len(dynamic)), extra]
                     + [f'warning: {w}' for w in warnings])
    save_calibration(cal, args.output)
    print(text)
    print(f'calibration: {args.output}')
    return 0
