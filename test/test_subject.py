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
Subject identification from motion, judged against the independent simulator's truth.

Every subject here is a ``simulator.random_subject``: bones that deviate per bone from the
anthropometric table, skin offsets that differ from the defaults, and (``oblique``) joint axes
that are not the D-H table's. Identification sees only the markers and a hand length measured
with an error; the judging trials are other motions with other seeds, never used to identify.
"""

from hand_kinematics.identification import identify
from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
from hand_kinematics.model.names import CORS, DIGIT_CHAINS, JOINTS, landmark_index
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.refinement import DEFAULT_ITERATIONS
from hand_kinematics.simulator import (
    PROTOCOL_TASKS, random_subject, simulate, simulate_sequence)
from hand_kinematics.subject import IdentificationError, identify_subject, reference_check
import numpy as np
import pytest

RATE = 50.0
#: Short protocol trials (s) at RATE: enough for every requirement at 50 Hz.
DURATIONS = {'MCP': 8.0, 'CURL': 9.0, 'SPREAD': 4.0, 'THUMB': 6.0}
FLEX = [JOINTS.index(j) for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]
HL_ERROR = 0.002   # the hand length "measured with a ruler" (m)


def _protocol(subject, side, noise, seed, tasks=PROTOCOL_TASKS):
    kw = {'side': side, 'noise': noise, 'subject': subject, 'rate': RATE}
    s1 = simulate('S1', duration=1.0, seed=seed, **kw)
    trials = [simulate(t, duration=DURATIONS[t], seed=seed + 1 + i, **kw)
              for i, t in enumerate(tasks)]
    return s1, trials


def _judge(subject, side, noise, seed):
    """Judging trials: a grasp sequence and a free motion, other seeds."""
    kw = {'side': side, 'noise': noise, 'subject': subject, 'rate': RATE}
    return [simulate_sequence(('D2', 'D3'), durations=(4.0, 4.0), seed=seed, **kw),
            simulate('ROM', duration=10.0, seed=seed + 1, **kw)]


def _errors(cal, trials, refine_steps):
    """Return the RMS CoR error (m), PIP/DIP error (rad) and marker error (m) of trials."""
    cor, flex, marker = [], [], []
    for t in trials:
        r = HandPipeline(cal, refine_steps=refine_steps).process(t.markers)
        cor.append(np.linalg.norm(r.cors - t.cors, axis=-1).ravel())
        flex.append((r.q - t.q)[:, FLEX].ravel())
        marker.append(r.errors[np.isfinite(r.errors)])
    rms = [float(np.sqrt(np.nanmean(np.concatenate(v) ** 2))) for v in (cor, flex, marker)]
    return rms


def _true_bones(subject):
    return {f'{d}.l_{b}': subject.bone_lengths[d][b]
            for d, chain in DIGIT_CHAINS.items() for b in chain.bones}


@pytest.fixture(scope='module')
def noise_free():
    subject = random_subject(21, bone_sd=0.06, offset_sd=0.002)
    s1, trials = _protocol(subject, 'right', 0.0, 100)
    ident = identify_subject(s1.markers, [t.markers for t in trials],
                             subject.hand_length + HL_ERROR, side='right',
                             names=list(PROTOCOL_TASKS))
    return subject, s1, ident


@pytest.fixture(scope='module')
def noisy_left():
    subject = random_subject(22, bone_sd=0.06, offset_sd=0.002)
    s1, trials = _protocol(subject, 'left', 0.0003, 200)
    ident = identify_subject(s1.markers, [t.markers for t in trials],
                             subject.hand_length - HL_ERROR, side='left')
    return subject, s1, ident


def test_noise_free_subject_is_identified(noise_free):
    """Bones, skin offsets and CoRs of an unknown subject come out as simulated."""
    subject, _, ident = noise_free
    cal = ident.calibration
    assert cal.method == 'motion'
    est = {e.name: e for e in ident.estimates}
    bones = _true_bones(subject)
    errors = np.array([est[name].value - true for name, true in bones.items()])
    table = bone_lengths_from_hand_length(subject.hand_length + HL_ERROR)
    table_errors = np.array([table[n.split('.')[0]][n.split('.l_')[1]] - true
                             for n, true in bones.items()])
    assert np.sqrt(np.mean(errors ** 2)) < 0.0005          # m; the table is off by mm
    assert np.sqrt(np.mean(table_errors ** 2)) > 0.002
    offsets = np.array([est[f'{c}.h'].value - subject.offsets[c] for c in CORS])
    assert np.abs(offsets).max() < 0.0005
    # Judged on other motions: the refined estimate is exact, the closed form close.
    cor, flex, marker = _errors(cal, _judge(subject, 'right', 0.0, 300), DEFAULT_ITERATIONS)
    assert cor < 0.0002 and flex < np.radians(0.3) and marker < 0.0001
    # Short trials barely cup the palm: only the palm arc may stay near its prior.
    assert {e.name for e in ident.undetermined} <= {'ring.l_mc', 'little.l_mc'}
    assert ident.coverage.complete


def test_reference_posture_is_zero(noise_free):
    """Processing S1 with the calibration made from it gives q = 0 (the thumb too)."""
    _, s1, ident = noise_free
    refined = reference_check(ident.calibration, s1.markers, DEFAULT_ITERATIONS)
    assert np.abs(refined.q_mean).max() < np.radians(0.1)
    closed = reference_check(ident.calibration, s1.markers, 0)
    assert np.abs(closed.q_mean).max() < np.radians(1.0)
    assert closed.marker_rms < 0.0005


def test_noisy_left_subject(noisy_left):
    """Left hand, 0.3 mm noise: sub-millimetre CoRs, the noise measured, honest sds."""
    subject, _, ident = noisy_left
    cal = ident.calibration
    assert abs(cal.identification['marker_noise'] - 0.0003) < 0.00005
    est = {e.name: e for e in ident.estimates}
    z = np.array([(est[n].value - true) / est[n].sd for n, true in _true_bones(subject).items()])
    assert np.sqrt(np.mean(z ** 2)) < 3.0        # the posterior sd is of the right size
    judge = _judge(subject, 'left', 0.0003, 400)
    cor, flex, marker = _errors(cal, judge, DEFAULT_ITERATIONS)
    assert cor < 0.001 and flex < np.radians(2.0) and marker < 0.0007
    # The paper's table-based identification of the same subject, for comparison.
    table = identify(ident_reference(noisy_left), subject.hand_length - HL_ERROR, 'left')
    cor_t, flex_t, _ = _errors(table, judge, 0)
    assert cor < 0.5 * cor_t and flex < flex_t


def ident_reference(case):
    """Return the reference trial of a fixture (for the table-based comparison)."""
    return case[1].markers


def test_oblique_axes_are_followed():
    """Non-ideal joint axes (oblique, not perpendicular, tilted ring/little): tilts fitted."""
    subject = random_subject(23, bone_sd=0.06, offset_sd=0.002, oblique=True)
    s1, trials = _protocol(subject, 'right', 0.0, 500)
    ident = identify_subject(s1.markers, [t.markers for t in trials], subject.hand_length,
                             side='right')
    cal = ident.calibration
    assert cal.tilted
    cor, flex, _ = _errors(cal, _judge(subject, 'right', 0.0, 600), DEFAULT_ITERATIONS)
    assert cor < 0.0015 and flex < np.radians(2.0)
    est = {e.name: e for e in ident.estimates}
    for digit in ('ring', 'little'):      # the palm arc does not drift to fake the tilts
        assert abs(est[f'{digit}.l_mc'].value - subject.bone_lengths[digit]['mc']) < 0.003


def test_missing_motion_is_named():
    """Without the thumb task the thumb stays at its priors, and the report says so."""
    subject = random_subject(24, bone_sd=0.06)
    s1, trials = _protocol(subject, 'right', 0.0002, 700, tasks=('MCP', 'CURL'))
    ident = identify_subject(s1.markers, [t.markers for t in trials], subject.hand_length)
    undetermined = {e.name for e in ident.undetermined}
    assert {'thumb.l_mc', 'thumb.l_pp'} & undetermined
    assert all(n.startswith('thumb') or '_cmc.' in n or n.endswith(('l_mc', '_abd'))
               or 'little' in n or 'ring' in n or 'index' in n or 'middle' in n
               for n in undetermined)
    text = ' '.join(ident.warnings)
    assert 'THUMB' in text and 'SPREAD' in text
    assert 'thumb' in ident.coverage.summary()


@pytest.fixture(scope='module')
def bad_case():
    subject = random_subject(25, bone_sd=0.05)
    s1, trials = _protocol(subject, 'right', 0.0002, 800)
    return subject, s1, trials


def test_moving_reference_is_refused(bad_case):
    _, _, trials = bad_case
    with pytest.raises(IdentificationError, match='reference.*not still.*marker'):
        identify_subject(trials[0].markers, [t.markers for t in trials], 0.18)


def test_too_little_motion_is_refused(bad_case):
    _, s1, _ = bad_case
    still = np.concatenate([s1.markers] * 4)
    with pytest.raises(IdentificationError, match='too little motion'):
        identify_subject(s1.markers, [still], 0.18, names=['still.csv'])


def test_trial_of_the_other_hand_is_refused(bad_case):
    subject, s1, trials = bad_case
    left = simulate('MCP', side='left', subject=subject, rate=RATE, duration=4.0, seed=9)
    with pytest.raises(IdentificationError, match='left_mcp.csv.*left hand'):
        identify_subject(s1.markers, [t.markers for t in trials] + [left.markers], 0.18,
                         names=list(PROTOCOL_TASKS) + ['left_mcp.csv'])


def test_swapped_markers_are_named(bad_case):
    _, s1, trials = bad_case
    swapped = trials[1].markers.copy()
    a, b = landmark_index('PIP3'), landmark_index('PIP4')
    swapped[:, [a, b]] = swapped[:, [b, a]]
    with pytest.raises(IdentificationError, match='curl.csv.*PIP3 and PIP4 look swapped'):
        identify_subject(s1.markers, [trials[0].markers, swapped, trials[2].markers,
                                      trials[3].markers], 0.18,
                         names=['mcp.csv', 'curl.csv', 'spread.csv', 'thumb.csv'])


def test_occluded_stretch_is_reported_and_worked_around(bad_case):
    subject, s1, trials = bad_case
    occluded = trials[1].markers.copy()
    n = len(occluded)
    occluded[n // 3:n // 3 + n // 4, landmark_index('DIP4')] = np.nan
    ident = identify_subject(s1.markers, [trials[0].markers, occluded, trials[2].markers,
                                          trials[3].markers], subject.hand_length,
                             names=['mcp.csv', 'curl.csv', 'spread.csv', 'thumb.csv'])
    assert any('curl.csv' in w and 'ring' in w and 'occluded' in w for w in ident.warnings)
    est = {e.name: e for e in ident.estimates}
    assert abs(est['ring.l_mp'].value - subject.bone_lengths['ring']['mp']) < 0.001


def test_digit_missing_throughout_is_refused(bad_case):
    _, s1, trials = bad_case
    dyn = [t.markers.copy() for t in trials]
    for d in dyn:
        d[:, landmark_index('Tip5')] = np.nan
    with pytest.raises(IdentificationError, match='little'):
        identify_subject(s1.markers, dyn, 0.18)


def test_without_dynamic_trials_is_refused(bad_case):
    _, s1, _ = bad_case
    with pytest.raises(IdentificationError, match='dynamic trials'):
        identify_subject(s1.markers, [], 0.18)
