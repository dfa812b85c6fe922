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
``hand_kinematics_tool identify --method motion|table`` on a simulated subject's protocol.

The subject (``simulator.random_subject``) has bones and skin offsets that differ from the
anthropometric table and the packaged defaults. Its reference S1 and the calibration protocol
(MCP, CURL, SPREAD, THUMB) are simulated with marker noise, written as CSV, and identified
with the tool in-process. Accuracy is judged against the simulator's truth (its bone lengths
and truth CSV), never against the estimator's own model.
"""

import contextlib
import io
import json

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io.markers_csv import read_marker_csv, write_marker_csv
from hand_kinematics.io.results_csv import write_truth_csv
from hand_kinematics.model.names import DIGIT_CHAINS, LANDMARKS
from hand_kinematics.simulator import random_subject, simulate
from hand_kinematics.tools.cli import build_parser, main
from hand_kinematics.tools.cmd_identify import resolve_method
import numpy as np
import pytest
from tool_helpers import run_tool

#: The simulated person: bones 8 % off the table (per bone), offsets 2 mm off the defaults.
SUBJECT = random_subject(5, bone_sd=0.08, offset_sd=0.002)
RATE = 50.0
NOISE = 0.0003
#: Protocol tasks and durations (s). Coverage counts frames (``protocol.MIN_FRAMES``), so at
#: 50 Hz the slotted tasks need a little longer than at 100 Hz.
PROTOCOL = (('MCP', 7.0), ('CURL', 9.0), ('SPREAD', 4.0), ('THUMB', 5.0))
#: Dynamic frames that enter the bundle adjustment (of 1254 recorded): exercises --max-frames.
MAX_FRAMES = 900


def dynamic_args(d):
    """Return the ``--dynamic`` arguments of the protocol trials in ``d``."""
    return ['--dynamic'] + [d / f'{t.lower()}.csv' for t, _ in PROTOCOL]


def _write(path, trial):
    write_marker_csv(path, trial.time, trial.markers)
    return path


@pytest.fixture(scope='module')
def protocol_dir(tmp_path_factory):
    """Write the subject's S1, protocol, D2 and a left-hand trial; identify both ways."""
    d = tmp_path_factory.mktemp('identify')
    _write(d / 's1.csv', simulate('S1', duration=1.0, rate=RATE, seed=1, noise=NOISE,
                                  subject=SUBJECT))
    for i, (task, duration) in enumerate(PROTOCOL):
        trial = simulate(task, duration=duration, rate=RATE, seed=10 + i, noise=NOISE,
                         subject=SUBJECT)
        _write(d / f'{task.lower()}.csv', trial)
        write_truth_csv(d / f'{task.lower()}_truth.csv', trial)
    _write(d / 'd2.csv', simulate('D2', duration=3.0, rate=RATE, seed=20, noise=NOISE,
                                  subject=SUBJECT))
    _write(d / 'left_mcp.csv', simulate('MCP', duration=7.0, rate=RATE, seed=21, noise=NOISE,
                                        subject=SUBJECT, side='left'))
    # The CURL trial with the middle and ring PIP labels swapped (columns exchanged).
    time, markers = read_marker_csv(d / 'curl.csv')
    i3, i4 = LANDMARKS.index('PIP3'), LANDMARKS.index('PIP4')
    markers[:, [i3, i4]] = markers[:, [i4, i3]]
    write_marker_csv(d / 'curl_swapped.csv', time, markers)
    # Identify both ways once (module scope); keep the motion report for the tests.
    argv = ['identify', '--reference', d / 's1.csv', '--hand-length', SUBJECT.hand_length]
    motion = argv + dynamic_args(d) + ['--method', 'motion', '--max-frames', MAX_FRAMES,
                                       '--output', d / 'motion.yaml']
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in motion])
    assert status == 0, err.getvalue()
    assert main([str(a) for a in argv + ['--output', d / 'table.yaml']]) == 0
    return d, out.getvalue()


def _identify(capsys, d, *extra, output):
    return run_tool(capsys, 'identify', '--reference', d / 's1.csv', '--hand-length',
                    SUBJECT.hand_length, *extra, '--output', output)


def _bone_errors(cal):
    """Return every chain bone's length error (m) against the simulated subject."""
    return np.array([length - SUBJECT.bone_lengths[digit][bone]
                     for digit, dc in cal.digits.items()
                     for bone, length in zip(DIGIT_CHAINS[digit].bones, dc.bone_lengths)])


def _assert_user_error(status, err, *words):
    assert status == 2, err
    assert 'Traceback' not in err
    assert err.startswith('hand_kinematics_tool identify: error: '), err
    for word in words:
        assert str(word) in err, err


def _existing_output(path):
    """Write a sentinel calibration file at ``path``; return its bytes."""
    data = b'# an earlier calibration: identification must leave it alone\nside: right\n'
    path.write_bytes(data)
    return data


# ------------------------------------------------------------------ method resolution

def test_method_defaults_to_motion_with_dynamic_trials():
    assert resolve_method(None, ['mcp.csv']) == 'motion'
    assert resolve_method(None, []) == 'table'
    assert resolve_method('table', ['mcp.csv']) == 'table'
    assert resolve_method('motion', ['mcp.csv']) == 'motion'
    with pytest.raises(ValueError, match='--dynamic'):
        resolve_method('motion', [])
    args = build_parser().parse_args(['identify', '--reference', 's1.csv', '--hand-length',
                                      '0.18', '--output', 'c.yaml'])
    assert args.method is None and args.degree is None
    assert args.max_frames > 0 and 0 < args.stillness_threshold < 0.01


def test_motion_without_dynamic_is_a_user_error(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, '--method', 'motion', output=d / 'x.yaml')
    _assert_user_error(status, err, '--method motion', '--dynamic', 'docs/protocol.md')
    assert not (d / 'x.yaml').exists()


# ------------------------------------------------------------------- motion, the report

def test_identify_motion_writes_motion_calibration(protocol_dir):
    d, out = protocol_dir
    cal = load_calibration(d / 'motion.yaml')
    assert cal.method == 'motion'
    assert cal.identification['method'] == 'motion'
    assert 0.5 * NOISE < cal.identification['marker_noise'] < 2.0 * NOISE
    assert cal.info['dynamic_files'] == [str(d / f'{t.lower()}.csv') for t, _ in PROTOCOL]
    assert 'method motion' in out
    assert f'calibration: {d / "motion.yaml"}' in out


def test_identify_motion_prints_parameter_table(protocol_dir):
    d, out = protocol_dir
    for header in ('value (mm)', 'sd (mm)', 'prior (mm)', 'change (mm)'):
        assert header in out
    cal = load_calibration(d / 'motion.yaml')
    lines = out.splitlines()
    for name, entry in cal.identification['parameters'].items():
        row = [line for line in lines if line.split()[:1] == [name]]
        assert len(row) == 1, name
        cells = row[0].split()
        assert float(cells[1]) == pytest.approx(1000 * entry['value'], abs=0.006), name
        assert cells[-1] == 'determined', row
        undetermined = name in cal.identification['undetermined']
        assert (cells[-2] == 'NOT') == undetermined, row
    # Grouped by digit: each digit's caption line precedes its rows.
    captions = [i for i, line in enumerate(lines) if line.strip() in
                ('thumb', 'index', 'middle', 'ring', 'little')]
    assert len(captions) == 5
    # Centres have no table prior: '-' for the prior and the change.
    centre = next(line for line in lines if 'index_mcp.centre_x' in line).split()
    assert centre[3:5] == ['-', '-']


def test_identify_motion_prints_noise_frames_time_coverage_reference(protocol_dir):
    _, out = protocol_dir
    assert 'measured marker noise: 0.' in out and 'mm per coordinate' in out
    assert f'frames used: 51 reference, {MAX_FRAMES} of ' in out
    assert 'identification time: ' in out
    coverage = next(line for line in out.splitlines() if line.startswith('protocol coverage:'))
    assert 'checks' in coverage
    assert 'calibration protocol' in out  # Coverage.summary(), here or as a warning
    ref = next(line for line in out.splitlines() if line.startswith('reference check'))
    assert 'largest |mean q|' in ref and 'deg (' in ref and 'marker error RMS' in ref
    # Every warning of the identification is one line 'warning: ...'.
    warnings = [line for line in out.splitlines() if 'warning:' in line]
    assert warnings and all(line.startswith('warning: ') for line in warnings), warnings
    assert any('not determined by the motion' in line or 'calibration protocol' in line
               for line in warnings), warnings


def test_motion_bones_closer_to_the_subject_than_the_table(protocol_dir):
    d, _ = protocol_dir
    table = _bone_errors(load_calibration(d / 'table.yaml'))
    motion = _bone_errors(load_calibration(d / 'motion.yaml'))
    rms = lambda e: float(np.sqrt(np.mean(e * e)))  # noqa: E731
    # The subject's bones are 8 % off the table: the table errs by several mm.
    assert rms(table) > 0.003
    assert rms(motion) < 0.6 * rms(table)


def test_table_circles_miss_where_motion_circles_meet(protocol_dir, capsys):
    """The table model's circles miss in flexion (gap lines); the identified model's meet."""
    d, _ = protocol_dir
    errors = {}
    for method in ('table', 'motion'):
        status, out, err = run_tool(capsys, 'evaluate', '--calibration', d / f'{method}.yaml',
                                    '--input', d / 'mcp.csv', '--truth', d / 'mcp_truth.csv',
                                    '--refine-steps', '0', '--json', d / f'{method}.json')
        assert status == 0, err
        gaps = [line for line in out.splitlines() if line.startswith('circles (closed form)')]
        doc = json.loads((d / f'{method}.json').read_text())
        missed = {c: g for c, g in doc['cor_gaps'].items() if g['frames']}
        if missed:
            assert len(gaps) == len(missed)
            for line, (cor, g) in zip(gaps, missed.items()):
                assert f'{cor}: the circles did not meet in {g["frames"]} frames' in line
                assert f'largest gap {g["max_mm"]:.3f} mm' in line
        else:
            assert gaps == ['circles (closed form): the circles met at every CoR in every frame']
        errors[method] = (sum(g['frames'] for g in doc['cor_gaps'].values()),
                          doc['cors']['overall']['rms_mm'])
    assert errors['table'][0] > 0           # the gap lines appear for the table model
    assert errors['motion'][0] < errors['table'][0]
    assert errors['motion'][1] < 0.5 * errors['table'][1]


# ---------------------------------------------------------------------------- table

def test_identify_table_warns(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, output=d / 'table_again.yaml')
    assert status == 0, err
    assert load_calibration(d / 'table_again.yaml').method == 'table'
    warning = next(line for line in out.splitlines() if line.startswith('warning: table'))
    assert 'anthropometric table x hand length' in warning
    assert 'packaged defaults' in warning
    assert ('identify from motion with --dynamic trials of the calibration protocol '
            '(docs/protocol.md)') in warning
    assert 'reference check' in out and 'identified parameters' not in out


def test_identify_table_with_dynamic_trials(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, '--method', 'table', '--degree', '1',
                                 '--dynamic', d / 'mcp.csv', d / 'spread.csv',
                                 output=d / 'table_dyn.yaml')
    assert status == 0, err
    cal = load_calibration(d / 'table_dyn.yaml')
    assert cal.method == 'table' and cal.info['d_degree'] == 1
    assert 'q-Q regression' in out and 'warning: table-based identification' in out


def test_stillness_threshold_in_millimetres_is_refused(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, '--stillness-threshold', '3', output=d / 'x.yaml')
    _assert_user_error(status, err, '--stillness-threshold', 'millimetres')
    assert not (d / 'x.yaml').exists()


# ---------------------------------------------------------------- refused identifications

@pytest.mark.parametrize('method', ['motion', 'table'])
def test_moving_reference_is_refused_and_output_kept(protocol_dir, capsys, method):
    d, _ = protocol_dir
    output = d / f'kept_{method}.yaml'
    before = _existing_output(output)
    extra = dynamic_args(d) if method == 'motion' else []
    status, out, err = run_tool(capsys, 'identify', '--reference', d / 'd2.csv',
                                '--hand-length', SUBJECT.hand_length, '--method', method,
                                *extra, '--output', output)
    _assert_user_error(status, err, d / 'd2.csv', 'not still')
    assert any(f'marker {m} ' in err for m in LANDMARKS), err
    assert output.read_bytes() == before


def test_trial_of_the_other_hand_is_refused(protocol_dir, capsys):
    d, _ = protocol_dir
    output = d / 'kept_left.yaml'
    before = _existing_output(output)
    status, out, err = _identify(capsys, d, '--dynamic', d / 'mcp.csv', d / 'left_mcp.csv',
                                 d / 'curl.csv', d / 'spread.csv', d / 'thumb.csv',
                                 output=output)
    _assert_user_error(status, err, d / 'left_mcp.csv')
    assert str(d / 'mcp.csv:') not in err and str(d / 'curl.csv:') not in err
    assert output.read_bytes() == before


def test_trial_of_the_other_hand_is_named_as_such(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, '--dynamic', d / 'left_mcp.csv', d / 'curl.csv',
                                 d / 'spread.csv', d / 'thumb.csv', output=d / 'x_left.yaml')
    _assert_user_error(status, err, d / 'left_mcp.csv', 'left hand')


def test_swapped_labels_are_refused(protocol_dir, capsys):
    d, _ = protocol_dir
    output = d / 'kept_swap.yaml'
    before = _existing_output(output)
    status, out, err = _identify(capsys, d, '--dynamic', d / 'mcp.csv', d / 'curl_swapped.csv',
                                 d / 'spread.csv', d / 'thumb.csv', output=output)
    _assert_user_error(status, err, d / 'curl_swapped.csv', 'PIP4', 'middle', 'ring')
    assert output.read_bytes() == before


def test_swapped_labels_are_named(protocol_dir, capsys):
    d, _ = protocol_dir
    status, out, err = _identify(capsys, d, '--dynamic', d / 'mcp.csv', d / 'curl_swapped.csv',
                                 d / 'spread.csv', d / 'thumb.csv', output=d / 'x_swap.yaml')
    _assert_user_error(status, err, d / 'curl_swapped.csv', 'PIP3', 'PIP4')
