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

import pytest

pytestmark = pytest.mark.ros


def test_demo_end_to_end(tmp_path, repo_root):
    out = tmp_path / 'report'
    result = subprocess.run(
        [sys.executable, '-m', 'hand_kinematics.tools.demo', '--duration-scale', '0.3',
         '--output', str(out)],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    log = f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    assert result.returncode == 0, log
    assert 'identify -> success=True' in result.stdout, log
    assert re.search(r'in +\d+\.\d Hz \| lat p50', result.stdout), log
    for name in ('joint_angles.png', 'marker_errors.png'):
        png = out / name
        assert png.is_file() and png.stat().st_size > 1000, name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    summary = (out / 'summary.txt').read_text()
    match = re.search(r'identified marker error \|\|X - X-hat\|\| \(mm\): mean ([0-9.]+)',
                      summary)
    assert match, summary
    assert 0.0 < float(match.group(1)) < 2.0, summary
    assert (out / 'calibration.yaml').is_file()
