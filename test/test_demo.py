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
"""End-to-end: the demo (simulator + node as separate processes over loopback DDS)."""

import re
import subprocess
import sys

from hand_kinematics.calibration import load_calibration
from hand_kinematics.tools.demo import PROTOCOL, session_plan
import pytest


def test_session_plan():
    plan = session_plan(0.5, 10)
    tasks = [p.task for p in plan]
    assert tasks == ['S1', 'HOLD', 'D2', 'ROM', 'HOLD', 'MCP', 'CURL', 'SPREAD', 'THUMB',
                     'HOLD', 'D2', 'ROM', 'HOLD', 'D2', 'ROM']
    actions = [p.action for p in plan if p.task == 'HOLD']
    assert actions == ['identify', 'start', 'stop', 'refine']
    assert [p.group for p in plan if p.group] == ['table'] * 2 + ['motion'] * 2 + ['refined'] * 2
    assert [p.duration for p in plan[5:9]] == [d * 0.5 for _, d in PROTOCOL]
    # The judging phases keep a floor; the same durations for every calibration.
    short = session_plan(0.01, 0)
    assert [p.task for p in short][-3:] == ['HOLD', 'D2', 'ROM']
    assert [p.duration for p in short if p.group] == [2.0, 3.0, 2.0, 3.0]


def _comparison(summary, label):
    match = re.search(re.escape(label) + r' +(\d+) +([0-9.]+) +([0-9.]+) +([0-9.]+) +([0-9.]+) ',
                      summary)
    assert match, (label, summary)
    return [float(v) for v in match.groups()]


@pytest.mark.ros
def test_demo_end_to_end(tmp_path, repo_root):
    out = tmp_path / 'report'
    result = subprocess.run(
        [sys.executable, '-m', 'hand_kinematics.tools.demo', '--duration-scale', '0.15',
         '--output', str(out)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    log = f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    assert result.returncode == 0, log
    stdout = result.stdout
    assert 'random subject (seed 0): bones differ from the table' in stdout, log
    assert 'ruler error +2.0 mm' in stdout, log
    assert 'identify -> success=True' in stdout, log
    assert 'start_recording -> success=True' in stdout, log
    assert re.search(r'stop_recording -> success=True: identified from motion', stdout), log
    assert 'refine_steps := 10' in stdout, log
    assert re.search(r'in +\d+\.\d Hz \| lat p50', stdout), log
    assert re.search(r'CoR +\d+\.\d\d mm \| q +\d+\.\d\d° PIP/DIP', stdout), log
    for calibration in ('table-based', 'motion-identified', 'refine_steps 10'):
        assert f'calibration in use: {calibration}' in stdout or (
            f'calibration in use: motion-identified + {calibration}' in stdout), calibration
    for name in ('joint_angles.png', 'marker_errors.png', 'cor_errors.png'):
        png = out / name
        assert png.is_file() and png.stat().st_size > 1000, name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = (out / 'summary.txt').read_text()
    table = _comparison(summary, 'table-based (~/identify)')
    motion = _comparison(summary, 'motion-identified (~/stop_recording)')
    refined = _comparison(summary, 'motion + refine_steps 10')
    for frames, cor, pip_dip, joints, marker in (table, motion, refined):
        assert frames > 50, summary
        assert 0.0 < cor < 10.0 and 0.0 < pip_dip < 15.0 and 0.0 < marker < 5.0, summary
    # The subject's bones are not the table's: the identification from motion finds them.
    assert motion[1] < table[1], summary
    assert load_calibration(out / 'calibration_table.yaml').method == 'table'
    assert load_calibration(out / 'calibration.yaml').method == 'motion'
