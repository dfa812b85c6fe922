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
"""Identification from S1 (and dynamic trials), checked against the simulator's truth."""

import copy
import pickle

from hand_kinematics.identification import (
    default_calibration, identify, identify_dynamic, identify_reference)
from hand_kinematics.kinematics.frames import bh_from_markers
from hand_kinematics.model.names import JOINTS, landmark_index
from hand_kinematics.pipeline import HandPipeline, model_forward
from hand_kinematics.simulator import simulate
import numpy as np
import pytest


@pytest.fixture(scope='module')
def s1():
    return simulate('S1', noise=0.0, seed=0)


def _truth_in_bh(trial, points):
    bh2w, _ = bh_from_markers(trial.markers[:1])
    R, o = bh2w[0, :3, :3], bh2w[0, :3, 3]
    return (points - o) @ R


def test_reference_posture_is_zero(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    res = HandPipeline(cal).process(s1.markers)
    np.testing.assert_allclose(res.q, 0.0, atol=1e-9)
    np.testing.assert_allclose(res.Q, 0.0, atol=1e-9)


def test_cmc_joints_identified_where_the_simulator_put_them(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    cmc = cal.cmc_positions()
    truth = _truth_in_bh(s1, s1.cmc[0])
    np.testing.assert_allclose(cmc['ring'], truth[0], atol=1e-6)
    np.testing.assert_allclose(cmc['little'], truth[1], atol=1e-6)


def test_bt_rotation_frozen_from_reference(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    R = cal.bt2bh[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    bt0 = _truth_in_bh(s1, s1.markers[0, landmark_index('BT0')])
    np.testing.assert_allclose(cal.bt2bh[:3, 3], bt0, atol=1e-9)


def test_model_forward_at_zero_reproduces_s1_cors(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    cors, tips, frames, _ = model_forward(cal, np.zeros(len(JOINTS)))
    np.testing.assert_allclose(cors[0], _truth_in_bh(s1, s1.cors[0]), atol=1e-6)
    np.testing.assert_allclose(tips[0], _truth_in_bh(s1, s1.tips[0]), atol=1e-6)
    dets = np.linalg.det(frames[0, :, :3, :3])
    np.testing.assert_allclose(dets, 1.0, atol=1e-9)


def test_dynamic_trials_fit_d_and_regression(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    d2 = simulate('D2', seed=1, duration=4.0, rate=50.0)
    d3 = simulate('D3', seed=2, duration=4.0, rate=50.0)
    dyn = identify_dynamic(cal, [d2.markers, d3.markers], degree=2)
    assert dyn is not cal and dyn.info['dynamic_frames'] == len(d2.time) + len(d3.time)
    reg = dyn.regression['index_pip_flex']
    # the surface angle is a near-linear function of the skeletal one (paper Figs 9-10)
    assert reg['r2'] > 0.94 and 0.5 < reg['slope'] < 2.0
    assert len(dyn.digits['index'].d_poly[1]) == 3
    # planar simulated fingers: the fitted out-of-plane offset stays ~0
    assert max(abs(c) for c in dyn.digits['index'].d_poly[1]) < 1e-6
    # still accurate after the fit
    res = HandPipeline(dyn).process(d3.markers)
    assert np.nanmax(res.errors) < 0.5e-3


def test_pipeline_rejects_millimetres_for_one_frame_and_a_batch(s1):
    pipe = HandPipeline(identify(s1.markers, s1.hand_length, offsets=s1.offsets))
    for markers in (s1.markers[0] * 1000.0, s1.markers[:3] * 1000.0):
        with pytest.raises(ValueError, match='millimetres'):
            pipe.process(markers)
    # One missing BH marker and metres are fine (NaN edges are ignored).
    frames = s1.markers[:3].copy()
    frames[1, landmark_index('BHx')] = np.nan
    assert pipe.process(frames).bh_valid.tolist() == [True, False, True]


def test_copied_pipeline_gives_the_same_results(s1):
    """A pickled or deep-copied pipeline computes the same (no call leaves state behind)."""
    pipe = HandPipeline(identify(s1.markers, s1.hand_length, offsets=s1.offsets))
    trial = simulate('D2', duration=0.2, rate=100.0, noise=0.0005, seed=3)
    frame, batch = trial.markers[5], trial.markers[:12]
    want_many = pipe.process(batch)
    want_one = pipe.process(frame)      # copied right after a call of the shape used next
    for other in (pickle.loads(pickle.dumps(pipe)), copy.deepcopy(pipe)):
        for got, want in ((other.process(frame), want_one), (other.process(batch), want_many)):
            np.testing.assert_array_equal(got.q, want.q)
            np.testing.assert_array_equal(got.cor2bh, want.cor2bh)
            np.testing.assert_array_equal(got.errors, want.errors)


def test_bad_reference_inputs_are_named(s1):
    m = s1.markers
    with pytest.raises(ValueError, match='shape'):
        identify_reference(m[:, :24], 0.18)
    with pytest.raises(ValueError, match='millimetres'):
        identify_reference(m * 1000.0, 0.18)
    with pytest.raises(ValueError, match='millimetres'):
        identify_reference(m, 183.8)
    gone = m.copy()
    gone[:, landmark_index('PIP3')] = np.nan
    with pytest.raises(ValueError, match='PIP3'):
        identify_reference(gone, 0.18)
    flat = m.copy()
    flat[:, landmark_index('BHy')] = (m[:, landmark_index('BH0')] * 2
                                      - m[:, landmark_index('BHx')])
    with pytest.raises(ValueError, match='BH cluster'):
        identify_reference(flat, 0.18)
    with pytest.raises(ValueError, match='side'):
        identify_reference(m, 0.18, side='left')
    with pytest.raises(ValueError, match='thumb_dof'):
        identify_reference(m, 0.18, thumb_dof=3)
    with pytest.raises(ValueError, match='index_pip'):
        identify_reference(m, 0.18, offsets={**s1.offsets, 'index_pip': 10.0})


def test_missing_markers_only_invalidate_their_digit(s1):
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    trial = simulate('D2', seed=3, duration=2.0, rate=50.0)
    m = trial.markers.copy()
    m[5:15, landmark_index('DIP3')] = np.nan
    res = HandPipeline(cal).process(m)
    middle = slice(JOINTS.index('middle_mcp_abd'), JOINTS.index('middle_dip_flex') + 1)
    assert np.isnan(res.q[5:15, middle]).all()
    assert not res.digit_valid[5:15, 2].any() and res.digit_valid[5:15, [0, 1, 3, 4]].all()
    others = np.ones(len(JOINTS), bool)
    others[middle] = False
    assert np.isfinite(res.q[:, others]).all()
    assert np.isfinite(res.q[15:]).all()


def test_default_calibration_is_a_plain_hand():
    cal = default_calibration(0.2, 'left')
    assert cal.side == 'left' and cal.hand_length == 0.2
    assert 'default hand' in cal.info['source']


def test_table_method_zero_at_its_own_reference_for_a_real_subject():
    """Table bones that do not fit (oblique subject): S1 still processes to q = 0."""
    from hand_kinematics.simulator import random_subject
    from hand_kinematics.subject import reference_check
    subject = random_subject(61, bone_sd=0.07, offset_sd=0.002, oblique=True)
    ref = simulate('S1', subject=subject, duration=0.5, rate=20.0, noise=0.0, seed=62)
    cal = identify(ref.markers, subject.hand_length)
    check = reference_check(cal, ref.markers)
    assert np.abs(check.q_mean).max() < 1e-6        # the thumb included
    assert check.marker_rms < 1e-6


def test_lengths_no_circle_reaches_are_reported():
    """A hand length far too long: the circles miss, and the report names the joints."""
    from hand_kinematics.subject import reference_check, reference_warnings
    ref = simulate('S1', duration=0.5, rate=20.0, seed=63)
    cal = identify(ref.markers, ref.hand_length * 1.25)
    check = reference_check(cal, ref.markers)
    missed = [c for c, n in check.gap_frames.items() if n]
    assert missed
    text = ' '.join(reference_warnings(check))
    assert 'circles do not meet' in text and missed[0] in text and 'from motion' in text
