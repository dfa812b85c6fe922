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
The readable model with derivatives (``kinematics.digit_model``, ``kinematics.hand_model``).

The model is held equal to the validation path it mirrors (``pipeline.forward_model``, the
stacked D-H chains), and every analytic derivative to finite differences of the model
itself: these are consistency checks of two codings, not accuracy claims (those are judged
against the simulator's truth in test_subject.py).
"""

from hand_kinematics.identification import identify
from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import (
    digit_forward, DigitStructure, marker_jacobian_theta, marker_jacobian_tilt)
from hand_kinematics.kinematics.hand_model import FrameNormal, HandModel
from hand_kinematics.model.names import DIGITS
from hand_kinematics.pipeline import forward_model
from hand_kinematics.refinement import cluster_template, geometries_from_calibration
from hand_kinematics.simulator import simulate
from hand_kinematics.subject import DigitParameters, SubjectPriors
import numpy as np
import pytest

STEP = 1e-7


@pytest.fixture(scope='module', params=['right', 'left'])
def calibration(request):
    s1 = simulate('S1', side=request.param, duration=0.2, rate=20.0, seed=3)
    return identify(s1.markers, s1.hand_length, request.param, thumb_dof=6)


def _d(dc):
    return np.array([c[-1] for c in dc.d_poly])


def test_equals_the_validation_path(calibration):
    rng = np.random.default_rng(1)
    for digit in DIGITS:
        dc = calibration.digits[digit]
        q = rng.normal(0.0, 0.4, (6, len(LAYOUTS[digit].names)))
        cors, markers, frames = forward_model(q, digit, dc)
        pose = digit_forward(DigitStructure.of(LAYOUTS[digit]), q + dc.skeletal_theta_offset,
                             dc.skeletal_base, dc.bone_lengths, _d(dc), dc.marker_offsets)
        np.testing.assert_allclose(pose.points, cors, atol=1e-12)
        np.testing.assert_allclose(pose.markers, markers, atol=1e-12)
        np.testing.assert_allclose(pose.joint_R, frames[..., :3, :3], atol=1e-12)


def test_tilts_leave_the_reference_posture_and_move_the_axes(calibration):
    rng = np.random.default_rng(2)
    dc = calibration.digits['index']
    structure = DigitStructure.of(LAYOUTS['index'])
    tilts = rng.normal(0.0, 0.08, (4, 2))
    ref = dc.skeletal_theta_offset + 0.05

    def pose(theta, t):
        return digit_forward(structure, theta, dc.skeletal_base, dc.bone_lengths, _d(dc),
                             dc.marker_offsets, t, ref)
    at_ref = pose(ref[None], tilts).markers
    np.testing.assert_allclose(at_ref, pose(ref[None], None).markers, atol=1e-12)
    bent = ref + np.array([0.0, 0.8, 0.9, 0.5])
    assert np.nanmax(np.abs(pose(bent[None], tilts).markers
                            - pose(bent[None], None).markers)) > 1e-3


@pytest.mark.parametrize('digit', DIGITS)
def test_angle_and_tilt_derivatives(calibration, digit):
    rng = np.random.default_rng(3)
    dc = calibration.digits[digit]
    structure = DigitStructure.of(LAYOUTS[digit])
    n = len(LAYOUTS[digit].names)
    tilts = rng.normal(0.0, 0.06, (n, 2))
    ref = dc.skeletal_theta_offset
    theta = ref + rng.normal(0.0, 0.4, (3, n))

    def markers(th, t):
        return digit_forward(structure, th, dc.skeletal_base, dc.bone_lengths, _d(dc),
                             dc.marker_offsets, t, ref).markers
    pose = digit_forward(structure, theta, dc.skeletal_base, dc.bone_lengths, _d(dc),
                         dc.marker_offsets, tilts, ref)
    J = marker_jacobian_theta(structure, pose, pose.markers)
    JT = marker_jacobian_tilt(structure, pose, pose.markers, tilts)
    base = markers(theta, tilts)
    for row in range(n):
        th = theta.copy()
        th[:, row] += STEP
        np.testing.assert_allclose(np.nan_to_num((markers(th, tilts) - base) / STEP),
                                   J[..., row], atol=2e-6)
        for i in range(2):
            t = tilts.copy()
            t[row, i] += STEP
            np.testing.assert_allclose(np.nan_to_num((markers(theta, t) - base) / STEP),
                                       JT[..., row, i], atol=2e-6)


@pytest.mark.parametrize('digit', DIGITS)
def test_parameter_derivatives(calibration, digit):
    """``DigitParameters.jacobian_p`` (every subject parameter) by finite differences."""
    rng = np.random.default_rng(4)
    dc = calibration.digits[digit]
    geometry = geometries_from_calibration(calibration)[digit]
    par = DigitParameters(digit, geometry, dc.bone_lengths, np.full(3, 0.01), SubjectPriors())
    p = par.p0 + rng.normal(0.0, 0.02, par.size)          # away from zero rotation and tilt
    theta = dc.skeletal_theta_offset + rng.normal(0.0, 0.4, (3, len(LAYOUTS[digit].names)))
    pose = par.forward(p, theta)
    points = np.flatnonzero(np.isfinite(pose.markers[0]).all(axis=1))
    J = par.jacobian_p(p, pose, points)
    for j in range(par.size):
        p2 = p.copy()
        p2[j] += STEP
        num = (par.forward(p2, theta).markers[:, points] - pose.markers[:, points]) / STEP
        np.testing.assert_allclose(num, J[..., j], atol=2e-6, err_msg=par.names[j])


def test_hand_jacobian_and_block_solve(calibration):
    """The {BH} correction's derivative, and the block elimination against a dense solve."""
    rng = np.random.default_rng(5)
    model = HandModel(geometries_from_calibration(calibration), cluster_template(calibration),
                      {d: calibration.locked_rows(d) for d in DIGITS})
    offsets = np.concatenate([calibration.digits[d].skeletal_theta_offset for d in DIGITS])
    T = 4
    theta = offsets + rng.normal(0.0, 0.3, (T, 26))
    E_R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    E_t = rng.normal(0.0, 0.002, (T, 3))
    ev = model.evaluate(theta, E_R, E_t)
    J = model.dense_jacobian(ev)
    du = np.zeros((T, model.size))
    for k in range(model.size):
        du[:] = 0.0
        du[:, k] = STEP
        moved = model.evaluate(*HandModel.step(theta, E_R, E_t, du, model.slots))
        np.testing.assert_allclose(np.nan_to_num((moved.markers - ev.markers) / STEP),
                                   J[..., k], atol=2e-6)
    weights = rng.uniform(0.5, 2.0, (T, 25)) * model.modelled
    r = np.where(model.modelled[None, :, None], rng.normal(0.0, 0.001, (T, 25, 3)), 0.0)
    normal = FrameNormal(model, model.jacobian(ev), r, weights)
    step = normal.step(0.0)
    Jf = J.reshape(T, -1, model.size)
    w3 = np.repeat(weights, 3, axis=1)[..., None]
    A = (Jf * w3).swapaxes(1, 2) @ Jf
    g = ((Jf * w3).swapaxes(1, 2) @ r.reshape(T, -1, 1))[..., 0]
    dense = -np.linalg.solve(A, g[..., None])[..., 0]
    np.testing.assert_allclose(step, dense, rtol=1e-5, atol=1e-9)
