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
r"""
``hand_kinematics_tool opensim``: write an identified subject as an OpenSim model (``.osim``).

Examples::

    hand_kinematics_tool opensim --calibration calib.yaml --output subject.osim
    hand_kinematics_tool opensim --calibration calib.yaml --output subject.osim \\
        --ik-setup ik_setup.xml --trc d2.trc --time-range 0 10

The model has the generated URDF's joints (26 coordinates, the URDF names), bones and
visuals, and the 25 skin markers; ``--ik-setup`` also writes an ``InverseKinematicsTool``
setup for it (BTx/BTy, placed nominally, weighted 0). OpenSim is not needed to write them.
See docs/opensim.md.
"""

import os

HELP = 'write an identified subject as an OpenSim model (.osim), optionally an IK setup'


def add_arguments(parser):
    """Add the arguments of ``opensim`` to an ``argparse`` (sub)parser."""
    parser.add_argument('--calibration', required=True, metavar='CALIB.yaml',
                        help='subject calibration (from "identify"; current schema)')
    parser.add_argument('--output', '-o', required=True, metavar='SUBJECT.osim',
                        help='OpenSim model to write (atomically)')
    parser.add_argument('--prefix', default=None,
                        help='body/joint/coordinate name prefix (default as the URDF: rh_ '
                        'for right, lh_ for left)')
    parser.add_argument('--base', choices=('free', 'fixed'), default='free',
                        help='{BH} on a six-DoF joint to ground (default; markers in the lab '
                        'frame) or welded to it (markers in {BH})')
    parser.add_argument('--ik-setup', metavar='SETUP.xml', default=None,
                        help='also write an OpenSim InverseKinematicsTool setup for the model')
    parser.add_argument('--trc', metavar='MARKERS.trc', default='markers.trc',
                        help='with --ik-setup: the marker file it names (default markers.trc)')
    parser.add_argument('--ik-output', metavar='IK.mot', default=None,
                        help='with --ik-setup: the motion OpenSim writes (default '
                        '<model stem>_ik.mot)')
    parser.add_argument('--time-range', nargs=2, type=float, metavar=('START', 'END'),
                        default=(0.0, 1e6),
                        help='with --ik-setup: the times (s) to solve (default all: OpenSim '
                        'clamps the range to the markers)')
    parser.add_argument('--ik-accuracy', type=float, default=1e-8, metavar='A',
                        help="with --ik-setup: the IK solver's accuracy (default 1e-8, "
                        "converged; OpenSim's own default 1e-5 stops short)")


def _relative(path, folder):
    """Return ``path`` relative to ``folder`` where possible (OpenSim resolves it so)."""
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(folder))
    except ValueError:  # pragma: no cover - another drive on Windows
        return os.path.abspath(path)


def run(args):
    """Write the model (and the IK setup); return 0."""
    from hand_kinematics.io.opensim_files import ik_setup_text, IKSetup
    from hand_kinematics.io.atomic import atomic_write_text
    from hand_kinematics.io.opensim_model import load_export_calibration, osim_model, write_osim
    cal = load_export_calibration(args.calibration)
    model = osim_model(cal, prefix=args.prefix, base=args.base, source=args.calibration)
    setup_text = None
    if args.ik_setup:
        folder = os.path.dirname(os.path.abspath(args.ik_setup))
        stem = os.path.splitext(os.path.basename(args.output))[0]
        motion = args.ik_output or os.path.join(os.path.dirname(args.output), f'{stem}_ik.mot')
        setup_text = ik_setup_text(IKSetup(
            model_file=_relative(args.output, folder), marker_file=_relative(args.trc, folder),
            output_motion_file=_relative(motion, folder), time_range=tuple(args.time_range),
            accuracy=args.ik_accuracy))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f'output folder does not exist: {folder}')
    write_osim(args.output, model)
    print(f'wrote {args.output} ({cal.side} hand, hand length {cal.hand_length * 1000:.1f} mm, '
          f'{len(model.coordinates)} coordinates, {len(model.bodies)} bodies, '
          f'{len(model.markers)} markers)')
    if setup_text is not None:
        atomic_write_text(args.ik_setup, setup_text)
        print(f'wrote {args.ik_setup} (InverseKinematicsTool setup: '
              f'opensim-cmd run-tool {args.ik_setup})')
    return 0
