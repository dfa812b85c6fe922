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
``hand_kinematics_tool report``: self-contained HTML pages of a calibration and its trials.

Examples::

    hand_kinematics_tool report --calibration subject.yaml --output report/
    hand_kinematics_tool report --calibration subject.yaml \
        --dynamic MCP.csv CURL.csv SPREAD.csv THUMB.csv --trial d2.csv --output report/
    hand_kinematics_tool report --calibration subject.yaml --result result.csv -o report/

Pages (``docs/report.md``), in ``--output`` (created if needed):

- ``calibration-<name>.html``, always: the identification with every parameter and its
  standard deviation; with ``--dynamic`` (the trials the calibration was identified from)
  also their joint angles, marker errors, q-Q regression and protocol coverage;
- ``trial-<name>.html`` for every ``--trial`` (a marker trial: CSV, C3D or rosbag2,
  processed here with the calibration, as ``process`` does);
- ``result-<name>.html`` for every ``--result`` (a result CSV of ``process``: it has no
  surface angles, so its page has no q-Q plot).

Every input is read and every page built before anything is written; each page is then
written atomically. A bad input (a corrupt calibration, an unreadable trial, a trial of the
other hand, markers that do not fit the hand, two inputs with the same page name) is a
one-line error with status 2, and no page, old or new, is touched.
"""

import argparse
import os
import re
from typing import List, NamedTuple

HELP = 'write self-contained HTML report pages of a calibration and its trials'

#: Characters kept in a page name (others become ``_``).
_NAME_CHARS = re.compile(r'[^A-Za-z0-9._-]+')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``report`` options to ``parser``."""
    from hand_kinematics.tools.cmd_process import (
        add_label_arguments, add_plausibility_argument, add_refine_argument)
    parser.add_argument('--calibration', required=True, metavar='YAML',
                        help='calibration file from `identify`')
    parser.add_argument('--dynamic', nargs='+', default=[], metavar='TRIAL',
                        help="the calibration's dynamic trials (CSV, C3D or rosbag2): its page "
                             'then shows their angles, marker errors, q-Q regression and '
                             'protocol coverage')
    parser.add_argument('--trial', nargs='+', default=[], metavar='TRIAL',
                        help='marker trials (CSV, C3D or rosbag2) to process with the '
                             'calibration: one page each')
    parser.add_argument('--result', nargs='+', default=[], metavar='RESULT.csv',
                        help='result CSVs of `process`: one page each (no q-Q plot: a result '
                             'CSV has no surface angles)')
    parser.add_argument('--output', '-o', required=True, metavar='DIR',
                        help='folder to write the pages into (created if needed)')
    parser.add_argument('--topic', metavar='NAME',
                        help='rosbag2 inputs: the MarkerArray topic (default: the only one)')
    add_label_arguments(parser)
    add_refine_argument(parser)
    add_plausibility_argument(parser)


class Page(NamedTuple):
    """One page to write: its file name in the output folder and its HTML text."""

    filename: str
    text: str


def page_name(kind: str, path: str) -> str:
    """Return ``<kind>-<file name without extension>.html`` for an input path."""
    base = os.path.basename(os.path.normpath(os.fspath(path)))
    stem, ext = os.path.splitext(base)
    if ext.lower() not in ('.csv', '.c3d', '.db3', '.mcap', '.yaml', '.yml'):
        stem = base
    return f'{kind}-{_NAME_CHARS.sub("_", stem) or "input"}.html'


def _check_names(inputs) -> None:
    """Raise ``ValueError`` if two inputs would write the same page."""
    seen = {}
    for kind, path in inputs:
        name = page_name(kind, path)
        if name in seen:
            raise ValueError(f'{seen[name]} and {path} would both be written as {name}; '
                             'rename one of them')
        seen[name] = path


def _process(pipeline, path, args, limit):
    """Read and process one marker trial; return its ``TrialData``."""
    from hand_kinematics.io import LabelFile, load_label_file, read_markers
    from hand_kinematics.protocol import hand_problem
    from hand_kinematics.report import trial_from_result
    from hand_kinematics.tools.cmd_process import other_hand_error, plausibility
    labels = load_label_file(args.label_map) if args.label_map else LabelFile(None)
    prefix = args.label_prefix or labels.label_prefix or ''
    time, markers = read_markers(path, labels.label_map, args.topic, prefix)
    if not len(time):
        raise ValueError(f'{path}: no frames')
    result = pipeline.process(markers)
    cal = pipeline.calibration
    problem = hand_problem(str(path), markers, result, cal.palm_template, cal.side)
    if problem is not None and problem.kind == 'other hand':
        raise ValueError(other_hand_error(problem.message, args.calibration, cal.side))
    verdict = plausibility(result, limit)
    if verdict.fails:
        raise ValueError(f'{path}: {verdict.message()}')
    return trial_from_result(os.path.basename(os.path.normpath(str(path))), str(path), time,
                             result)


def build_pages(args: argparse.Namespace) -> List[Page]:
    """
    Read every input and build every page (nothing is written).

    Raises
    ------
    ValueError, OSError
        For a bad input, naming it.

    """
    from hand_kinematics.calibration import load_calibration
    from hand_kinematics.io.results_csv import read_result_csv
    from hand_kinematics.pipeline import HandPipeline
    from hand_kinematics.report import (calibration_report, trial_from_result_table,
                                        trial_report)
    from hand_kinematics.tools.cmd_process import pipeline_limit
    inputs = ([('calibration', args.calibration)] + [('trial', p) for p in args.trial]
              + [('result', p) for p in args.result])
    _check_names(inputs)
    cal = load_calibration(args.calibration)
    source = str(args.calibration)
    limit = pipeline_limit(args.plausibility_limit)
    pipeline = HandPipeline(cal, refine_steps=args.refine_steps, plausibility_limit=limit)
    dynamic = [_process(pipeline, p, args, args.plausibility_limit) for p in args.dynamic]
    pages = [Page(page_name('calibration', args.calibration),
                  calibration_report(cal, source, dynamic))]
    for path in args.trial:
        trial = _process(pipeline, path, args, args.plausibility_limit)
        pages.append(Page(page_name('trial', path), trial_report(cal, source, trial)))
    for path in args.result:
        table = read_result_csv(path)
        trial = trial_from_result_table(os.path.basename(str(path)), str(path), table)
        pages.append(Page(page_name('result', path), trial_report(cal, source, trial)))
    return pages


def run(args: argparse.Namespace) -> int:
    """Build every page, then write them atomically into ``--output``; return 0."""
    from hand_kinematics.io.atomic import atomic_write_text
    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise NotADirectoryError(20, 'Not a directory', args.output)
    pages = build_pages(args)
    os.makedirs(args.output, exist_ok=True)
    for page in pages:
        target = os.path.join(args.output, page.filename)
        atomic_write_text(target, page.text)
        print(f'wrote {target} ({len(page.text.encode("utf-8")) / 1024:.0f} KiB)')
    return 0
