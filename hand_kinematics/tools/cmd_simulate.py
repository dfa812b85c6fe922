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
"""``hand_kinematics_tool simulate``: a simulated trial (markers CSV, optional truth CSV)."""

from hand_kinematics.io.markers_csv import write_marker_csv
from hand_kinematics.io.results_csv import write_truth_csv
from hand_kinematics.simulator import DEFAULT_HAND_LENGTH, random_subject, simulate, TASKS

HELP = 'simulate a trial of the independent hand simulator and write its marker CSV'

#: A noise standard deviation above this (m) is almost certainly millimetres.
MAX_PLAUSIBLE_NOISE = 0.01


def add_arguments(parser):
    """Add the ``simulate`` options to ``parser``."""
    parser.add_argument('--task', required=True, choices=TASKS,
                        help="task: the paper's Figure 5 (S1 S2 D1 D2 D3), the calibration "
                             'protocol (MCP CURL SPREAD THUMB) or free range of motion (ROM)')
    parser.add_argument('--side', default='right', choices=('right', 'left'))
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="trial duration (s); default the task's own")
    parser.add_argument('--rate', type=float, default=100.0, metavar='HZ',
                        help='sample rate (Hz, default 100)')
    parser.add_argument('--noise', type=float, default=0.0, metavar='M',
                        help='marker noise standard deviation (m, e.g. 0.0005 = 0.5 mm)')
    parser.add_argument('--seed', type=int, default=0, metavar='N',
                        help='seed of every random draw (default 0)')
    parser.add_argument('--hand-length', type=float, default=DEFAULT_HAND_LENGTH, metavar='M',
                        help=f'hand length (m, default {DEFAULT_HAND_LENGTH})')
    parser.add_argument('--bone-mismatch', type=float, default=0.0, metavar='F',
                        help='random per-bone length error, uniform in [-F, F] (e.g. 0.05)')
    parser.add_argument('--subject', type=int, default=None, metavar='N',
                        help='simulate random subject N instead of the table hand: bones '
                             'deviating per bone (sd 6 %%), skin offsets differing from the '
                             'defaults (sd 2 mm); the same N gives the same subject in every '
                             'trial (with --hand-length, not with --bone-mismatch)')
    parser.add_argument('--oblique', action='store_true',
                        help='with --subject: oblique, non-ideal joint axes too')
    parser.add_argument('--no-world-motion', action='store_true',
                        help='keep the hand base still in dynamic tasks')
    parser.add_argument('--output', required=True, metavar='CSV',
                        help='marker CSV to write (m)')
    parser.add_argument('--truth', metavar='CSV',
                        help='also write the ground truth: joint angles, CoRs, fingertips')


def run(args):
    """Simulate and write the files; return 0."""
    if args.noise > MAX_PLAUSIBLE_NOISE:
        raise ValueError(f'--noise {args.noise} is the standard deviation in metres; '
                         f'{args.noise} m looks like millimetres (0.5 mm is 0.0005)')
    if args.oblique and args.subject is None:
        raise ValueError('--oblique needs --subject N')
    if args.subject is not None:
        if args.bone_mismatch:
            raise ValueError('--bone-mismatch and --subject exclude each other: a subject '
                             'has its own bones')
        subject = random_subject(args.subject, hand_length=args.hand_length, bone_sd=0.06,
                                 oblique=args.oblique)
        trial = simulate(args.task, side=args.side, duration=args.duration, rate=args.rate,
                         noise=args.noise, seed=args.seed, subject=subject,
                         world_motion=not args.no_world_motion)
    else:
        trial = simulate(args.task, side=args.side, duration=args.duration, rate=args.rate,
                         noise=args.noise, seed=args.seed, hand_length=args.hand_length,
                         bone_mismatch=args.bone_mismatch,
                         world_motion=not args.no_world_motion)
    write_marker_csv(args.output, trial.time, trial.markers)
    who = '' if args.subject is None else f'subject {args.subject}, '
    print(f'simulated {args.task} ({who}{args.side} hand, HL {1000 * trial.hand_length:.1f} mm): '
          f'{len(trial.time)} frames, {trial.time[-1]:.2f} s at {trial.rate:g} Hz, '
          f'noise {1000 * args.noise:.2f} mm, seed {args.seed}')
    print(f'markers: {args.output}')
    if args.truth:
        write_truth_csv(args.truth, trial)
        print(f'truth:   {args.truth}')
    return 0
