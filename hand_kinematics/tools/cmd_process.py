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

``--plausibility-limit M`` (default ``pipeline.PLAUSIBILITY_LIMIT``, 0 = off): a digit whose
marker error (closed form: or circle gap) exceeds M metres in a frame does not fit the hand
there and is NaN in the result CSV (``HandPipeline(plausibility_limit=)``); the summary counts
those frames per digit and leaves them out of the marker error. When most frames fail (more
than ``MAX_IMPLAUSIBLE_FRACTION`` of the frames in which some digit had its markers have an
implausible digit), the markers are not this hand's, or not labelled as its: the result CSV
is still written (implausible digits NaN, nothing false in it), then the tool says "these
markers do not fit this hand: check the label map (--label-map)" and exits with status 2.

Labels resolve by the package's one rule (``hand_kinematics.labels``, the live node's):
``--label-map`` and ``--label-prefix`` mean what the node's ``label_map`` and
``label_prefix`` mean. A digit whose labels the file lacks is NaN throughout, with a warning
naming the labels; only a missing palm cluster (BH0, BHx, BHy) is an error.
"""

import argparse
import math
import sys
from typing import Dict, List, NamedTuple, Optional

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io import LabelFile, load_label_file, read_markers
from hand_kinematics.io.results_csv import write_result_csv
from hand_kinematics.model.names import CORS, DIGITS
from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline, PLAUSIBILITY_LIMIT
from hand_kinematics.refinement import DEFAULT_ITERATIONS
from hand_kinematics.subject import GAP_TOLERANCE
from hand_kinematics.tools import error_stats
from hand_kinematics.tools.cli import PROG, USER_ERROR
import numpy as np

HELP = 'process a marker trial with a calibration and write the result CSV'

#: Default of ``--refine-steps``: refined (docs/method.md, "Refinement", for the measurement).
DEFAULT_REFINE_STEPS = DEFAULT_ITERATIONS
#: Most ``--refine-steps`` (``HandPipeline``'s limit).
MAX_REFINE_STEPS = 50
#: Default of ``--plausibility-limit`` (m).
DEFAULT_PLAUSIBILITY_LIMIT = PLAUSIBILITY_LIMIT
#: The tool fails (status 2) when more than this fraction of the frames with some digit's
#: markers present have an implausible digit.
MAX_IMPLAUSIBLE_FRACTION = 0.5
#: What to check when the markers do not fit the hand.
LABEL_HINT = 'these markers do not fit this hand: check the label map (--label-map)'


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


def _plausibility_limit(text):
    """``argparse`` type of ``--plausibility-limit``: a finite length >= 0 (m)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(
            f'expected a length in metres >= 0 (0: no gate), got {text!r}')
    return value


def add_plausibility_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--plausibility-limit`` to ``parser`` (``process`` and ``evaluate``)."""
    parser.add_argument('--plausibility-limit', type=_plausibility_limit,
                        default=DEFAULT_PLAUSIBILITY_LIMIT, metavar='M',
                        help='a digit whose marker error (closed form: or circle gap) exceeds '
                             'M metres in a frame does not fit the hand there and is NaN '
                             f'(default {DEFAULT_PLAUSIBILITY_LIMIT:g} m; 0: no gate). When '
                             'most frames have such a digit the tool exits with status 2 '
                             '(the result is still written)')


def add_label_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--label-map`` and ``--label-prefix`` to ``parser`` (every trial reader)."""
    parser.add_argument('--label-map', metavar='YAML',
                        help="{their_label: canonical_label} for the trial's labels (CSV, "
                             "C3D, rosbag2), as the node's label_map (docs/conventions.md, "
                             '"Labels"); a node parameter file may also give '
                             'marker_index_map (mocap4r2 Markers bags)')
    parser.add_argument('--label-prefix', default='', metavar='TEXT',
                        help="subject prefix of the labels (e.g. RHand:), as the node's "
                             "label_prefix; default: a Subject: prefix (up to the last ':') "
                             'is stripped from any label that has one')


def pipeline_limit(limit: Optional[float]) -> Optional[float]:
    """Return ``HandPipeline``'s ``plausibility_limit`` for ``--plausibility-limit`` (0: None)."""
    return None if not limit else float(limit)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``process`` options to ``parser``."""
    parser.add_argument('--calibration', required=True, metavar='YAML',
                        help='calibration file from `identify`')
    parser.add_argument('--input', required=True, metavar='FILE',
                        help='marker trial: CSV, C3D or rosbag2 (folder, .db3 or .mcap)')
    parser.add_argument('--output', required=True, metavar='CSV', help='result CSV to write')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 input: the MarkerArray topic (default: the only one)')
    add_label_arguments(parser)
    add_refine_argument(parser)
    add_plausibility_argument(parser)


def load_and_process(calibration_path, input_path, label_map_path: Optional[str] = None,
                     topic: Optional[str] = None, refine_steps: int = DEFAULT_REFINE_STEPS,
                     plausibility_limit: Optional[float] = DEFAULT_PLAUSIBILITY_LIMIT,
                     label_prefix: str = ''):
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
    plausibility_limit : float or None
        ``--plausibility-limit`` (m); 0 or None: no gate.
    label_prefix : str
        ``--label-prefix`` (``hand_kinematics.labels``).

    Returns
    -------
    time : ndarray, shape (N,)
        s.
    markers : ndarray, shape (N, 25, 3)
        m, as read.
    result : HandResult

    """
    cal = load_calibration(calibration_path)
    pipeline = HandPipeline(cal, refine_steps=refine_steps,
                            plausibility_limit=pipeline_limit(plausibility_limit))
    labels = load_label_file(label_map_path) if label_map_path else LabelFile(None)
    # --label-prefix wins; else the file's own (a ROS 2 parameter file may set one).
    prefix = label_prefix or labels.label_prefix or ''
    time, markers = read_markers(input_path, labels.label_map, topic, prefix, labels.index_map)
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

    Only frames in which the CoR's digit is valid count (an implausible digit's gaps are
    evidence against its markers, reported with it, not a fit of the model).

    Returns
    -------
    dict
        ``{cor_name: {'frames': n, 'max_mm': largest gap}}`` for every name of ``CORS``;
        a gap counts above ``subject.GAP_TOLERANCE``.

    """
    gap = result.cor_gap
    if gap is None:
        gap = np.zeros((result.q.shape[0], len(CORS)))
    gap = np.array(gap, dtype=float)
    for c, digit in enumerate(DIGITS):
        slots = [k for k in DIGIT_INDEX[digit].cor_slots if k >= 0]
        gap[np.ix_(~result.digit_valid[:, c], slots)] = np.nan
    gap = np.nan_to_num(gap)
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


def digit_errors(result, valid: bool = True) -> np.ndarray:
    """
    Return the marker errors (N, 25) of the valid digits only, or of the implausible ones.

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``: ``errors`` (N, 25) m, ``digit_valid`` and
        ``implausible`` (N, 5).
    valid : bool
        True: NaN outside the digits valid in each frame (the errors the summary reports);
        False: only the implausible digits' errors (the evidence against them).

    Returns
    -------
    ndarray, shape (N, 25)
        m.

    """
    keep = result.digit_valid if valid else _implausible(result)
    out = np.full(result.errors.shape, np.nan)
    for c, digit in enumerate(DIGITS):
        cols = list(DIGIT_INDEX[digit].needed)
        rows = keep[:, c]
        out[np.ix_(rows, cols)] = result.errors[np.ix_(rows, cols)]
    return out


def _implausible(result) -> np.ndarray:
    flags = getattr(result, 'implausible', None)
    if flags is None:
        return np.zeros(result.digit_valid.shape, dtype=bool)
    return np.asarray(flags, dtype=bool)


class Plausibility(NamedTuple):
    """
    How many frames do not fit the hand (``plausibility``).

    Attributes
    ----------
    judged : int
        Frames in which at least one digit had all its markers and a valid {BH}.
    failed : int
        Of those, frames with at least one implausible digit.
    per_digit : dict
        ``{digit: frames implausible}`` for every digit of ``DIGITS``.
    limit : float or None
        The limit (m); None: no gate.

    """

    judged: int
    failed: int
    per_digit: Dict[str, int]
    limit: Optional[float]

    @property
    def fails(self) -> bool:
        """Return True when most judged frames have an implausible digit."""
        return self.judged > 0 and self.failed > MAX_IMPLAUSIBLE_FRACTION * self.judged

    def message(self) -> str:
        """Return the failure text: ``LABEL_HINT``, the counts and where labels are explained."""
        digits = ', '.join(f'{d} {n}' for d, n in self.per_digit.items() if n)
        limit = f'{1000 * self.limit:g} mm' if self.limit else 'the limit'
        return (f'{LABEL_HINT}: {self.failed} of {self.judged} frames have a digit whose '
                f'marker error or circle gap exceeds {limit} (--plausibility-limit); '
                f'implausible frames per digit: {digits}. Labels resolve by '
                'docs/conventions.md, "Labels" (--label-map, --label-prefix)')


def plausibility(result, limit: Optional[float] = None) -> Plausibility:
    """
    Count the frames whose markers do not fit the hand (``HandResult.implausible``).

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``: ``digit_valid`` and ``implausible`` (N, 5).
    limit : float or None
        The limit the result was gated with (m), for the message.

    """
    implausible = _implausible(result)
    judged = (result.digit_valid | implausible).any(axis=1)
    failed = implausible.any(axis=1)
    return Plausibility(int(judged.sum()), int(failed.sum()),
                        {d: int(implausible[:, c].sum()) for c, d in enumerate(DIGITS)},
                        pipeline_limit(limit))


def summary(result, refine_steps: int = DEFAULT_REFINE_STEPS,
            plausibility_limit: Optional[float] = DEFAULT_PLAUSIBILITY_LIMIT) -> str:
    """
    Format the processing summary.

    The estimate used, frames skipped (missing markers) and implausible (markers that do not
    fit the hand) per digit, the marker error of the valid digits (mm) and the CoRs whose
    circles did not meet.
    """
    n = result.q.shape[0]
    lines = [f'frames: {n}', estimate_line(result.fitted, refine_steps)]
    bh_bad = int((~result.bh_valid).sum())
    if bh_bad:
        lines.append(f'hand base {{BH}}: {bh_bad} frames invalid (BH0/BHx/BHy missing or '
                     'degenerate): every digit skipped there')
    implausible = _implausible(result)
    limit = pipeline_limit(plausibility_limit)
    problems = bool(bh_bad)
    for j, digit in enumerate(DIGITS):
        count = int((result.bh_valid & ~result.digit_valid[:, j] & ~implausible[:, j]).sum())
        if count:
            problems = True
            lines.append(f'{digit}: {count} frames skipped (missing markers)')
        bad = int(implausible[:, j].sum())
        if bad:
            problems = True
            worst = error_stats(1000.0 * digit_errors(result, valid=False)[:, list(
                DIGIT_INDEX[digit].needed)])
            lines.append(f'{digit}: {bad} frames implausible (the markers do not fit the hand: '
                         f'marker error or circle gap > {1000 * limit:g} mm; NaN there; their '
                         f'marker error up to {worst["max"]:.0f} mm)')
    if not problems:
        lines.append('every digit valid in every frame')
    s = error_stats(digit_errors(result) * 1000.0)
    lines.append(f'{marker_error_caption(result.fitted)}: mean {s["mean"]:.3f}, '
                 f'RMS {s["rms"]:.3f}, max {s["max"]:.3f} ({s["n"]} marker samples of the '
                 'valid digits)')
    lines += cor_gap_lines(cor_gaps(result))
    if limit is None:
        lines.append('plausibility gate: off (--plausibility-limit 0)')
    return '\n'.join(lines)


def fail_if_implausible(result, command: str, limit: Optional[float]) -> int:
    """
    Print the label-map message on stderr and return 2 if most frames do not fit the hand.

    Returns
    -------
    int
        0, or ``cli.USER_ERROR`` (2).

    """
    verdict = plausibility(result, limit)
    if not verdict.fails:
        return 0
    print(f'{PROG} {command}: error: {verdict.message()}', file=sys.stderr)
    return USER_ERROR


def run(args: argparse.Namespace) -> int:
    """
    Process, write the result CSV and print the summary.

    Returns 0, or 2 when most frames do not fit the hand (the CSV is written first).
    """
    time, _, result = load_and_process(args.calibration, args.input, args.label_map,
                                       args.topic, args.refine_steps, args.plausibility_limit,
                                       args.label_prefix)
    write_result_csv(args.output, time, result)
    print(summary(result, args.refine_steps, args.plausibility_limit))
    print(f'result: {args.output}')
    return fail_if_implausible(result, 'process', args.plausibility_limit)
