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
The offline command-line tool ``hand_kinematics_tool`` (one module per subcommand).

Each ``cmd_<name>.py`` exposes ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``; ``cli._COMMANDS`` lists the modules.
"""

import math
import os
import platform
import sys

import numpy as np


def machine_description():
    """Return a one-line description of this machine and the numeric stack (benchmarks)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as stream:
            for line in stream:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    import scipy
    return (f'{cpu}, {os.cpu_count()} logical cores; Python {platform.python_version()} '
            f'({sys.executable}), numpy {np.__version__}, scipy {scipy.__version__}; '
            f'{platform.platform()}')


def error_stats(values):
    """
    Return ``{'mean', 'rms', 'max', 'n'}`` of the finite entries of ``values`` (any shape).

    ``values`` are error magnitudes in any unit (the result keeps it); NaN entries are
    skipped, and with no finite entry the statistics are NaN and ``n`` is 0.
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if not len(v):
        return {'mean': math.nan, 'rms': math.nan, 'max': math.nan, 'n': 0}
    return {'mean': float(np.mean(v)), 'rms': float(np.sqrt(np.mean(v * v))),
            'max': float(np.max(v)), 'n': int(len(v))}


def rms_max(values):
    """Return ``(RMS, max)`` of the finite entries of ``values`` (any shape and unit)."""
    stats = error_stats(values)
    return stats['rms'], stats['max']


def text_table(headers, rows, floatfmt='.3f'):
    """
    Return a plain-text table: left-aligned first column, right-aligned numbers.

    Parameters
    ----------
    headers : sequence of str
        Column titles.
    rows : sequence of sequence
        Cells; floats are formatted with ``floatfmt`` (NaN as ``-``), others with ``str``.
    floatfmt : str
        ``format`` specification of float cells.

    """
    def cell(value):
        if isinstance(value, float):
            return '-' if not math.isfinite(value) else format(value, floatfmt)
        return str(value)

    body = [[cell(v) for v in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in body]) for i, h in enumerate(headers)]

    def line(cells):
        out = [cells[0].ljust(widths[0])]
        out += [c.rjust(w) for c, w in zip(cells[1:], widths[1:])]
        return '  '.join(out).rstrip()

    sep = '  '.join('-' * w for w in widths)
    return '\n'.join([line(list(headers)), sep] + [line(r) for r in body])
