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
``hand_kinematics_tool urdf``: write the URDF of a calibrated (or the default) hand.

Examples::

    hand_kinematics_tool urdf --calibration subject.yaml --output subject.urdf
    hand_kinematics_tool urdf --hand-length 0.19 --side left --output hand_left.urdf

Without ``--calibration`` the default hand (``identification.default_calibration``) of the
given hand length (m) and side is used. See docs/urdf.md.
"""

HELP = 'write the URDF (skeletal model for robot_state_publisher) of a calibrated hand'


def add_arguments(parser):
    """Add the arguments of ``urdf`` to an ``argparse`` (sub)parser."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument('--calibration', metavar='CALIB.yaml',
                     help='subject calibration (from "identify"); default: the default hand')
    src.add_argument('--hand-length', type=float, metavar='M', default=None,
                     help='hand length of the default hand (m; default 0.1838)')
    parser.add_argument('--side', choices=('right', 'left'), default=None,
                        help='hand side of the default hand (default right); with '
                        '--calibration it must match the calibration')
    parser.add_argument('--prefix', default=None,
                        help='link/joint name prefix (default rh_ for right, lh_ for left)')
    parser.add_argument('--output', '-o', required=True, metavar='HAND.urdf',
                        help='URDF file to write (atomically)')


def calibration_from_args(args):
    """
    Return the ``Calibration`` named by ``--calibration`` or the default hand.

    Raises
    ------
    ValueError
        If ``--side`` contradicts the calibration, or the hand length is out of range.
    FileNotFoundError
        If the calibration file does not exist.

    """
    if getattr(args, 'calibration', None):
        from hand_kinematics.calibration import load_calibration
        cal = load_calibration(args.calibration)
        side = getattr(args, 'side', None)
        if side is not None and side != cal.side:
            raise ValueError(f'--side {side} contradicts the calibration '
                             f'{args.calibration} (side {cal.side})')
        return cal
    from hand_kinematics.identification import default_calibration
    return default_calibration(getattr(args, 'hand_length', None),
                               getattr(args, 'side', None) or 'right')


def run(args):
    """Write the URDF; return 0."""
    from hand_kinematics.urdf import urdf_from_calibration, write_urdf
    cal = calibration_from_args(args)
    text = urdf_from_calibration(cal, prefix=args.prefix)
    write_urdf(args.output, text)
    print(f'wrote {args.output} ({cal.side} hand, hand length {cal.hand_length * 1000:.1f} mm)')
    return 0
