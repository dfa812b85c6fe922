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
``process`` of a folder of trials: worker processes, a summary table, and mixed hands refused.

Seeded simulated trials of one right hand (CSV and a rosbag2 folder) are processed with
``--jobs 2``; each result is checked against the simulator's truth. A folder that also holds
a left-hand trial, or another subject's, is refused before anything is written; so is one
trial (``process`` and ``report``) of the other hand than its calibration's.
"""

import csv
import os

from hand_kinematics.io.markers_csv import write_marker_csv
from hand_kinematics.io.results_csv import read_result_csv
from hand_kinematics.model.names import DIGITS, JOINTS, LANDMARKS
from hand_kinematics.simulator import random_subject, simulate
from hand_kinematics.tools import cmd_process
from hand_kinematics.tools.cli import main
import numpy as np
import pytest

from test_bag_writer import read_bag, write_marker_bag  # noqa: I100
from tool_helpers import run_tool

RATE = 50.0
FINGER_FLEX = [j for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]


def tree(folder):
    """Return ``{relative path: bytes}`` of every file under ``folder`` (hidden ones too)."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            with open(path, 'rb') as stream:
                out[os.path.relpath(path, folder)] = stream.read()
    return out


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """Return a right-hand calibration and a folder of three right-hand trials (and truth)."""
    d = tmp_path_factory.mktemp('folder')
    assert main(['simulate', '--task', 'S1', '--duration', '0.5', '--rate', '50', '--seed', '4',
                 '--output', str(d / 's1.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length', '0.1838',
                 '--output', str(d / 'cal.yaml')]) == 0
    trials = d / 'trials'
    trials.mkdir()
    truth = {}
    for name, task, seed, seconds in (('a', 'D2', 4, 2.0), ('b', 'D1', 5, 1.0),
                                      ('c', 'D3', 6, 1.5)):
        trial = simulate(task, duration=seconds, rate=RATE, seed=seed)
        truth[name] = trial
        if name == 'c':   # a rosbag2 folder
            stamps = (10**9 * 50 + 20_000_000 * np.arange(len(trial.time))).astype(np.int64)
            write_marker_bag(trials / name, trial.markers, stamps)
        else:
            write_marker_csv(trials / f'{name}.csv', trial.time, trial.markers)
    (trials / 'notes.txt').write_text('not a trial\n')
    return d, trials, truth


def test_a_folder_in_parallel_with_a_summary(work, tmp_path, capsys):
    d, trials, truth = work
    out = tmp_path / 'results'
    status, stdout, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                                   '--input', trials, '--output', out, '--jobs', '2',
                                   '--bag', tmp_path / 'bags')
    assert status == 0, err
    assert err == ''
    assert sorted(os.listdir(out)) == ['a.csv', 'b.csv', 'c.csv', 'summary.csv']
    assert sorted(os.listdir(tmp_path / 'bags')) == ['a', 'b', 'c']
    idx = [JOINTS.index(j) for j in FINGER_FLEX]
    for name, trial in truth.items():
        result = read_result_csv(out / f'{name}.csv')
        assert result['q'].shape == (len(trial.time), len(JOINTS))
        assert np.degrees(np.abs(result['q'][:, idx] - trial.q[:, idx])).max() < 0.5
        messages, _, _ = read_bag(tmp_path / 'bags' / name)
        assert len(messages['/joint_states']) == len(trial.time)
    with open(out / 'summary.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [r['trial'] for r in rows] == ['a', 'b', 'c']
    assert [int(r['frames']) for r in rows] == [len(truth[n].time) for n in 'abc']
    for r in rows:
        assert all(float(r[f'valid_{digit}']) == 1.0 for digit in DIGITS)
        assert 0.0 <= float(r['error_median_mm']) <= float(r['error_p95_mm']) < 0.05
        assert r['result'] == f'{r["trial"]}.csv' and r['bag'] == r['trial']
    # The printed table: a header, a rule and one line per trial.
    lines = stdout.strip().splitlines()
    assert lines[0].split()[:3] == ['trial', 'frames', 'thumb']
    assert [line.split()[0] for line in lines[2:5]] == ['a', 'b', 'c']
    assert lines[2].split()[1:7] == ['101', '100.0', '100.0', '100.0', '100.0', '100.0']
    assert float(lines[2].split()[7]) < 0.05       # mm, noise-free
    assert 'summary.csv' in lines[-1]


def test_a_missing_digit_shows_in_the_valid_fraction(work, tmp_path, capsys):
    d, _, truth = work
    folder = tmp_path / 'trials'
    folder.mkdir()
    markers = truth['a'].markers.copy()
    markers[:25, LANDMARKS.index('Tip5')] = np.nan    # the little finger in 25 of 101 frames
    write_marker_csv(folder / 'occluded.csv', truth['a'].time, markers)
    status, stdout, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                                   '--input', folder, '--output', tmp_path / 'out', '--jobs', '1')
    assert status == 0, err
    with open(tmp_path / 'out' / 'summary.csv', newline='') as stream:
        (row,) = list(csv.DictReader(stream))
    assert float(row['valid_little']) == pytest.approx(76 / 101)
    assert float(row['valid_ring']) == 1.0


@pytest.mark.parametrize('intruder', ['left', 'other subject'])
def test_mixed_hands_are_refused_before_anything_is_written(work, tmp_path, capsys, intruder):
    d, trials, truth = work
    folder = tmp_path / 'mixed'
    folder.mkdir()
    for name in ('a.csv', 'b.csv'):
        (folder / name).write_bytes((trials / name).read_bytes())
    if intruder == 'left':
        other = simulate('D2', side='left', duration=1.0, rate=RATE, seed=8)
    else:
        other = simulate('D2', duration=1.0, rate=RATE, seed=8,
                         subject=random_subject(3, hand_length=0.21))
    write_marker_csv(folder / 'z_intruder.csv', other.time, other.markers)
    out = tmp_path / 'results'
    out.mkdir()
    (out / 'a.csv').write_text('an earlier result\n')
    bags = tmp_path / 'bags'
    before = tree(tmp_path)
    status, stdout, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                                   '--input', folder, '--output', out, '--jobs', '2',
                                   '--bag', bags)
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert 'z_intruder' in err and 'nothing was written' in err
    assert 'a:' not in err and 'b:' not in err          # the fitting trials are not named
    if intruder == 'left':
        assert 'left hand' in err
    else:
        assert 'palm markers do not match' in err or 'do not fit this hand' in err
    assert stdout == ''
    # Nothing written, nothing overwritten, no staging folder left behind.
    assert tree(tmp_path) == before
    assert sorted(os.listdir(out)) == ['a.csv']
    assert not bags.exists()      # the bag folder this run would have made is gone too


@pytest.fixture(scope='module')
def left(tmp_path_factory):
    """Return a left-hand calibration and a left-hand trial (and its truth)."""
    d = tmp_path_factory.mktemp('left')
    assert main(['simulate', '--task', 'S1', '--side', 'left', '--duration', '0.5', '--rate',
                 '50', '--seed', '4', '--output', str(d / 's1.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--side', 'left',
                 '--hand-length', '0.1838', '--output', str(d / 'cal.yaml')]) == 0
    trial = simulate('D2', side='left', duration=1.0, rate=RATE, seed=8)
    write_marker_csv(d / 'l.csv', trial.time, trial.markers)
    return d, trial


def test_one_trial_of_the_other_hand_is_refused(work, left, tmp_path, capsys):
    _, trials, _ = work
    d, trial = left
    right = trials / 'a.csv'
    out = tmp_path / 'a_result.csv'
    out.write_text('an earlier result\n')
    bag = tmp_path / 'bag'
    before = tree(tmp_path)
    status, stdout, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                                   '--input', right, '--output', out, '--bag', bag,
                                   '--format', 'csv', 'trc')
    assert status == 2
    assert len(err.strip().splitlines()) == 1, err
    assert f'{right}: this trial is of a right hand' in err
    assert f'the calibration {d / "cal.yaml"} is of a left hand' in err
    assert 'nothing was written' in err and 'Traceback' not in err
    assert stdout == ''
    assert tree(tmp_path) == before and not bag.exists()
    # `report` of that trial with that calibration: the same refusal, no page.
    pages = tmp_path / 'pages'
    status, _, err = run_tool(capsys, 'report', '--calibration', d / 'cal.yaml', '--trial',
                              right, '--output', pages)
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert 'this trial is of a right hand' in err and 'is of a left hand' in err
    assert not pages.exists()
    # The left trial with the left calibration is processed (against the simulator's truth).
    status, _, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                              '--input', d / 'l.csv', '--output', out)
    assert status == 0, err
    result = read_result_csv(out)
    idx = [JOINTS.index(j) for j in FINGER_FLEX]
    assert np.degrees(np.abs(result['q'][:, idx] - trial.q[:, idx])).max() < 0.5


def test_folder_errors_are_one_line(work, tmp_path, capsys):
    d, trials, _ = work
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'readme.txt').write_text('x')
    status, _, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                              empty, '--output', tmp_path / 'o')
    assert status == 2 and 'no trials in the folder' in err and len(err.splitlines()) == 1
    status, _, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                              trials, '--output', trials)
    assert status == 2 and 'is the input folder' in err
    clash = tmp_path / 'clash'
    clash.mkdir()
    (clash / 'x.csv').write_bytes((trials / 'a.csv').read_bytes())
    (clash / 'x.mcap').write_bytes(b'')
    status, _, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                              clash, '--output', tmp_path / 'o2')
    assert status == 2 and 'same name' in err and 'x.csv, x.mcap' in err
    # An existing bag of one trial: refused before any work.
    bags = tmp_path / 'bags'
    (bags / 'b').mkdir(parents=True)
    status, _, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                              trials, '--output', tmp_path / 'o3', '--bag', bags)
    assert status == 2 and 'exists already' in err and len(err.splitlines()) == 1
    assert not (tmp_path / 'o3').exists() and os.listdir(bags) == ['b']


def test_jobs_default_and_validation(capsys):
    assert cmd_process.DEFAULT_JOBS == min(2, os.cpu_count() or 1)
    status, _, err = run_tool(capsys, 'process', '--calibration', 'c', '--input', 'i',
                              '--output', 'o', '--jobs', '0')
    assert status == 2 and '--jobs' in err
