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
Console script ``hand_kinematics_tool``: simulate, identify, process and evaluate offline.

Every subcommand lives in ``hand_kinematics/tools/cmd_<name>.py`` and exposes ``HELP`` (one
line), ``add_arguments(parser)`` and ``run(args) -> int``. To add one, write the module and
append its name to ``_COMMANDS``.

User errors (``ValueError`` -- ``CalibrationError`` is one --, ``FileNotFoundError`` and
other ``OSError``) print ``hand_kinematics_tool <cmd>: error: <message>`` on stderr and make
``main`` return 2, without a traceback. Anything else is a bug and propagates.
"""

import argparse
import importlib
import logging
import sys

from hand_kinematics import __version__

PROG = 'hand_kinematics_tool'

#: Subcommand modules ``hand_kinematics.tools.cmd_<name>``, in help order.
_COMMANDS = ('simulate', 'identify', 'process', 'evaluate', 'urdf', 'render', 'retarget',
             'opensim', 'report')

#: Exit status of a user error (same as argparse's usage errors).
USER_ERROR = 2


def _command_module(name):
    return importlib.import_module(f'hand_kinematics.tools.cmd_{name}')


def build_parser():
    """Return the top-level ``argparse.ArgumentParser`` with one subparser per command."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Human hand kinematics from motion-capture markers (offline). '
        'SI units in files (m, rad, s); reports in mm and degrees.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    parser.add_argument('-v', '--verbose', action='store_true', help='log more detail')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in _COMMANDS:
        module = _command_module(name)
        cmd = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run, _command=name)
    return parser


def _error_text(exc):
    """Return the one-line message of a user error (a multi-line one, e.g. PyYAML's, joined)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f'{exc.strerror}: {exc.filename}'
    text = str(exc)
    if isinstance(exc, KeyError):
        text = text.strip("'")
    return ' '.join(text.split()) or type(exc).__name__


def main(argv=None):
    """
    Run the tool.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        0 on success, 2 on a user error (bad arguments or input), a command's own status
        otherwise.

    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version or a usage error: argparse printed it
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if not logging.getLogger().handlers:
        logging.basicConfig(format=f'{PROG}: %(levelname)s: %(message)s',
                            level=logging.INFO if args.verbose else logging.WARNING)
    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError) as exc:
        print(f'{PROG} {args._command}: error: {_error_text(exc)}', file=sys.stderr)
        return USER_ERROR
    except KeyboardInterrupt:
        print(f'{PROG} {args._command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
