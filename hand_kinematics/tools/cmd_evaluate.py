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
``hand_kinematics_tool evaluate``: accuracy tables (paper Figure 7), optionally vs truth.

``--plausibility-limit``, ``--label-map`` and ``--label-prefix`` are ``process``'s: the marker
error tables hold the valid digits only, the implausible frames are counted per digit, and
when most frames do not fit the hand the tables (and ``--json``) are still written, then the
tool says so and exits with status 2.
"""

import argparse
import json
from typing import Optional

from hand_kinematics.io.markers_csv import atomic_write_text
from hand_kinematics.io.results_csv import read_truth_csv
from hand_kinematics.model.names import CORS, JOINTS, landmark_index
from hand_kinematics.pipeline import RECONSTRUCTED
from hand_kinematics.tools import error_stats, text_table
from hand_kinematics.tools.cmd_process import (
    add_label_arguments, add_plausibility_argument, add_refine_argument, cor_gap_lines,
    cor_gaps, DEFAULT_PLAUSIBILITY_LIMIT, DEFAULT_REFINE_STEPS, digit_errors, estimate_line,
    fail_if_implausible, load_and_process, marker_error_caption, plausibility)
import numpy as np

HELP = 'per-marker reconstruction error (mm) and, with --truth, CoR and joint angle errors'

#: Largest time difference (s) between a trial and its truth file for the same sample.
TIME_TOLERANCE = 1e-6


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``evaluate`` options to ``parser``."""
    parser.add_argument('--calibration', required=True, metavar='YAML',
                        help='calibration file from `identify`')
    parser.add_argument('--input', required=True, metavar='FILE',
                        help='marker trial: CSV, C3D or rosbag2 (folder, .db3 or .mcap)')
    parser.add_argument('--truth', metavar='CSV',
                        help='truth CSV from `simulate --truth` (same frames as --input)')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 input: the MarkerArray topic (default: the only one)')
    add_label_arguments(parser)
    parser.add_argument('--json', metavar='JSON', help='also write the tables as JSON')
    add_refine_argument(parser)
    add_plausibility_argument(parser)


def _rows(names, stats):
    return [[name, s['mean'], s['rms'], s['max'], s['n']] for name, s in zip(names, stats)]


def _jsonable(stats_by_name, unit):
    out = {}
    for name, s in stats_by_name.items():
        out[name] = {f'{k}_{unit}': (None if not np.isfinite(v) else v)
                     for k, v in s.items() if k != 'n'}
        out[name]['n'] = s['n']
    return out


def evaluate(time, result, truth=None, refine_steps: int = DEFAULT_REFINE_STEPS,
             plausibility_limit: Optional[float] = DEFAULT_PLAUSIBILITY_LIMIT) -> dict:
    """
    Return the error statistics: ``{'markers', 'cors', 'joints'}`` of ``{name: stats}``.

    Markers and CoRs in mm, joints in degrees (absolute error); ``'overall'`` entries pool
    every sample; the marker errors are those of the valid digits (implausible ones left
    out). ``cors`` and ``joints`` only with ``truth`` (from ``read_truth_csv``).
    Also ``'estimate'`` (``{'refine_steps', 'fitted'}``: with ``fitted`` the marker error is
    a fitted residual, not the independent validation), ``'cor_gaps'``
    (``cmd_process.cor_gaps``) and ``'plausibility'`` (``{'limit_mm'`` (None: off),
    ``'judged_frames', 'implausible_frames', 'implausible_per_digit', 'fails'}``, from
    ``cmd_process.plausibility``). ``refine_steps`` and ``plausibility_limit`` (m) are those
    ``result`` was processed with.
    """
    verdict = plausibility(result, plausibility_limit)
    err_mm = digit_errors(result) * 1000.0
    markers = {label: error_stats(err_mm[:, landmark_index(label)]) for label in RECONSTRUCTED}
    markers['overall'] = error_stats(err_mm[:, [landmark_index(m) for m in RECONSTRUCTED]])
    out = {'frames': int(len(time)), 'markers': markers,
           'estimate': {'refine_steps': int(refine_steps) if result.fitted else 0,
                        'fitted': bool(result.fitted)},
           'cor_gaps': cor_gaps(result),
           'plausibility': {
               'limit_mm': None if verdict.limit is None else 1000.0 * verdict.limit,
               'judged_frames': verdict.judged, 'implausible_frames': verdict.failed,
               'implausible_per_digit': dict(verdict.per_digit), 'fails': verdict.fails}}
    if truth is None:
        return out
    if len(truth['time']) != len(time):
        raise ValueError(f'truth: {len(truth["time"])} frames, but the trial has {len(time)}')
    if len(time) and np.max(np.abs(truth['time'] - time)) > TIME_TOLERANCE:
        raise ValueError("truth: its time column does not match the trial's")
    cor_mm = np.linalg.norm(result.cors - truth['cors'], axis=-1) * 1000.0
    cors = {c: error_stats(cor_mm[:, i]) for i, c in enumerate(CORS)}
    cors['overall'] = error_stats(cor_mm)
    q_deg = np.degrees(np.abs(result.q - truth['q']))
    joints = {j: error_stats(q_deg[:, i]) for i, j in enumerate(JOINTS)}
    joints['overall'] = error_stats(q_deg)
    out['cors'] = cors
    out['joints'] = joints
    return out


def report(stats: dict) -> str:
    """Return the text tables of ``evaluate``'s statistics."""
    estimate = stats['estimate']
    parts = [f'frames: {stats["frames"]}',
             estimate_line(estimate['fitted'], estimate['refine_steps'])]
    parts += cor_gap_lines(stats['cor_gaps'])
    gate = stats.get('plausibility')
    if gate is not None:
        if gate['limit_mm'] is None:
            parts.append('plausibility gate: off (--plausibility-limit 0)')
        for digit, count in gate['implausible_per_digit'].items():
            if count:
                parts.append(f'{digit}: {count} frames implausible (the markers do not fit the '
                             f'hand: marker error or circle gap > {gate["limit_mm"]:g} mm; left '
                             'out of the tables)')
    parts += ['', f'{marker_error_caption(estimate["fitted"])}:',
              text_table(['marker', 'mean', 'RMS', 'max', 'n'],
                         _rows(list(stats['markers']), stats['markers'].values()))]
    if 'cors' in stats:
        parts += ['', 'CoR error vs truth (mm):',
                  text_table(['CoR', 'mean', 'RMS', 'max', 'n'],
                             _rows(list(stats['cors']), stats['cors'].values()))]
        parts += ['', 'joint angle error vs truth (deg, absolute):',
                  text_table(['joint', 'mean', 'RMS', 'max', 'n'],
                             _rows(list(stats['joints']), stats['joints'].values()))]
    return '\n'.join(parts)


def run(args: argparse.Namespace) -> int:
    """
    Process the trial, print the tables and optionally write them as JSON.

    Returns 0, or 2 when most frames do not fit the hand (the tables are written first).
    """
    truth = read_truth_csv(args.truth) if args.truth else None
    time, _, result = load_and_process(args.calibration, args.input, args.label_map,
                                       args.topic, args.refine_steps, args.plausibility_limit,
                                       args.label_prefix)
    stats = evaluate(time, result, truth, args.refine_steps, args.plausibility_limit)
    print(report(stats))
    if args.json:
        doc = {'frames': stats['frames'], 'estimate': dict(stats['estimate']),
               'markers': _jsonable(stats['markers'], 'mm'),
               'cor_gaps': stats['cor_gaps'], 'plausibility': stats['plausibility']}
        if 'cors' in stats:
            doc['cors'] = _jsonable(stats['cors'], 'mm')
            doc['joints'] = _jsonable(stats['joints'], 'deg')
        atomic_write_text(args.json, json.dumps(doc, indent=2) + '\n')
        print(f'json: {args.json}')
    return fail_if_implausible(result, 'evaluate', args.plausibility_limit)
