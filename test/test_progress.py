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
Progress bars: shown on a terminal, and nothing progress-like anywhere else.

The tool runs in-process with a small ``PROCESS_CHUNK`` so that a short trial is processed in
several chunks (the bar's steps); stderr is the test's captured stream (not a terminal), or
a stand-in that says it is one.
"""

import io
import sys

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io.markers_csv import read_marker_csv
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.tools import cmd_process
from hand_kinematics.tools.cli import main
from hand_kinematics.tools.progress import is_terminal, progress_bar
import numpy as np
import pytest

#: What a tqdm bar prints (carriage returns, the bar's edge, a rate).
PROGRESS_SIGNS = ('\r', '%|', 'it/s', 'frame/s', 'step/s', 'trial/s', '\x1b[')


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def progress_like(text):
    return [sign for sign in PROGRESS_SIGNS if sign in text]


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp('progress')
    assert main(['simulate', '--task', 'S1', '--duration', '0.5', '--rate', '50', '--seed', '4',
                 '--output', str(d / 's1.csv')]) == 0
    assert main(['simulate', '--task', 'MCP', '--duration', '2', '--rate', '50', '--seed', '4',
                 '--output', str(d / 'mcp.csv')]) == 0
    assert main(['simulate', '--task', 'D2', '--duration', '4', '--rate', '50', '--seed', '4',
                 '--output', str(d / 'd2.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length', '0.1838',
                 '--output', str(d / 'cal.yaml')]) == 0
    (d / 'trials').mkdir()
    for name in ('a', 'b'):
        (d / 'trials' / f'{name}.csv').write_bytes((d / 'd2.csv').read_bytes())
    return d


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(cmd_process, 'PROCESS_CHUNK', 40)


def _process(d, out, *extra):
    return main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 'd2.csv'),
                 '--output', str(out / 'r.csv'), '--bag', str(out / 'bag'), *extra])


def test_quiet_when_stderr_is_not_a_terminal(work, tmp_path, capsys, small_chunks):
    assert not is_terminal()
    assert _process(work, tmp_path) == 0
    out, err = capsys.readouterr()
    assert err == '' and not progress_like(out)
    assert main(['identify', '--reference', str(work / 's1.csv'), '--dynamic',
                 str(work / 'mcp.csv'), '--method', 'table', '--hand-length', '0.1838',
                 '--output', str(tmp_path / 'cal.yaml')]) == 0
    out, err = capsys.readouterr()
    assert err == '' and not progress_like(out)
    assert main(['process', '--calibration', str(work / 'cal.yaml'), '--input',
                 str(work / 'trials'), '--output', str(tmp_path / 'folder'),
                 '--jobs', '1']) == 0
    out, err = capsys.readouterr()
    assert err == '' and not progress_like(out)


def test_bars_on_a_terminal(work, tmp_path, capsys, small_chunks, monkeypatch):
    """The same runs print bars on a terminal: the quiet test above can fail."""
    terminal = Terminal()
    monkeypatch.setattr(sys, 'stderr', terminal)
    assert _process(work, tmp_path) == 0
    text = terminal.getvalue()
    assert progress_like(text) and 'process' in text and 'bag' in text and '201' in text
    out, _ = capsys.readouterr()
    assert not progress_like(out)           # the report on stdout stays clean
    terminal.seek(0)
    terminal.truncate()
    assert main(['identify', '--reference', str(work / 's1.csv'), '--dynamic',
                 str(work / 'mcp.csv'), '--method', 'table', '--hand-length', '0.1838',
                 '--output', str(tmp_path / 'cal.yaml')]) == 0
    text = terminal.getvalue()
    assert progress_like(text) and 'identify (table)' in text
    terminal.seek(0)
    terminal.truncate()
    assert main(['process', '--calibration', str(work / 'cal.yaml'), '--input',
                 str(work / 'trials'), '--output', str(tmp_path / 'folder'),
                 '--jobs', '1']) == 0
    assert 'trials' in terminal.getvalue() and progress_like(terminal.getvalue())


def test_chunks_give_the_whole_result(work, small_chunks):
    cal = load_calibration(work / 'cal.yaml')
    _, markers = read_marker_csv(work / 'd2.csv')
    pipeline = HandPipeline(cal, refine_steps=10)
    whole = pipeline.process(markers)
    chunked = cmd_process.process_frames(pipeline, markers, show_progress=False)
    # The same frames (the kernel's batch and serial paths differ by round-off only).
    for name in ('q', 'cors', 'errors', 'bh2w', 'cor_gap'):
        np.testing.assert_allclose(getattr(chunked, name), getattr(whole, name), rtol=0,
                                   atol=1e-9)
    for name in ('digit_valid', 'implausible', 'bh_valid'):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name))
    assert chunked.fitted == whole.fitted


def test_a_disabled_bar_prints_nothing(monkeypatch):
    terminal = Terminal()
    monkeypatch.setattr(sys, 'stderr', terminal)
    with progress_bar(10, 'work', enabled=False) as bar:
        bar.update(10)
    assert terminal.getvalue() == ''
    with progress_bar(10, 'work') as bar:
        bar.update(10)
    assert 'work' in terminal.getvalue()
