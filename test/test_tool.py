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
The ``hand_kinematics_tool`` command line, run in-process on real files in tmp_path.

Accuracy is checked against the simulator's ground truth (the truth CSV), never against the
estimator's own forward model.
"""

import json
from pathlib import Path
import subprocess
import sys

from hand_kinematics.io.markers_csv import read_marker_csv, write_marker_csv
from hand_kinematics.io.results_csv import read_result_csv, read_truth_csv, RESULT_COLUMNS
from hand_kinematics.model.names import CORS, JOINTS, LANDMARKS
from hand_kinematics.pipeline import RECONSTRUCTED
from hand_kinematics.refinement import DEFAULT_ITERATIONS
from hand_kinematics.tools.cli import _COMMANDS, main
import numpy as np
import pytest
from tool_helpers import run_tool

EZC3D_REASON = 'ezc3d is not installed (the project venv has it: scripts/setup_venv.sh)'

HL = '0.1838'
FINGER_FLEX = [j for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """Simulate S1 and D2 (noise-free and noisy, seeded) and identify; return the folder."""
    d = tmp_path_factory.mktemp('tool')
    assert main(['simulate', '--task', 'S1', '--duration', '0.5', '--rate', '50', '--seed', '4',
                 '--output', str(d / 's1.csv')]) == 0
    assert main(['simulate', '--task', 'D2', '--duration', '4', '--rate', '50', '--seed', '4',
                 '--output', str(d / 'd2.csv'), '--truth', str(d / 'd2_truth.csv')]) == 0
    assert main(['simulate', '--task', 'D2', '--duration', '4', '--rate', '50', '--seed', '6',
                 '--noise', '0.0005', '--output', str(d / 'd2_noisy.csv'),
                 '--truth', str(d / 'd2_noisy_truth.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length', HL,
                 '--output', str(d / 'cal.yaml')]) == 0
    return d


def test_commands_are_listed():
    assert _COMMANDS[:4] == ('simulate', 'identify', 'process', 'evaluate')


def test_simulate_writes_truth_columns(work):
    header = (work / 'd2_truth.csv').read_text().splitlines()[0].split(',')
    assert header[:27] == ['time'] + list(JOINTS)
    assert f'cor_{CORS[0]}_x' in header and header[-3:] == ['tip_little_x', 'tip_little_y',
                                                            'tip_little_z']


def test_process_matches_simulator_truth(work, capsys):
    out_csv = work / 'result.csv'
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'd2.csv', '--output', out_csv)
    assert status == 0, err
    assert 'frames: 201' in out and 'marker error' in out
    assert f'estimate: refined (at most {DEFAULT_ITERATIONS} Gauss-Newton step(s)' in out
    assert 'circles (closed form): the circles met at every CoR in every frame' in out
    header = out_csv.read_text().splitlines()[0].split(',')
    assert tuple(header) == RESULT_COLUMNS
    result = read_result_csv(out_csv)
    truth = read_truth_csv(work / 'd2_truth.csv')
    # The trial flexes the fingers by tens of degrees: the check is not trivial.
    idx = [JOINTS.index(j) for j in FINGER_FLEX]
    assert np.degrees(np.ptp(truth['q'][:, idx], axis=0)).min() > 10.0
    q_err = np.degrees(np.abs(result['q'][:, idx] - truth['q'][:, idx]))
    assert q_err.max() < 0.5
    cor_err = np.linalg.norm(result['cors'] - truth['cors'], axis=-1)
    assert cor_err.max() < 0.5e-3


def test_identify_with_dynamic_prints_regression(work, capsys):
    status, out, err = run_tool(capsys, 'identify', '--reference', work / 's1.csv',
                                '--dynamic', work / 'd2.csv', '--hand-length', HL,
                                '--method', 'table', '--degree', '1',
                                '--output', work / 'cal_dyn.yaml')
    assert status == 0, err
    assert 'method table' in out and 'warning: table-based identification' in out
    assert 'q-Q regression' in out and 'intercept (deg)' in out and 'R^2' in out
    assert 'index_pip_flex' in out
    assert 'BH_R_BT' in out and 'ring' in out and 'little' in out and '(mm)' in out
    assert (work / 'cal_dyn.yaml').is_file()


def test_evaluate_tables_and_json(work, capsys):
    status, out, err = run_tool(capsys, 'evaluate', '--calibration', work / 'cal.yaml',
                                '--input', work / 'd2.csv', '--truth', work / 'd2_truth.csv',
                                '--json', work / 'eval.json')
    assert status == 0, err
    assert 'marker error' in out and 'CoR error' in out and 'joint angle error' in out
    doc = json.loads((work / 'eval.json').read_text())
    assert set(doc['markers']) == set(RECONSTRUCTED) | {'overall'}
    assert doc['cors']['overall']['max_mm'] < 0.5
    assert doc['joints']['index_pip_flex']['max_deg'] < 0.5


def test_process_refine_steps(work, capsys):
    """--refine-steps 0 is the closed form, the default refines: both run, same CSV columns."""
    results = {}
    for steps in ('0', None):
        out_csv = work / f'noisy_{steps}.csv'
        extra = [] if steps is None else ['--refine-steps', steps]
        status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                    '--input', work / 'd2_noisy.csv', '--output', out_csv,
                                    *extra)
        assert status == 0, err
        assert tuple(out_csv.read_text().splitlines()[0].split(',')) == RESULT_COLUMNS
        results[steps] = (out, read_result_csv(out_csv))
    closed, refined = results['0'][0], results[None][0]
    assert "estimate: closed form (the paper's method" in closed
    assert 'independent validation of the closed form' in closed
    assert 'fitted residual' not in closed
    assert f'estimate: refined (at most {DEFAULT_ITERATIONS} Gauss-Newton step(s) per frame' \
        in refined
    assert 'a fitted residual of the refinement, not the independent validation' in refined
    for out in (closed, refined):
        gaps = [line for line in out.splitlines() if line.startswith('circles (closed form)')]
        assert gaps, out
    # Refined angles are at least as close to the simulator's truth as the closed form.
    truth = read_truth_csv(work / 'd2_noisy_truth.csv')
    idx = [JOINTS.index(j) for j in FINGER_FLEX]

    def rms(result, columns=slice(None)):
        err = np.degrees(result['q'][:, columns] - truth['q'][:, columns])
        return float(np.sqrt(np.nanmean(err ** 2)))

    q_closed, q_refined = results['0'][1], results[None][1]
    assert rms(q_closed) > 0.2  # the noise matters: the comparison is not trivial
    assert rms(q_refined) <= rms(q_closed) + 0.02
    assert rms(q_refined, idx) <= rms(q_closed, idx) + 0.02


def test_evaluate_refine_steps(work, capsys):
    docs = {}
    for steps in ('0', '3'):
        status, out, err = run_tool(capsys, 'evaluate', '--calibration', work / 'cal.yaml',
                                    '--input', work / 'd2_noisy.csv',
                                    '--truth', work / 'd2_noisy_truth.csv',
                                    '--refine-steps', steps, '--json', work / f'e{steps}.json')
        assert status == 0, err
        docs[steps] = (out, json.loads((work / f'e{steps}.json').read_text()))
    assert 'estimate: closed form' in docs['0'][0]
    assert 'estimate: refined (at most 3 Gauss-Newton step(s)' in docs['3'][0]
    assert 'not the independent validation' in docs['3'][0]
    assert docs['0'][1]['estimate'] == {'refine_steps': 0, 'fitted': False}
    assert docs['3'][1]['estimate'] == {'refine_steps': 3, 'fitted': True}
    assert set(docs['0'][1]['cor_gaps']) == set(CORS)
    closed = docs['0'][1]['joints']['overall']['rms_deg']
    assert docs['3'][1]['joints']['overall']['rms_deg'] <= closed + 0.02


@pytest.mark.parametrize('steps', ['-1', '51', 'two'])
def test_refine_steps_out_of_range_is_a_usage_error(work, capsys, steps):
    for command in ('process', 'evaluate'):
        argv = [command, '--calibration', work / 'cal.yaml', '--input', work / 'd2.csv']
        if command == 'process':
            argv += ['--output', work / 'x.csv']
        status, out, err = run_tool(capsys, *argv, '--refine-steps', steps)
        assert status == 2 and '--refine-steps' in err, err
    assert not (work / 'x.csv').exists()


def test_c3d_end_to_end(work, capsys):
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import write_c3d
    time, markers = read_marker_csv(work / 'd2.csv')
    labels = [f'Subject:{lab}' for lab in LANDMARKS]
    write_c3d(work / 'd2.c3d', time, markers, units='mm', labels=labels)
    s1_time, s1_markers = read_marker_csv(work / 's1.csv')
    write_c3d(work / 's1.c3d', s1_time, s1_markers, units='m')
    status, out, err = run_tool(capsys, 'identify', '--reference', work / 's1.c3d',
                                '--hand-length', HL, '--output', work / 'cal_c3d.yaml')
    assert status == 0, err
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal_c3d.yaml',
                                '--input', work / 'd2.c3d', '--output', work / 'c3d.csv')
    assert status == 0, err
    result = read_result_csv(work / 'c3d.csv')
    truth = read_truth_csv(work / 'd2_truth.csv')
    assert np.degrees(np.nanmax(np.abs(result['q'] - truth['q']))) < 0.5
    assert np.nanmax(np.linalg.norm(result['cors'] - truth['cors'], axis=-1)) < 0.5e-3


def test_missing_digit_markers_are_skipped(work, capsys):
    time, markers = read_marker_csv(work / 'd2.csv')
    markers[10:22, LANDMARKS.index('DIP2')] = np.nan
    write_marker_csv(work / 'gaps.csv', time, markers)
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'gaps.csv', '--output', work / 'gaps_r.csv')
    assert status == 0, err
    assert 'index: 12 frames skipped (missing markers)' in out
    assert 'middle:' not in out
    rows = (work / 'gaps_r.csv').read_text().splitlines()
    header = rows[0].split(',')
    row = rows[1 + 15].split(',')  # frame 15
    cell = dict(zip(header, row))
    assert cell['index_pip_flex'] == '' and cell['cor_index_pip_x'] == ''
    assert cell['err_DIP2'] == ''
    assert cell['middle_pip_flex'] != '' and cell['thumb_ip_flex'] != ''
    assert cell['cor_little_dip_z'] != ''
    assert dict(zip(header, rows[1 + 30].split(',')))['index_pip_flex'] != ''


def _assert_user_error(status, err, *words):
    assert status == 2
    assert 'Traceback' not in err
    assert err.startswith('hand_kinematics_tool ')
    assert ': error: ' in err
    for word in words:
        assert word in err, err


def test_user_error_missing_file(work, capsys):
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'nope.csv', '--output', work / 'x.csv')
    _assert_user_error(status, err, 'process', 'nope.csv')


def test_user_error_corrupt_calibration_names_field(work, capsys):
    text = (work / 'cal.yaml').read_text()
    assert 'hand_length:' in text
    bad = work / 'bad_cal.yaml'
    bad.write_text(text.replace('hand_length:', 'hand_length: oops #', 1))
    status, out, err = run_tool(capsys, 'process', '--calibration', bad,
                                '--input', work / 'd2.csv', '--output', work / 'x.csv')
    _assert_user_error(status, err, 'hand_length')
    bad.write_text('side: right\n  : : [\n')
    status, out, err = run_tool(capsys, 'evaluate', '--calibration', bad,
                                '--input', work / 'd2.csv')
    _assert_user_error(status, err, 'YAML')
    assert len(err.strip().splitlines()) == 1, err       # PyYAML's message spans lines


def test_user_error_millimetres(work, capsys):
    time, markers = read_marker_csv(work / 'd2.csv')
    write_marker_csv(work / 'mm.csv', time, markers * 1000.0)
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'mm.csv', '--output', work / 'x.csv')
    _assert_user_error(status, err, 'millimetres')
    status, out, err = run_tool(capsys, 'identify', '--reference', work / 's1.csv',
                                '--hand-length', '183.8', '--output', work / 'x.yaml')
    _assert_user_error(status, err, 'millimetres')


def test_user_error_missing_columns(work, capsys):
    lines = (work / 's1.csv').read_text().splitlines()
    cut = [','.join(line.split(',')[:-3]) for line in lines]  # drop Tip5_x/_y/_z
    (work / 'cut.csv').write_text('\n'.join(cut) + '\n')
    status, out, err = run_tool(capsys, 'identify', '--reference', work / 'cut.csv',
                                '--hand-length', HL, '--output', work / 'x.yaml')
    _assert_user_error(status, err, 'identify', "the reference has no data for little: ['Tip5']")
    assert not (work / 'x.yaml').exists()


def test_usage_error_returns_2(capsys):
    status, out, err = run_tool(capsys, 'simulate', '--task', 'S9', '--output', 'x.csv')
    assert status == 2 and 'invalid choice' in err


def test_installed_console_script_help():
    script = Path(sys.prefix) / 'bin' / 'hand_kinematics_tool'
    if not script.exists():
        script = Path(__file__).resolve().parent.parent / '.venv' / 'bin' / 'hand_kinematics_tool'
    assert script.exists(), 'the console script is not installed (scripts/setup_venv.sh)'
    done = subprocess.run([str(script), '--help'], capture_output=True, text=True, timeout=60,
                          check=False)
    assert done.returncode == 0, done.stderr
    for name in ('simulate', 'identify', 'process', 'evaluate'):
        assert name in done.stdout


def test_simulate_a_random_subject(tmp_path, capsys):
    """``--subject N``: the same subject's bones in every trial, not the table hand."""
    from hand_kinematics.simulator import random_subject, simulate
    for name, extra in (('table.csv', []), ('s7.csv', ['--subject', '7']),
                        ('s7b.csv', ['--subject', '7', '--seed', '3'])):
        status, out, err = run_tool(capsys, 'simulate', '--task', 'S1', '--duration', '0.2',
                                    '--rate', '20', '--output', tmp_path / name, *extra)
        assert status == 0, err
    _, table = read_marker_csv(tmp_path / 'table.csv')
    _, s7 = read_marker_csv(tmp_path / 's7.csv')
    expected = simulate('S1', duration=0.2, rate=20.0, subject=random_subject(7, bone_sd=0.06))
    np.testing.assert_allclose(s7, expected.markers, atol=1e-9)
    assert np.abs(s7 - table).max() > 1e-3
    status, _, err = run_tool(capsys, 'simulate', '--task', 'S1', '--oblique',
                              '--output', tmp_path / 'x.csv')
    assert status == 2 and '--subject' in err


# ------------------------------------------ issue 11: missing digits, labels, plausibility

RING = [LANDMARKS.index(n) for n in ('MCP4', 'PIP4', 'DIP4', 'Tip4')]
RING_JOINTS = [j for j, name in enumerate(JOINTS) if name.startswith('ring_')]
OTHER_JOINTS = [j for j, name in enumerate(JOINTS) if not name.startswith('ring_')]


def _body_markers(n, count, seed, near=0.2, far=0.5):
    """Markers of another body: fixed points ``near``-``far`` m off per axis, swaying 2 cm."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(near, far, (count, 3)) * rng.choice([-1.0, 1.0], (count, 3))
    sway = 0.02 * np.sin(np.linspace(0, 6, n))[:, None, None] * rng.normal(size=(1, count, 3))
    return base[None] + sway


def test_process_a_trial_without_a_digits_labels(work, capsys, caplog):
    """Defect 13: the little finger's columns are absent; the other digits are processed."""
    lines = (work / 'd2.csv').read_text().splitlines()
    header = lines[0].split(',')
    drop = {i for i, c in enumerate(header) if c.split('_')[0] in ('MCP5', 'PIP5', 'DIP5',
                                                                   'Tip5')}
    cut = [','.join(c for i, c in enumerate(line.split(',')) if i not in drop) for line in lines]
    (work / 'no_little.csv').write_text('\n'.join(cut) + '\n')
    with caplog.at_level('WARNING'):
        status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                    '--input', work / 'no_little.csv',
                                    '--output', work / 'no_little_r.csv')
    assert status == 0, err
    assert ("little: no point for ['MCP5', 'PIP5', 'DIP5', 'Tip5']: that digit is invalid "
            '(NaN) in every frame') in caplog.text
    assert 'little: 201 frames skipped (missing markers)' in out and 'ring:' not in out
    result = read_result_csv(work / 'no_little_r.csv')
    truth = read_truth_csv(work / 'd2_truth.csv')
    little = [j for j, name in enumerate(JOINTS) if name.startswith('little_')]
    assert np.isnan(result['q'][:, little]).all()
    rest = [j for j in range(len(JOINTS)) if j not in little]
    assert np.degrees(np.abs(result['q'][:, rest] - truth['q'][:, rest])).max() < 0.5


def test_process_a_c3d_without_the_thumb_and_without_the_palm(work, capsys, caplog):
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import write_c3d
    time, markers = read_marker_csv(work / 'd2.csv')
    thumb = ('BT0', 'BTx', 'BTy', 'MCP1', 'IP1', 'Tip1')
    keep = [i for i, n in enumerate(LANDMARKS) if n not in thumb]
    write_c3d(work / 'no_thumb.c3d', time, markers[:, keep], units='mm',
              labels=[f'Sub:{LANDMARKS[i]}' for i in keep])
    with caplog.at_level('WARNING'):
        status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                    '--input', work / 'no_thumb.c3d',
                                    '--output', work / 'no_thumb.csv')
    assert status == 0, err
    assert "thumb: no point for ['BT0', 'BTx', 'BTy', 'MCP1', 'IP1', 'Tip1']" in caplog.text
    assert 'thumb: 201 frames skipped (missing markers)' in out
    result = read_result_csv(work / 'no_thumb.csv')
    assert np.isnan(result['thumb_ip_flex']).all() and np.isfinite(result['index_pip_flex']).all()
    keep = [i for i, n in enumerate(LANDMARKS) if n != 'BHx']
    write_c3d(work / 'no_palm.c3d', time, markers[:, keep], labels=[LANDMARKS[i] for i in keep])
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'no_palm.c3d', '--output', work / 'x.csv')
    _assert_user_error(status, err, "no point for the palm cluster ['BHx']", '--label-map')
    assert not (work / 'x.csv').exists()


def test_label_prefix_chooses_a_subject(work, capsys):
    lines = (work / 'd2.csv').read_text().splitlines()
    header = lines[0].split(',')
    n_cols = len(header) - 1
    left = [f'LHand:{c}' for c in header[1:]]
    right = [f'RHand:{c}' for c in header[1:]]
    body = []
    for line in lines[1:]:
        cells = line.split(',')
        shifted = [repr(float(c) + 1.0) if c else '' for c in cells[1:]]
        body.append(','.join(cells + shifted))
    assert len(left) == n_cols
    (work / 'two.csv').write_text('\n'.join([','.join(['time'] + right + left)] + body) + '\n')
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'two.csv', '--output', work / 'two_r.csv')
    _assert_user_error(status, err, 'ambiguous', 'RHand:BH0', 'LHand:BH0')
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'two.csv', '--output', work / 'two_r.csv',
                                '--label-prefix', 'RHand:')
    assert status == 0, err
    result = read_result_csv(work / 'two_r.csv')
    truth = read_truth_csv(work / 'd2_truth.csv')
    assert np.degrees(np.abs(result['q'] - truth['q'])).max() < 0.5


def test_one_digit_of_body_markers_is_gated(work, capsys):
    """Defect 12: the ring's labels carry markers of another body: NaN, counted, status 2."""
    time, markers = read_marker_csv(work / 'd2.csv')
    markers[:, RING] = markers[:, [LANDMARKS.index('BH0')]] + _body_markers(len(time), 4, 5)
    write_marker_csv(work / 'ring_body.csv', time, markers)
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'ring_body.csv', '--output', work / 'rb.csv')
    assert status == 2
    assert 'these markers do not fit this hand: check the label map (--label-map)' in err
    assert '201 of 201 frames' in err and 'ring 201' in err and 'Traceback' not in err
    assert 'ring: 201 frames implausible' in out and 'every digit valid' not in out
    assert 'index:' not in out
    # The CSV is written: the ring NaN (angles, CoRs and its marker errors), the rest right.
    result = read_result_csv(work / 'rb.csv')
    truth = read_truth_csv(work / 'd2_truth.csv')
    assert np.isnan(result['q'][:, RING_JOINTS]).all()
    assert np.isnan(result['err_Tip4']).all() and np.isnan(result['cor_ring_pip_x']).all()
    q_err = np.degrees(np.abs(result['q'][:, OTHER_JOINTS] - truth['q'][:, OTHER_JOINTS]))
    assert q_err.max() < 0.5
    # The marker error reported is the valid digits' (sub-millimetre here).
    line = next(x for x in out.splitlines() if x.startswith('marker error'))
    assert float(line.split('max ')[1].split()[0]) < 1.0, line
    # A few bad frames are counted but do not fail the trial.
    _, clean = read_marker_csv(work / 'd2.csv')
    clean[50:70, RING] = markers[50:70, RING]
    write_marker_csv(work / 'ring_some.csv', time, clean)
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'ring_some.csv', '--output', work / 'rs.csv')
    assert status == 0, err
    assert 'ring: 20 frames implausible' in out
    # --plausibility-limit 0: no gate, confident garbage (the old behaviour, on request).
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'ring_body.csv', '--output', work / 'rb0.csv',
                                '--plausibility-limit', '0')
    assert status == 0, err
    assert 'plausibility gate: off' in out
    assert np.isfinite(read_result_csv(work / 'rb0.csv')['q'][:, RING_JOINTS]).all()
    # A generous limit lets it through as well.
    status, out, err = run_tool(capsys, 'process', '--calibration', work / 'cal.yaml',
                                '--input', work / 'ring_body.csv', '--output', work / 'rb1.csv',
                                '--plausibility-limit', '5', '--refine-steps', '0')
    assert status == 0, err


def test_a_whole_trial_of_wrong_markers(work, capsys):
    """Defect 12: every label on markers of another body: nothing confident, status 2."""
    time, markers = read_marker_csv(work / 'd2.csv')
    wrong = markers[:, :1] + _body_markers(len(time), len(LANDMARKS), 9, 0.05, 0.2)
    edge = np.linalg.norm(wrong[:, 1] - wrong[:, 0], axis=-1)
    assert np.median(edge) < 0.5           # not mistaken for millimetres
    write_marker_csv(work / 'wrong.csv', time, wrong)
    for command in ('process', 'evaluate'):
        argv = [command, '--calibration', work / 'cal.yaml', '--input', work / 'wrong.csv']
        argv += (['--output', work / 'wrong_r.csv'] if command == 'process'
                 else ['--json', work / 'wrong.json'])
        status, out, err = run_tool(capsys, *argv)
        assert status == 2, (out, err)
        assert f'hand_kinematics_tool {command}: error: these markers do not fit this hand: ' \
            'check the label map (--label-map)' in err
        assert 'every digit valid' not in out
    result = read_result_csv(work / 'wrong_r.csv')
    assert np.isnan(result['q']).all() and np.isnan(result['errors']).all()
    doc = json.loads((work / 'wrong.json').read_text())
    assert doc['plausibility']['fails'] and doc['plausibility']['limit_mm'] == 50.0
    assert doc['plausibility']['implausible_frames'] == doc['plausibility']['judged_frames']
    assert doc['markers']['overall']['n'] == 0


def test_evaluate_counts_implausible_digits(work, capsys):
    status, out, err = run_tool(capsys, 'evaluate', '--calibration', work / 'cal.yaml',
                                '--input', work / 'ring_body.csv',
                                '--truth', work / 'd2_truth.csv', '--json', work / 'rb.json')
    assert status == 2 and 'check the label map' in err
    assert 'ring: 201 frames implausible' in out
    doc = json.loads((work / 'rb.json').read_text())
    assert doc['plausibility']['implausible_per_digit']['ring'] == 201
    assert doc['markers']['Tip4']['n'] == 0 and doc['markers']['Tip2']['max_mm'] < 1.0
    assert doc['joints']['index_pip_flex']['max_deg'] < 0.5


@pytest.mark.parametrize('limit', ['-0.01', 'x', 'nan', 'inf'])
def test_plausibility_limit_is_checked(work, capsys, limit):
    for command in ('process', 'evaluate'):
        argv = [command, '--calibration', work / 'cal.yaml', '--input', work / 'd2.csv']
        if command == 'process':
            argv += ['--output', work / 'x.csv']
        status, out, err = run_tool(capsys, *argv, '--plausibility-limit', limit)
        assert status == 2 and '--plausibility-limit' in err, err
    assert not (work / 'x.csv').exists()
