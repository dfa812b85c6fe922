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
Accuracy of the whole method against the independent simulated hand's ground truth.

The simulator (``hand_kinematics/simulator.py``) builds the hand from anatomical axes and
rotations and never calls the estimator's D-H code; every figure here compares the estimator
with the simulator's truth (CoRs, joint angles) or with the measured markers (validation
error X vs X-hat), never with the estimator's own intermediate values.
"""

from hand_kinematics.identification import identify
from hand_kinematics.model.names import JOINTS, landmark_index
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

PIP_DIP = [i for i, j in enumerate(JOINTS) if j.endswith(('pip_flex', 'dip_flex'))]
FINGER_MARKERS = [landmark_index(f'{j}{d}') for d in (5,) for j in ('MCP', 'PIP', 'DIP', 'Tip')]

#: Issue 3, target 1 (noise-free, matching bone lengths, known ||h||).
COR_TOL = 0.5e-3        # m
ANGLE_TOL = 0.5         # deg, PIP/DIP flexion
MARKER_TOL = 0.5e-3     # m, max ||X - X-hat||


def _calibrate(side, seed=0, noise=0.0, **kwargs):
    ref = simulate('S1', side=side, noise=noise, seed=seed)
    return identify(ref.markers, ref.hand_length, side=side, offsets=ref.offsets, **kwargs)


def _errors(cal, trial):
    res = HandPipeline(cal).process(trial.markers)
    cor = np.linalg.norm(res.cors - trial.cors, axis=-1)
    ang = np.degrees(np.abs(res.q - trial.q))
    return res, cor, ang


@pytest.fixture(scope='module', params=['right', 'left'])
def calibrated(request):
    return request.param, _calibrate(request.param)


@pytest.mark.parametrize('task', ['S1', 'D1', 'D2', 'D3'])
def test_noise_free_targets(calibrated, task):
    side, cal = calibrated
    trial = simulate(task, side=side, noise=0.0, seed=11, duration=4.0, rate=50.0)
    res, cor, ang = _errors(cal, trial)
    assert res.digit_valid.all()
    assert cor.max() < COR_TOL, f'CoR error {cor.max() * 1e3:.3f} mm'
    assert ang[:, PIP_DIP].max() < ANGLE_TOL
    assert np.nanmax(res.errors) < MARKER_TOL
    # every one of the 20 reconstructed markers is validated
    assert np.isfinite(res.errors).sum(axis=1).min() == 20


def test_arbitrary_world_pose_and_motion():
    """A subject identified in one pose, then tracked in an arbitrary moving pose."""
    cal = _calibrate('right')
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler('xyz', [170, -60, 35], degrees=True).as_matrix()
    pose[:3, 3] = [-1.2, 2.5, 0.4]
    trial = simulate('D2', noise=0.0, seed=5, duration=4.0, rate=50.0, world_pose=pose)
    res, cor, ang = _errors(cal, trial)
    assert cor.max() < COR_TOL
    assert ang[:, PIP_DIP].max() < ANGLE_TOL
    assert np.nanmax(res.errors) < MARKER_TOL


def test_all_joint_angles_match_truth_noise_free():
    """Not a stated target, but the 2-DoF angles follow the same anatomical convention."""
    cal = _calibrate('right')
    trial = simulate('D3', noise=0.0, seed=2, duration=4.0, rate=50.0)
    _, _, ang = _errors(cal, trial)
    assert ang.max() < 1.0


def test_marker_noise_half_millimetre():
    """
    0.5 mm noise per coordinate (reference also noisy): errors stay near the noise.

    The noise alone is 0.87 mm RMS in 3-D per marker. Measured here with the defaults (palm
    fit for {BH}, proximal CoR order): about 1.0 mm marker RMS and 0.85 mm CoR RMS;
    benchmarks/bench_core.py reports the full table.
    """
    cal = _calibrate('right', seed=3, noise=0.5e-3)
    trial = simulate('D2', noise=0.5e-3, seed=4, duration=4.0, rate=50.0)
    res, cor, ang = _errors(cal, trial)
    rms = np.sqrt(np.nanmean(res.errors ** 2))
    assert rms < 1.3e-3, f'marker RMS {rms * 1e3:.2f} mm'
    assert np.sqrt(np.mean(cor ** 2)) < 1.1e-3
    assert cor.max() < 4e-3
    assert np.sqrt(np.mean(ang[:, PIP_DIP] ** 2)) < 4.0


def test_proximal_order_and_palm_fit_beat_the_papers_pass_under_noise():
    """
    The paper's distal-to-proximal pass amplifies noise in flexed fingers (D3).

    With the PIP flexed ~75 deg its two circles cross at ~165 deg, so a small error in the
    distal CoR moves the proximal one several times as much; proximal to distal they cross
    near 90 deg. The palm fit removes most of the {BH} cluster's jitter.
    """
    ref = simulate('S1', noise=0.5e-3, seed=3)
    trial = simulate('D3', noise=0.5e-3, seed=4, duration=4.0, rate=50.0)
    out = {}
    for fit in ('cluster', 'palm'):
        cal = identify(ref.markers, ref.hand_length, offsets=ref.offsets, bh_fit=fit)
        for order in ('distal', 'proximal'):
            res = HandPipeline(cal, cor_order=order).process(trial.markers)
            cor = np.linalg.norm(res.cors - trial.cors, axis=-1)
            out[fit, order] = (cor.max(), np.sqrt(np.nanmean(res.errors ** 2)))
    assert out['cluster', 'proximal'][0] < 0.7 * out['cluster', 'distal'][0]
    assert out['palm', 'proximal'][1] < 0.8 * out['cluster', 'proximal'][1]
    assert out['palm', 'proximal'][1] < 0.6 * out['cluster', 'distal'][1]


def test_papers_order_is_still_exact_noise_free():
    cal = _calibrate('right', bh_fit='cluster', cor_order='distal')
    trial = simulate('D3', noise=0.0, seed=1, duration=4.0, rate=50.0)
    res, cor, ang = _errors(cal, trial)
    assert cor.max() < COR_TOL and ang[:, PIP_DIP].max() < ANGLE_TOL
    assert np.nanmax(res.errors) < MARKER_TOL


def test_bone_length_mismatch_degrades_gracefully():
    """Bones 5 % longer than the anthropometric model: errors grow, but stay bounded."""
    ref = simulate('S1', bone_mismatch=0.05, seed=8)
    cal = identify(ref.markers, ref.hand_length, offsets=ref.offsets)
    trial = simulate('D2', bone_mismatch=0.05, seed=8, duration=4.0, rate=50.0)
    res, cor, ang = _errors(cal, trial)
    assert np.isfinite(res.q).all()
    assert cor.max() < 10e-3
    assert np.nanmax(res.errors) < 10e-3
    assert cor.max() > COR_TOL   # a real mismatch is visible, not hidden


def test_static_palm_arc_fails_where_the_paper_says():
    """Paper 3.1: without the palm arc, MCP5 is misplaced on S2; with it, sub-millimetre."""
    trial = simulate('S2', noise=0.0, seed=1, duration=1.0, rate=50.0)
    errs = {}
    for model in ('static', '2dof'):
        res = HandPipeline(_calibrate('right', palm_arc=model)).process(trial.markers)
        errs[model] = np.nanmax(res.errors[:, FINGER_MARKERS], axis=0)
    assert errs['2dof'].max() < MARKER_TOL
    assert errs['static'][0] > 5e-3           # MCP5
    assert (errs['static'] > 10 * errs['2dof']).all()


def test_thumb_models_four_five_six_dof():
    """
    Paper 3.2: 4 DoF errs from IP1 on, 5 DoF mostly at Tip1, 6 DoF sub-millimetre.

    S2 has thumb MCP ab/adduction and IP pronation (the simulator's thumb-little opposition).
    """
    trial = simulate('S2', noise=0.0, seed=1, duration=1.0, rate=50.0)
    tip = landmark_index('Tip1')
    ip = landmark_index('IP1')
    err = {}
    for dof in (4, 5, 6):
        res = HandPipeline(_calibrate('right', thumb_dof=dof)).process(trial.markers)
        err[dof] = res.errors.max(axis=0)     # NaN for the cluster markers, unused
    assert err[6][tip] < MARKER_TOL
    assert err[5][tip] > 1e-3 > err[5][ip]
    assert err[4][tip] > err[5][tip]
    assert err[4][ip] > 1e-3
