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

``--bag OUT`` also writes the rosbag2 bag of what the live node would have published for the
trial (``joint_states``, ``/tf``, ``/tf_static``, ``~/markers_estimated``, with its names,
frames and the incoming marker stamps; ``hand_kinematics.io.bag_writer``): ``ros2 bag play
OUT`` then drives rviz and robot_state_publisher as the node does. ``--bag-storage`` sqlite3
(default) or mcap (the default for a name ending in ``.mcap``). An existing bag is refused.

A folder of trials (``--input`` a folder that is not itself a rosbag2: its CSV, C3D, ``.db3``
and ``.mcap`` files and rosbag2 sub-folders) is processed in ``--jobs`` worker processes,
each trial to ``<--output folder>/<trial>.csv`` (and ``<--bag folder>/<trial>``), and ends
with a summary table (frames, valid fraction per digit, marker error median and 95th
percentile), printed and written to ``<--output folder>/summary.csv``. Every trial must be
of the calibration's hand: a trial of the other hand, with another palm, or whose markers
mostly do not fit (``--plausibility-limit``) stops the run with one line naming them, and
nothing is written (the outputs wait in a hidden staging folder until every trial passed).
"""

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import contextlib
from dataclasses import dataclass
import math
import os
from pathlib import Path
import secrets
import shutil
import sys
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from hand_kinematics.calibration import Calibration, load_calibration
from hand_kinematics.io import LabelFile, load_label_file, MARKER_FORMATS, read_markers
from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.io.bag_writer import (
    BagSettings, check_new_bag, DEFAULT_ESTIMATED_RATE, marker_stamps, storage_for, STORAGES,
    write_result_bag)
from hand_kinematics.io.opensim_files import JointMotion, MarkerTrajectories, mot_text
from hand_kinematics.io.opensim_files import trc_text
from hand_kinematics.io.results_csv import write_result_csv
from hand_kinematics.model.names import CORS, DIGITS
from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline, HandResult, PLAUSIBILITY_LIMIT
from hand_kinematics.protocol import hand_problem
from hand_kinematics.published import (
    active_prefix, DEFAULT_FRAME, marker_error_kind, node_topics)
from hand_kinematics.refinement import DEFAULT_ITERATIONS
from hand_kinematics.subject import GAP_TOLERANCE
from hand_kinematics.tools import error_stats, text_table
from hand_kinematics.tools.cli import PROG, USER_ERROR
from hand_kinematics.tools.progress import progress_bar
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
#: Output formats of ``--format``: the result CSV, and OpenSim's marker (``.trc``) and motion
#: (``.mot``) files (docs/opensim.md). Each is written beside ``--output``, with its extension.
FORMATS = ('csv', 'trc', 'mot')
#: A trial is processed in chunks of this many frames (the progress bar's steps).
PROCESS_CHUNK = 8192
#: Default of ``--jobs``: worker processes for a folder of trials.
DEFAULT_JOBS = min(2, os.cpu_count() or 1)
#: The summary table of a folder of trials, in its ``--output`` folder.
SUMMARY_NAME = 'summary.csv'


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


def _jobs(text):
    """``argparse`` type of ``--jobs``: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected an integer >= 1, got {text!r}')
    return value


def _rate(text):
    """``argparse`` type of ``--markers-estimated-rate``: a finite rate >= 0 (Hz)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f'expected a rate in Hz >= 0 (0: none), got {text!r}')
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``process`` options to ``parser``."""
    parser.add_argument('--calibration', required=True, metavar='YAML',
                        help='calibration file from `identify`')
    parser.add_argument('--input', required=True, metavar='FILE',
                        help='marker trial: CSV, C3D or rosbag2 (folder, .db3 or .mcap); or a '
                             'folder of trials, processed in parallel (--jobs)')
    parser.add_argument('--output', required=True, metavar='CSV',
                        help='result CSV to write; for a folder of trials, the folder of the '
                             f'result CSVs (<trial>.csv) and of {SUMMARY_NAME}')
    parser.add_argument('--format', choices=FORMATS, nargs='+', default=[FORMATS[0]],
                        metavar='FORMAT',
                        help='one or more of: csv (the result), trc (the input markers, for '
                             'OpenSim, mm), mot (the joint angles and the free base, for '
                             'OpenSim, deg); each is written beside --output with its own '
                             'extension (trial.csv, trial.trc, trial.mot; default csv)')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 input: the MarkerArray topic (default: the only one)')
    add_label_arguments(parser)
    add_refine_argument(parser)
    add_plausibility_argument(parser)
    bag = parser.add_argument_group(
        'rosbag2 output', 'what the live node would publish, for `ros2 bag play`')
    bag.add_argument('--bag', metavar='OUT',
                     help='also write a rosbag2 bag (a new folder; an existing one is refused) '
                          'of joint_states, /tf, /tf_static and ~/markers_estimated, stamped '
                          'with the marker stamps; for a folder of trials, the folder of the '
                          'bags (<trial>)')
    bag.add_argument('--bag-storage', choices=STORAGES, default=None,
                     help=f'storage of --bag (default {STORAGES[0]}, or mcap for a name '
                          'ending in .mcap)')
    bag.add_argument('--prefix', default='', metavar='TEXT',
                     help="joint/TF prefix, as the node's prefix (default rh_ / lh_ by the "
                          "calibration's side)")
    bag.add_argument('--frame-id', default=DEFAULT_FRAME, metavar='FRAME',
                     help='marker frame (TF parent) of inputs that name none, CSV and C3D '
                          '(default %(default)s, as the node); a rosbag2 input has its own')
    bag.add_argument('--namespace', default='/', metavar='NS',
                     help="the node's namespace the topics are resolved in (default /)")
    bag.add_argument('--markers-estimated-rate', type=_rate, default=DEFAULT_ESTIMATED_RATE,
                     metavar='HZ',
                     help='largest rate of ~/markers_estimated in marker time (default '
                          f'{DEFAULT_ESTIMATED_RATE:g} Hz, as the node; 0: not written)')
    parser.add_argument('--jobs', type=_jobs, default=DEFAULT_JOBS, metavar='N',
                        help='worker processes for a folder of trials (default '
                             f'{DEFAULT_JOBS}: min(2, cores))')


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
    trial = load_trial(calibration_path, input_path, label_map_path, topic, refine_steps,
                       plausibility_limit, label_prefix)
    return trial.time, trial.markers, trial.result


class LoadedTrial(NamedTuple):
    """
    A processed trial (:func:`load_trial`).

    Attributes
    ----------
    calibration : Calibration
    time : ndarray, shape (N,)
        s.
    markers : ndarray, shape (N, 25, 3)
        m, as read.
    result : HandResult

    """

    calibration: Calibration
    time: np.ndarray
    markers: np.ndarray
    result: HandResult


def load_trial(calibration_path, input_path, label_map_path: Optional[str] = None,
               topic: Optional[str] = None, refine_steps: int = DEFAULT_REFINE_STEPS,
               plausibility_limit: Optional[float] = DEFAULT_PLAUSIBILITY_LIMIT,
               label_prefix: str = '', show_progress: Optional[bool] = None) -> LoadedTrial:
    """
    Load a calibration and a trial and process it (:func:`load_and_process`, with the model).

    ``show_progress``: as :func:`process_frames`.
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
    return LoadedTrial(cal, time, markers, process_frames(pipeline, markers, show_progress))


def process_frames(pipeline: HandPipeline, markers: np.ndarray,
                   show_progress: Optional[bool] = None) -> HandResult:
    """
    Process a trial in chunks of ``PROCESS_CHUNK`` frames, with a progress bar on a terminal.

    Frames are processed independently, so the result is ``pipeline.process(markers)``.

    Parameters
    ----------
    pipeline : HandPipeline
        The calibration's pipeline.
    markers : ndarray, shape (N, 25, 3)
        m.
    show_progress : bool, optional
        False: no bar; None: a bar when stderr is a terminal and N > ``PROCESS_CHUNK``.

    """
    n = len(markers)
    if n <= PROCESS_CHUNK:
        return pipeline.process(markers)
    # Each chunk is written into its frames of one result: no parts to concatenate.
    result = HandResult.empty(n)
    with progress_bar(n, 'process', 'frame', show_progress) as bar:
        for start in range(0, n, PROCESS_CHUNK):
            stop = min(n, start + PROCESS_CHUNK)
            result.fitted = pipeline.process(markers[start:stop],
                                             out=result.frames(start, stop)).fitted
            bar.update(stop - start)
    return result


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


# ------------------------------------------------------------------------------- one trial

@dataclass(frozen=True)
class TrialOptions:
    """
    The ``process`` options of a trial (picklable: sent to the worker processes).

    Attributes
    ----------
    calibration : str
        The calibration file.
    label_map, label_prefix, topic : str or None
        As ``--label-map``, ``--label-prefix``, ``--topic``.
    refine_steps : int
    plausibility_limit : float
        m; 0: no gate.
    bag_storage : str or None
        ``--bag-storage`` (None: by the bag's name).
    prefix, frame_id, namespace : str
        ``--prefix``, ``--frame-id``, ``--namespace`` of the bag.
    markers_estimated_rate : float
        Hz; 0: none.
    formats : tuple of str
        ``--format``: which of ``FORMATS`` to write.

    """

    calibration: str
    label_map: Optional[str] = None
    label_prefix: str = ''
    topic: Optional[str] = None
    refine_steps: int = DEFAULT_REFINE_STEPS
    plausibility_limit: float = DEFAULT_PLAUSIBILITY_LIMIT
    bag_storage: Optional[str] = None
    prefix: str = ''
    frame_id: str = DEFAULT_FRAME
    namespace: str = '/'
    markers_estimated_rate: float = DEFAULT_ESTIMATED_RATE
    formats: Tuple[str, ...] = ('csv',)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> 'TrialOptions':
        """Return the options of the parsed ``process`` arguments."""
        return cls(str(args.calibration), args.label_map, args.label_prefix, args.topic,
                   args.refine_steps, args.plausibility_limit, args.bag_storage, args.prefix,
                   args.frame_id, args.namespace, args.markers_estimated_rate,
                   tuple(dict.fromkeys(args.format)))


class TrialJob(NamedTuple):
    """
    One trial to process: where it is and where its outputs go.

    Attributes
    ----------
    name : str
        The trial's name (its file name without the extension).
    path : str
        The trial.
    output : str
        The result to write: the CSV, and the other ``options.formats`` beside it
        (:func:`format_paths`).
    bag : str or None
        The bag to write (None: none).
    options : TrialOptions
    show_progress : bool or None
        None: bars on a terminal; False: none (worker processes).
    check_hand : bool
        Refuse, before writing anything, a trial that does not fit the calibration: the
        other hand, another palm, most frames implausible (a folder of trials).
    check_side : bool
        Refuse, before writing anything, a trial of the other hand (one trial: another palm
        or implausible frames are reported, not refused).

    """

    name: str
    path: str
    output: str
    bag: Optional[str]
    options: TrialOptions
    show_progress: Optional[bool] = None
    check_hand: bool = False
    check_side: bool = False


class TrialSummary(NamedTuple):
    """
    What one processed trial was (a row of the summary table).

    Attributes
    ----------
    name : str
    frames : int
    valid : tuple of float
        Fraction of the frames in which each digit (``DIGITS`` order) is valid.
    error_median, error_p95 : float
        Median and 95th percentile of the marker error of the valid digits (m; NaN: none).
    problem : str or None
        Why the trial does not fit the calibration (the other hand, another palm, most
        frames implausible); None when it fits. Nothing is written for such a trial.
    output, bag : str or None
        What was written.

    """

    name: str
    frames: int
    valid: Tuple[float, ...]
    error_median: float
    error_p95: float
    problem: Optional[str]
    output: Optional[str]
    bag: Optional[str]


def trial_summary(name: str, result: HandResult, problem: Optional[str] = None,
                  output: Optional[str] = None, bag: Optional[str] = None) -> TrialSummary:
    """Return the summary row of a processed trial."""
    errors = digit_errors(result)
    finite = errors[np.isfinite(errors)]
    median, p95 = ((float(np.median(finite)), float(np.percentile(finite, 95)))
                   if len(finite) else (math.nan, math.nan))
    valid = tuple(float(v) for v in np.asarray(result.digit_valid, dtype=float).mean(axis=0))
    return TrialSummary(name, int(result.q.shape[0]), valid, median, p95, problem, output, bag)


class TrialOutcome(NamedTuple):
    """
    What :func:`process_trial` returns.

    Attributes
    ----------
    summary : TrialSummary
    report : str
        The processing report (``summary``; empty when nothing was written).
    verdict : Plausibility
        How many frames do not fit the hand.

    """

    summary: TrialSummary
    report: str
    verdict: Plausibility


def process_trial(job: TrialJob) -> TrialOutcome:
    """
    Process one trial and write its result CSV (and bag); the work of one worker.

    With ``job.check_hand`` a trial that does not fit the calibration (the other hand, another
    palm, most frames implausible), with ``job.check_side`` a trial of the other hand, is not
    written: its summary's ``problem`` says why.
    """
    opt = job.options
    cal, time, markers, result = load_trial(
        opt.calibration, job.path, opt.label_map, opt.topic, opt.refine_steps,
        opt.plausibility_limit, opt.label_prefix, job.show_progress)
    verdict = plausibility(result, opt.plausibility_limit)
    if job.check_hand or job.check_side:
        problem = hand_problem(job.name, markers, result, cal.palm_template, cal.side)
        if job.check_hand:
            text = (problem.message if problem is not None
                    else f'{job.name}: {verdict.message()}' if verdict.fails else None)
        else:
            text = (problem.message if problem is not None and problem.kind == 'other hand'
                    else None)
        if text is not None:
            return TrialOutcome(trial_summary(job.name, result, text), '', verdict)
    write_formats(format_paths(job.output, opt.formats), time, markers, result, cal,
                  opt.prefix)
    if job.bag:
        stamps, frame_id = marker_stamps(job.path, time, opt.topic)
        settings = BagSettings(
            prefix=active_prefix(opt.prefix, cal.side), frame_id=frame_id or opt.frame_id,
            error_kind=marker_error_kind(opt.refine_steps),
            storage=storage_for(job.bag, opt.bag_storage),
            markers_estimated_rate=opt.markers_estimated_rate, namespace=opt.namespace)
        with progress_bar(len(time), 'bag', 'frame', job.show_progress) as bar:
            write_result_bag(job.bag, stamps, markers, result, cal, settings, bar.update)
    return TrialOutcome(trial_summary(job.name, result, None, job.output, job.bag),
                        summary(result, opt.refine_steps, opt.plausibility_limit), verdict)


def format_paths(output: str, formats: Sequence[str]) -> Dict[str, str]:
    """
    Return ``{format: file}``: ``output`` with each format's extension (``FORMATS``).

    ``trial.csv`` with ``('csv', 'mot')`` gives ``trial.csv`` and ``trial.mot``; an output
    without one of the extensions keeps its name and gets each extension added.
    """
    stem, ext = os.path.splitext(os.fspath(output))
    if ext.lower().lstrip('.') not in FORMATS:
        stem = os.fspath(output)
    return {f: f'{stem}.{f}' for f in formats}


def write_formats(paths: Dict[str, str], time: np.ndarray, markers: np.ndarray,
                  result: HandResult, cal, prefix: str = '') -> None:
    """
    Write a processed trial in each format of ``paths`` (``format_paths``), atomically.

    ``csv``: the result CSV; ``trc``: the input markers (mm) as OpenSim reads them; ``mot``:
    the joint angles (deg) and the free base's six coordinates, named as the ``.osim`` of
    ``hand_kinematics_tool opensim`` with the same ``prefix`` (frames with an unknown angle
    left out: OpenSim cannot read NaN). The OpenSim documents are made before anything is
    written, so that one that cannot be made leaves every file as it was.
    """
    texts = {}
    if 'trc' in paths:
        texts['trc'] = trc_text(MarkerTrajectories(time, markers), 'mm',
                                os.path.basename(paths['trc']))
    if 'mot' in paths:
        texts['mot'], dropped = mot_text(JointMotion(time, result.q, bh2w=result.bh2w,
                                                     side=cal.side, prefix=prefix or None))
        if dropped:
            print(f'{PROG} process: warning: {paths["mot"]}: {dropped} of {len(time)} frames '
                  'left out (an angle unknown there; OpenSim cannot read NaN)', file=sys.stderr)
    if 'csv' in paths:
        write_result_csv(paths['csv'], time, result)
    for fmt, text in texts.items():
        atomic_write_text(paths[fmt], text)


# ------------------------------------------------------------------------------- a folder

def check_bag_options(args: argparse.Namespace) -> None:
    """
    Refuse bad ``--bag-storage``, ``--namespace`` and ``--prefix`` before any work.

    Raises
    ------
    ValueError
        Naming the option.

    """
    storage_for(args.bag or '', args.bag_storage)
    try:
        node_topics(args.namespace)
    except ValueError as exc:
        raise ValueError(f'--namespace: {exc}') from None
    if args.prefix and not all(c.isalnum() or c in '_/' for c in args.prefix):
        raise ValueError("--prefix: letters, digits, _ and / only (as the node's prefix), "
                         f'got {args.prefix!r}')


def is_trial_folder(path) -> bool:
    """Return True if ``path`` is a folder of trials (a folder that is not a rosbag2)."""
    return os.path.isdir(path) and not os.path.isfile(os.path.join(path, 'metadata.yaml'))


def trial_files(folder) -> List[Path]:
    """
    Return the trials of a folder, sorted by name.

    A trial is a CSV, C3D, ``.db3`` or ``.mcap`` file, or a rosbag2 sub-folder (with a
    ``metadata.yaml``); hidden names (``.``) and anything else are skipped.

    Raises
    ------
    ValueError
        If the folder has no trial, or two trials have one name (``a.csv`` and ``a.c3d``:
        both would write ``a.csv``).

    """
    folder = Path(folder)
    trials = []
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith('.'):
            continue
        if entry.is_dir() and (entry / 'metadata.yaml').is_file():
            trials.append(entry)
        elif entry.is_file() and entry.suffix.lower() in MARKER_FORMATS:
            trials.append(entry)
    if not trials:
        raise ValueError(f'{folder}: no trials in the folder (CSV, C3D, .db3, .mcap files or '
                         'rosbag2 folders)')
    names: Dict[str, List[str]] = {}
    for t in trials:
        names.setdefault(trial_name(t), []).append(t.name)
    clash = {k: v for k, v in names.items() if len(v) > 1}
    if clash:
        raise ValueError(f'{folder}: trials with the same name would write the same outputs: '
                         + '; '.join(', '.join(v) for v in clash.values()))
    return trials


def trial_name(path: Path) -> str:
    """Return a trial's name: its file name without the extension (a bag: its folder)."""
    return path.name if path.is_dir() else path.stem


SUMMARY_COLUMNS = (['trial', 'frames'] + [f'valid_{d}' for d in DIGITS]
                   + ['error_median_mm', 'error_p95_mm', 'result', 'bag'])


def summary_table(rows: Sequence[TrialSummary]) -> str:
    """Return the summary table of a folder of trials (valid %, marker error in mm)."""
    def fixed(value, digits):
        return f'{value:.{digits}f}' if math.isfinite(value) else '-'

    return text_table(
        ['trial', 'frames'] + [f'{d} %' for d in DIGITS]
        + ['error median (mm)', 'error p95 (mm)'],
        [[r.name, r.frames] + [fixed(100.0 * v, 1) for v in r.valid]
         + [fixed(1000.0 * r.error_median, 2), fixed(1000.0 * r.error_p95, 2)] for r in rows])


def summary_csv(rows: Sequence[TrialSummary]) -> str:
    """Return ``summary.csv``: one row per trial (valid fractions 0-1, errors in mm)."""
    def number(v):
        return '' if not math.isfinite(v) else f'{v:.6g}'

    lines = [','.join(SUMMARY_COLUMNS)]
    for r in rows:
        cells = [r.name, str(r.frames)] + [number(v) for v in r.valid] + [
            number(1000.0 * r.error_median), number(1000.0 * r.error_p95),
            os.path.basename(r.output or ''), os.path.basename(r.bag or '')]
        lines.append(','.join(cells))
    return '\n'.join(lines) + '\n'


def _staging(folder: Path) -> Path:
    """Create and return a hidden staging folder in ``folder``."""
    path = folder / f'.process.{os.getpid()}.{secrets.token_hex(4)}.tmp'
    os.mkdir(path)
    return path


def _worker_context():
    """
    Return the multiprocessing context of the workers: forkserver (else spawn), never fork.

    The tool's own process has run the compiled kernel, whose OpenMP threads make a plain
    fork unsafe (GNU OpenMP terminates the child). The fork server is a fresh process that
    has imported this module, and forks the workers from there.
    """
    import multiprocessing
    methods = multiprocessing.get_all_start_methods()
    if 'forkserver' in methods:
        context = multiprocessing.get_context('forkserver')
        context.set_forkserver_preload([__name__])
        return context
    return multiprocessing.get_context('spawn')


def _worker_init() -> None:
    """Give each worker one kernel thread (the workers share the cores)."""
    try:
        import numba
        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover - numba absent or limited
        pass


def _run_jobs(jobs: Sequence[TrialJob], workers: int) -> List[TrialSummary]:
    """Run ``process_trial`` on every job (in ``workers`` processes); return the summaries."""
    done: Dict[str, TrialSummary] = {}
    with progress_bar(len(jobs), 'trials', 'trial') as bar:
        if workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                done[job.name] = process_trial(job).summary
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                     mp_context=_worker_context(),
                                     initializer=_worker_init) as pool:
                futures = {pool.submit(process_trial, job): job for job in jobs}
                try:
                    for future in as_completed(futures):
                        done[futures[future].name] = future.result().summary
                        bar.update(1)
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
    return [done[job.name] for job in jobs]


def run_folder(args: argparse.Namespace) -> int:
    """
    Process every trial of a folder in parallel; print and write the summary table.

    Nothing is written unless every trial fits the calibration: the outputs are written in
    staging folders and moved into place at the end.

    Raises
    ------
    ValueError
        A trial that does not fit (the other hand, another palm, most frames implausible),
        an unreadable trial, an output folder that is the input folder, an existing bag.

    """
    folder = Path(args.input)
    trials = trial_files(folder)
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f'{out_dir}: for a folder of trials --output is a folder, and this '
                         'is a file')
    if out_dir.exists() and out_dir.resolve() == folder.resolve():
        raise ValueError(f'{out_dir}: --output is the input folder; the results would replace '
                         'the trials')
    bag_dir = Path(args.bag) if args.bag else None
    names = [trial_name(t) for t in trials]
    check_bag_options(args)
    if bag_dir is not None:
        if bag_dir.exists() and not bag_dir.is_dir():
            raise ValueError(f'{bag_dir}: for a folder of trials --bag is a folder, and this '
                             'is a file')
        storage_for(bag_dir, args.bag_storage)
        if bag_dir.exists():
            for name in names:
                check_new_bag(bag_dir / name)
    load_calibration(args.calibration)  # a bad calibration fails here, not in each worker
    made = [p for p in (out_dir, bag_dir) if p is not None and not p.exists()]
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = _staging(out_dir)
    bag_stage = None
    final = None
    try:
        if bag_dir is not None:
            bag_dir.mkdir(parents=True, exist_ok=True)
            bag_stage = _staging(bag_dir)
        options = TrialOptions.from_args(args)
        jobs = [TrialJob(name, str(t), str(stage / f'{name}.csv'),
                         str(bag_stage / name) if bag_stage is not None else None, options,
                         False, True) for name, t in zip(names, trials)]
        rows = _run_jobs(jobs, args.jobs)
        bad = [r for r in rows if r.problem]
        if bad:
            cal = load_calibration(args.calibration)
            raise ValueError(
                f'{folder}: {len(bad)} of {len(rows)} trials do not fit the calibration '
                f'({cal.side} hand, {args.calibration}), nothing was written: '
                + '; '.join(r.problem for r in bad)
                + '; process each hand (subject) with its own calibration')
        final = []
        formats = options.formats
        for r in rows:
            staged = format_paths(r.output, formats)
            placed = format_paths(str(out_dir / f'{r.name}.csv'), formats)
            for fmt in formats:
                os.replace(staged[fmt], placed[fmt])
            output = placed[formats[0]]
            bag = None
            if r.bag:
                bag = str(bag_dir / r.name)
                check_new_bag(bag)
                os.rename(r.bag, bag)
            final.append(r._replace(output=output, bag=bag))
        atomic_write_text(out_dir / SUMMARY_NAME, summary_csv(final))
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if bag_stage is not None:
            shutil.rmtree(bag_stage, ignore_errors=True)
        if final is None:  # failed: the folders this run made go too
            for folder_made in reversed(made):
                with contextlib.suppress(OSError):
                    folder_made.rmdir()
    print(summary_table(final))
    print(f'results: {out_dir} ({len(final)} trials); summary: {out_dir / SUMMARY_NAME}'
          + (f'; bags: {bag_dir}' if bag_dir is not None else ''))
    return 0


def other_hand_error(problem: str, calibration, side: str) -> str:
    """Return the one-line error for a trial (``problem`` names it) of the other hand."""
    return (f'{problem}; the calibration {calibration} is of a {side} hand, nothing was '
            'written: process each hand with its own calibration')


def run(args: argparse.Namespace) -> int:
    """
    Process, write the result CSV (and the bag) and print the summary.

    A folder of trials: :func:`run_folder`. Returns 0, or 2 when most frames do not fit the
    hand (the CSV and bag are written first).

    Raises
    ------
    ValueError
        A trial of the other hand than the calibration's (nothing is written).

    """
    if is_trial_folder(args.input):
        return run_folder(args)
    if args.bag:
        check_bag_options(args)
        check_new_bag(args.bag)  # refused before any work
    job = TrialJob(str(args.input), str(args.input), str(args.output), args.bag,
                   TrialOptions.from_args(args), check_side=True)
    outcome = process_trial(job)
    if outcome.summary.problem:
        cal = load_calibration(args.calibration)
        raise ValueError(other_hand_error(outcome.summary.problem, args.calibration, cal.side))
    print(outcome.report)
    for fmt, path in format_paths(args.output, job.options.formats).items():
        print(f'{"result" if fmt == "csv" else fmt}: {path}')
    if args.bag:
        print(f'bag: {args.bag}')
    if outcome.verdict.fails:
        print(f'{PROG} process: error: {outcome.verdict.message()}', file=sys.stderr)
        return USER_ERROR
    return 0
