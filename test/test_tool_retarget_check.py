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
``hand_kinematics_tool retarget --check``: the safety check, in-process on real files.

Trials are simulated (seeded) and retargeted to the Allegro URDF of ``test/data``; each check
is made to fail on purpose (a tiny velocity limit, a huge tip radius, a margin larger than
the joint ranges) on a synthetic joint trajectory whose moving joint is known.
"""

import json
from pathlib import Path
import re

from hand_kinematics.retargeting import load_robot_hand
from hand_kinematics.retargeting import safety
from hand_kinematics.tools.cli import main, USER_ERROR
from hand_kinematics.tools.cmd_retarget import CHECK_FAILED
import numpy as np
import pytest
from tool_helpers import run_tool

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / 'test/data/robot_hands/allegro_hand/allegro_hand_right.urdf'
ROBOT = ['--robot', 'allegro_right', '--robot-urdf', URDF]
#: The joint the synthetic trajectory moves (Allegro index proximal flexion).
MOVING = 'joint_1.0'
SECTIONS = ('limit margins (rad', 'joint velocity (rad/s', 'fingertip spheres (radius')


def verdict(out):
    """Return the last line of a report."""
    return out.rstrip('\n').splitlines()[-1]


@pytest.fixture(scope='module')
def robot():
    return load_robot_hand('allegro_right', URDF)


@pytest.fixture(scope='module')
def work(tmp_path_factory, robot):
    """Simulate S1 and D2, identify, and write a slow synthetic joint trajectory."""
    d = tmp_path_factory.mktemp('retarget_check')
    assert main(['simulate', '--task', 'S1', '--duration', '0.5', '--rate', '50', '--seed', '3',
                 '--output', str(d / 's1.csv')]) == 0
    assert main(['simulate', '--task', 'D2', '--duration', '2', '--rate', '50', '--seed', '5',
                 '--output', str(d / 'd2.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length', '0.1838',
                 '--output', str(d / 'cal.yaml')]) == 0
    # Rest posture, MOVING swinging 0.5 +- 0.1 rad at 0.5 Hz: at most 0.314 rad/s.
    time = np.arange(101) / 50.0
    q = np.tile(robot.rest, (len(time), 1))
    q[:, robot.joint_names.index(MOVING)] = 0.5 + 0.1 * np.sin(np.pi * time)
    np.savetxt(d / 'slow.csv', np.column_stack([time, q]), delimiter=',',
               header='time,' + ','.join(robot.joint_names), comments='')
    return d


@pytest.fixture(scope='module')
def simulated(work):
    """Check the simulated D2 (2 s, 50 Hz), writing joints.csv and the JSON report."""
    status = main(['retarget', *map(str, ROBOT), '--task', 'D2', '--duration', '2',
                   '--seed', '2', '--check', '--output', str(work / 'sim'),
                   '--json', str(work / 'sim.json')])
    return status, json.loads((work / 'sim.json').read_text())


def test_report_has_three_sections_with_numbers(work, capsys, robot):
    status, out, err = run_tool(capsys, 'retarget', *ROBOT, '--task', 'D2', '--duration', '2',
                                '--seed', '2', '--check')
    assert status in (0, CHECK_FAILED), err
    for heading in SECTIONS:
        assert heading in out
    for name in robot.joint_names:        # one row per joint in both joint tables
        rows = [ln for ln in out.splitlines() if ln.split()[:1] == [name]]
        assert len(rows) == 2, name
        assert all(re.search(r'\d+\.\d{3}', r) for r in rows)
    assert re.search(r'^thumb-index +pinch +\d+\.\d', out, re.M)
    assert re.search(r'^index-middle +finger +\d+\.\d', out, re.M)
    assert re.search(r'^closest pair: \S+ \d+\.\d mm at frame \d+', out, re.M)
    assert verdict(out).startswith('PASS: ' if status == 0 else 'FAIL: ')


def test_json_report_matches_the_trial(simulated, robot):
    status, report = simulated
    assert report['frames'] == 101 and report['passed'] == (status == 0)
    # The Allegro has no mimic joints: the commanded joints only.
    assert [j['joint'] for j in report['limits']['joints']] == list(robot.joint_names)
    assert all(j['mimic_of'] is None for j in report['limits']['joints'])
    assert report['velocity']['rate_hz'] == pytest.approx(50.0)
    for j, lo, hi in zip(report['limits']['joints'], robot.model.lower, robot.model.upper):
        assert j['to_lower'] >= -1e-12 and j['to_upper'] >= -1e-12   # the retargeter clips
        assert j['to_lower'] + j['to_upper'] <= hi - lo + 1e-12
    urdf = robot.model.velocity
    for j, v in zip(report['velocity']['joints'], urdf):
        assert j['limit'] == pytest.approx(min(safety.DEFAULT_MAX_VELOCITY, v))
        assert j['max_speed'] >= 0
    assert len(report['tips']['pairs']) == 6      # 4 fingers
    assert sum(p['pinch'] for p in report['tips']['pairs']) == 3


def test_a_slow_trajectory_passes(work, capsys):
    status, out, err = run_tool(capsys, 'retarget', *ROBOT, '--joints', work / 'slow.csv',
                                '--check')
    assert status == 0, out + err
    assert verdict(out).startswith('PASS: allegro_right')
    # The thumb rotation's rest posture is its lower limit: a rest stop, counted, not failed.
    row = next(ln for ln in out.splitlines() if ln.startswith('joint_12.0 '))
    assert '0.0000*' in row and row.endswith('ok')


def test_a_tiny_velocity_limit_fails_naming_the_joint(work, capsys):
    status, out, _ = run_tool(capsys, 'retarget', *ROBOT, '--joints', work / 'slow.csv',
                              '--check', '--max-velocity', '0.1')
    assert status == CHECK_FAILED
    assert verdict(out) == f'FAIL: allegro_right: velocity ({MOVING})'
    row = next(ln for ln in out.splitlines()
               if ln.startswith(MOVING + ' ') and 'FAIL frames' in ln)
    assert ' 0.100 ' in row and ' 0.314 ' in row


def test_a_tiny_velocity_limit_fails_on_the_retargeted_trial(simulated, work, capsys):
    status, out, _ = run_tool(capsys, 'retarget', *ROBOT, '--joints', work / 'sim/joints.csv',
                              '--check', '--max-velocity', '0.01', '--json', work / 'v.json')
    assert status == CHECK_FAILED
    report = json.loads((work / 'v.json').read_text())
    fast = [j['joint'] for j in report['velocity']['joints'] if j['max_speed'] > 0.01]
    assert fast and [j['joint'] for j in report['velocity']['joints'] if not j['passed']] == fast
    assert f'velocity ({", ".join(fast)})' in verdict(out)
    # The same commands as the retargeting run: its report's speeds.
    speeds = {j['joint']: j['max_speed'] for j in simulated[1]['velocity']['joints']}
    for j in report['velocity']['joints']:
        assert j['max_speed'] == pytest.approx(speeds[j['joint']], rel=1e-6, abs=1e-9)


def test_a_huge_tip_radius_fails_naming_finger_pairs_not_pinches(work, capsys):
    status, out, _ = run_tool(capsys, 'retarget', *ROBOT, '--joints', work / 'slow.csv',
                              '--check', '--tip-radius', '0.05', '--json', work / 't.json')
    assert status == CHECK_FAILED
    line = verdict(out)
    assert line.startswith('FAIL: allegro_right: fingertip overlap (')
    assert 'index-middle' in line and 'middle-ring' in line
    assert 'thumb' not in line and 'velocity' not in line and 'limit' not in line
    report = json.loads((work / 't.json').read_text())
    pairs = {p['pair']: p for p in report['tips']['pairs']}
    assert pairs['index-middle']['overlap_frames'] == [[0, 100]]
    assert all(p['passed'] for p in pairs.values() if p['pinch'])


def test_a_margin_larger_than_the_range_fails_every_joint(work, capsys, robot):
    widest = float(np.max(robot.model.upper - robot.model.lower))
    status, out, _ = run_tool(capsys, 'retarget', *ROBOT, '--joints', work / 'slow.csv',
                              '--check', '--margin', widest + 0.1)
    assert status == CHECK_FAILED
    line = verdict(out)
    assert line.startswith(f'FAIL: allegro_right: limit margin {widest + 0.1:g} rad (')
    for name in robot.joint_names:   # joint_12.0 too: its upper limit is no rest stop
        assert re.search(rf'[( ]{re.escape(name)}[,)]', line), name


def test_a_recorded_marker_trial_and_a_result_csv(work, capsys):
    status, out, err = run_tool(capsys, 'retarget', *ROBOT, '--input', work / 'd2.csv',
                                '--calibration', work / 'cal.yaml', '--check',
                                '--output', work / 'rec')
    assert status in (0, CHECK_FAILED), err
    assert out.startswith('safety check: allegro_right, d2.csv, task_space, 101 frames, 2.00 s')
    assert all(h in out for h in SECTIONS)
    assert main(['process', '--calibration', str(work / 'cal.yaml'), '--input',
                 str(work / 'd2.csv'), '--output', str(work / 'result.csv')]) == 0
    capsys.readouterr()
    status2, out2, err2 = run_tool(capsys, 'retarget', *ROBOT, '--result', work / 'result.csv',
                                   '--calibration', work / 'cal.yaml', '--check')
    assert status2 == status, err2
    # The same human angles, so the same tables (the heading names the file).
    assert out2.splitlines()[1:] == out.splitlines()[1:]


def test_a_recorded_trial_draws_too(work, capsys):
    status, out, err = run_tool(capsys, 'retarget', *ROBOT, '--input', work / 'd2.csv',
                                '--calibration', work / 'cal.yaml', '--method',
                                'joint_mapping', '--png', '--frames', '1', '--output',
                                work / 'draw')
    assert status == 0, err
    assert (work / 'draw/frame_0000.png').is_file() and (work / 'draw/joints.csv').is_file()


@pytest.mark.parametrize('argv, message', [
    (['--check', '--input', 'x.csv'], '--input needs --calibration'),
    (['--task', 'D2'], '--output is required (unless --check)'),
    (['--check', '--task', 'XX'], "unknown task 'XX'"),
    (['--check', '--margin', '-1'], '--margin: expected a number >= 0 (rad)'),
    (['--check', '--max-velocity', '0'], '--max-velocity: expected a number > 0 (rad/s)'),
])
def test_user_errors_name_the_input(capsys, argv, message):
    status, _, err = run_tool(capsys, 'retarget', *ROBOT, *argv)
    assert status == USER_ERROR and message in err


def test_a_joint_csv_without_a_joint_names_the_column(work, capsys, robot):
    bad = work / 'bad.csv'
    lines = (work / 'slow.csv').read_text().splitlines()
    bad.write_text('\n'.join(ln.rsplit(',', 1)[0] for ln in lines) + '\n')
    status, _, err = run_tool(capsys, 'retarget', *ROBOT, '--joints', bad, '--check')
    assert status == USER_ERROR and 'joint_15.0' in err and 'bad.csv' in err


# ------------------------------------------------------------------ the pure checks

def test_limits_rest_stop_and_margin_zero():
    q = np.array([[0.0, 0.5], [0.01, 1.0], [0.3, 0.2]])
    lower, upper = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    check = safety.check_limits(q, ['a', 'b'], lower, upper, rest=np.array([0.0, 0.5]),
                                margin=0.05)
    a, b = check.joints
    assert a.rest_stop_lower and a.near_lower == 2 and a.passed         # rest stop
    assert b.near_upper == 1 and b.failed_frames == ((1, 1),) and not b.passed
    assert check.failed == ('b',)
    assert safety.check_limits(q, ['a', 'b'], lower, upper, margin=0.0).passed
    beyond = safety.check_limits(q + 0.1, ['a', 'b'], lower, upper, margin=0.0)
    assert beyond.failed == ('b',) and beyond.joints[1].to_upper == pytest.approx(-0.1)


def test_limits_beyond_a_rest_stop_fails():
    # A mimic joint is not clipped by the retargeting: it may pass even the limit its rest
    # posture lies on, and that fails.
    q = np.array([[0.0], [-0.01], [0.5]])
    check = safety.check_limits(q, ['a'], np.array([0.0]), np.array([1.0]),
                                rest=np.array([0.0]), margin=0.05, masters=['m'])
    a = check.joints[0]
    assert a.rest_stop_lower and a.master == 'm' and a.to_lower == pytest.approx(-0.01)
    assert a.failed_frames == ((1, 1),) and check.failed == ('a',)
    with pytest.raises(ValueError, match='masters'):
        safety.check_limits(q, ['a'], np.array([0.0]), np.array([1.0]), masters=[])


SVH_URDF = ROOT / 'test/data/robot_hands/schunk_svh_hand/schunk_svh_hand_right.urdf'
#: An SVH commanded joint whose mimic (multiplier 1.0454) passes its own 1.334 rad limit
#: before the master reaches its own 1.334 rad.
SVH_MASTER, SVH_MIMIC = 'right_hand_Middle_Finger_Distal', 'right_hand_j15'


def test_mimic_joints_are_checked_against_their_own_limits(tmp_path, capsys):
    svh = load_robot_hand('svh_right', SVH_URDF)
    model = svh.model
    assert model.mimic_joints[SVH_MIMIC][0] == SVH_MASTER
    k = svh.joint_names.index(SVH_MASTER)
    time = np.arange(51) / 50.0
    q = np.tile(svh.rest, (len(time), 1))
    q[:, k] = np.linspace(0.0, model.upper[k], len(time))     # the master up to its limit
    report = safety.check_trajectory(svh, time, q, margin=0.0)
    joints = {j.joint: j for j in report.limits.joints}
    assert set(joints) == set(svh.joint_names) | set(model.mimic_joints)
    master, mimic = joints[SVH_MASTER], joints[SVH_MIMIC]
    assert master.passed and master.master == '' and master.to_upper == pytest.approx(0.0)
    mult = model.mimic_joints[SVH_MIMIC][1]
    limit = model.joint(SVH_MIMIC).upper
    assert mimic.master == SVH_MASTER and not mimic.passed
    assert mimic.to_upper == pytest.approx(limit - mult * model.upper[k])     # -0.061 rad
    first = int(np.argmax(mult * q[:, k] > limit + safety.BEYOND_TOLERANCE))
    assert mimic.failed_frames == ((first, len(time) - 1),)
    assert report.limits.failed == (SVH_MIMIC,)
    # The master kept 0.1 rad inside the mimic's limit passes; the command line says which
    # joint is a mimic joint and what drives it.
    q[:, k] = np.minimum(q[:, k], (limit - 0.1) / mult)
    assert safety.check_trajectory(svh, time, q, margin=0.0).limits.passed
    q[-1, k] = model.upper[k]
    path = tmp_path / 'svh.csv'
    np.savetxt(path, np.column_stack([time, q]), delimiter=',',
               header='time,' + ','.join(svh.joint_names), comments='')
    status, out, _ = run_tool(capsys, 'retarget', '--robot', 'svh_right', '--robot-urdf',
                              SVH_URDF, '--joints', path, '--check', '--margin', '0',
                              '--json', tmp_path / 'svh.json')
    assert status == CHECK_FAILED
    # (the last frame's jump also fails the velocity check)
    assert verdict(out).startswith(f'FAIL: svh_right: limit margin 0 rad ({SVH_MIMIC});')
    row = next(ln for ln in out.splitlines() if ln.startswith(f'{SVH_MIMIC} '))
    assert f'(mimic of {SVH_MASTER})' in row and row.endswith('FAIL frames 50')
    data = json.loads((tmp_path / 'svh.json').read_text())
    entry = next(j for j in data['limits']['joints'] if j['joint'] == SVH_MIMIC)
    assert entry['mimic_of'] == SVH_MASTER and not entry['passed']


def test_velocity_counts_frames_and_rejects_bad_time():
    time = np.array([0.0, 0.1, 0.2, 0.3])
    q = np.array([[0.0], [0.05], [0.25], [0.26]])
    check = safety.check_velocity(q, time, ['a'], np.array([5.0]), max_velocity=1.0)
    j = check.joints[0]
    assert j.limit == 1.0 and j.max_speed == pytest.approx(2.0) and j.frame_of_max == 2
    assert j.failed_frames == ((2, 2),) and check.rate == pytest.approx(10.0)
    assert safety.check_velocity(q, time, ['a'], np.array([2.5]), 3.0).passed
    assert not safety.check_velocity(q, time, ['a'], np.array([1.5]), 3.0).passed  # URDF's
    with pytest.raises(ValueError, match='time does not increase at frame 2'):
        safety.check_velocity(q, np.array([0.0, 0.1, 0.1, 0.2]), ['a'], np.array([1.0]))
    with pytest.raises(ValueError, match="joint 'a' is not finite in frame 1"):
        safety.check_velocity(np.array([[0.0], [np.nan]]), time[:2], ['a'], np.array([1.0]))


def test_tips_pinches_are_apart():
    tips = np.zeros((3, 3, 3))
    tips[:, 1, 0] = [0.05, 0.015, 0.05]       # index: touches the thumb in frame 1
    tips[:, 2, 0] = [0.1, 0.1, 0.065]         # middle: touches the index in frame 2
    check = safety.check_tips(tips, ['thumb', 'index', 'middle'], radius=0.01)
    pairs = {p.name: p for p in check.pairs}
    assert pairs['thumb-index'].pinch and pairs['thumb-index'].overlap_frames == ((1, 1),)
    assert pairs['index-middle'].overlap_frames == ((2, 2),)
    assert check.failed == ('index-middle',) and check.pinch_frames == 1
    assert check.finger_overlap_frames == 1
    assert check.closest.name == 'thumb-index'
    assert check.closest.min_distance == pytest.approx(0.015)


def test_frame_ranges():
    mask = np.array([1, 1, 0, 1, 0, 0, 1], dtype=bool)
    assert safety.frame_ranges(mask) == ((0, 1), (3, 3), (6, 6))
    assert safety.ranges_text(safety.frame_ranges(mask), most=2) == '0-1, 3, ...'
    assert safety.frame_ranges(np.zeros(3, dtype=bool)) == ()


def test_default_max_velocity_is_the_nodes():
    """The node's documented max_velocity default (test_docs ties the docs to the node)."""
    text = (ROOT / 'docs/retargeting.md').read_text(encoding='utf-8')
    cell = re.search(r'^\| `max_velocity` \| ([0-9.]+) rad/s \|', text, re.M).group(1)
    assert float(cell) == safety.DEFAULT_MAX_VELOCITY


def test_smoothing_of_the_configuration_is_applied_unless_turned_off(work):
    # The configuration's One-Euro filter (retargeting.smoothing; its effect is tested in
    # test_smoothing.py) is applied to the human input unless --no-smoothing: the commands
    # differ, by no more than the filter's lag allows.
    commands = {}
    for flag in ([], ['--no-smoothing']):
        out = work / f'smooth{len(flag)}'
        main(['retarget', *map(str, ROBOT), '--task', 'D2', '--duration', '2', '--seed', '2',
              '--check', '--output', str(out), *flag])
        commands[bool(flag)] = np.loadtxt(out / 'joints.csv', delimiter=',', skiprows=1)
    smoothed, raw = commands[False], commands[True]
    np.testing.assert_array_equal(smoothed[:, 0], raw[:, 0])
    difference = np.abs(smoothed[:, 1:] - raw[:, 1:])
    assert difference.max() > 1e-3
    assert np.median(difference) < 0.05
