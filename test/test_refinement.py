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
The per-frame refinement (``HandPipeline(..., refine_steps=k)``).

Its solution is checked against an independent optimiser (scipy's ``least_squares``) on the
same residual, and its accuracy against the simulator's truth.
"""

from hand_kinematics.identification import identify, identify_dynamic
from hand_kinematics.kinematics.digit_model import rotation_from_vector
from hand_kinematics.kinematics.hand_model import HandModel
from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index
from hand_kinematics.pipeline import HandPipeline, to_bh
from hand_kinematics.refinement import (
    cluster_template, DEFAULT_ITERATIONS, geometries_from_calibration)
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
from scipy.optimize import least_squares

FLEX = [JOINTS.index(j) for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]


@pytest.fixture(scope='module', params=['right', 'left'])
def case(request):
    side = request.param
    s1 = simulate('S1', side=side, duration=0.5, rate=20.0, seed=31)
    cal = identify(s1.markers, s1.hand_length, side, offsets=s1.offsets)
    trial = simulate('D3', side=side, duration=4.0, rate=25.0, noise=0.0004, seed=32)
    return cal, trial


def test_solution_equals_an_independent_optimiser(case):
    """Converged refinement = scipy least_squares of the same residual, frame by frame."""
    cal, trial = case
    frames = trial.markers[::20][:5]
    closed = HandPipeline(cal).process(frames)
    refined = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS).process(frames)
    model = HandModel(geometries_from_calibration(cal), cluster_template(cal),
                      {d: cal.locked_rows(d) for d in DIGITS})
    offsets = np.concatenate([cal.digits[d].skeletal_theta_offset for d in DIGITS])
    X = to_bh(frames, closed.bh2w, cal.side)
    free = np.concatenate([np.arange(s.joint_slice.start, s.joint_slice.stop)[s.free_rows]
                           for s in model.slots.values()])
    for t in range(len(frames)):
        theta0 = closed.q[t] + offsets
        observed = np.isfinite(X[t]).all(axis=1) & model.modelled

        def residual(u, t=t, theta0=theta0, observed=observed):
            theta = theta0.copy()
            theta[free] = u[6:]
            ev = model.evaluate(theta[None], rotation_from_vector(u[:3])[None], u[None, 3:6])
            return (ev.markers[0] - X[t])[observed].ravel()
        u0 = np.concatenate([np.zeros(6), theta0[free]])
        sol = least_squares(residual, u0, method='lm', xtol=1e-15, ftol=1e-15, gtol=1e-15)
        q_scipy = theta0.copy()
        q_scipy[free] = sol.x[6:]
        # Same optimum: within 1e-4 rad (0.006 deg; the angles' noise is about 1e-2 rad),
        # the refinement stopping once a step changes the cost by under 1e-6 of itself.
        np.testing.assert_allclose(refined.q[t], q_scipy - offsets, atol=1e-4)


def test_refined_angles_are_closer_to_the_truth(case):
    cal, trial = case
    closed = HandPipeline(cal).process(trial.markers)
    refined = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS).process(trial.markers)
    assert refined.fitted and not closed.fitted

    def rms(r):
        return float(np.sqrt(np.mean((r.q - trial.q)[:, FLEX] ** 2)))

    def cor(r):
        return float(np.sqrt(np.mean(np.sum((r.cors - trial.cors) ** 2, axis=-1))))
    assert rms(refined) < rms(closed)
    assert cor(refined) < cor(closed)
    # A fitted residual: below the closed form's independent validation error.
    assert np.nanmean(refined.errors) < np.nanmean(closed.errors)
    # The corrected {BH} is still a proper rigid frame.
    R = refined.bh2w[:, :3, :3]
    np.testing.assert_allclose(R @ R.swapaxes(1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_batch_equals_single_frames(case):
    cal, trial = case
    pipe = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS)
    batch = pipe.process(trial.markers[:6])
    for t in range(6):
        one = pipe.process(trial.markers[t])
        np.testing.assert_allclose(one.q[0], batch.q[t], atol=1e-9)
        np.testing.assert_allclose(one.cors[0], batch.cors[t], atol=1e-12)


def test_invalid_digits_and_frames(case):
    cal, trial = case
    markers = trial.markers[:4].copy()
    markers[1, landmark_index('DIP3')] = np.nan
    markers[2, landmark_index('BH0')] = np.nan
    r = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS).process(markers)
    middle = slice(JOINTS.index('middle_mcp_abd'), JOINTS.index('middle_dip_flex') + 1)
    assert np.isnan(r.q[1, middle]).all() and np.isfinite(np.delete(r.q[1], middle)).all()
    assert np.isnan(r.q[2]).all() and not r.bh_valid[2]
    assert np.isfinite(r.q[[0, 3]]).all()


def test_polynomial_offsets_are_accepted():
    """A calibration with fitted d_k(q_k) (older files, the table method) refines too."""
    s1 = simulate('S1', duration=0.5, rate=20.0, seed=41)
    d1 = simulate('D2', duration=4.0, rate=25.0, seed=42)
    cal = identify_dynamic(identify(s1.markers, s1.hand_length), [d1.markers], degree=2)
    r = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS).process(d1.markers)
    assert np.isfinite(r.q).all()
    assert float(np.sqrt(np.mean((r.q - d1.q)[:, FLEX] ** 2))) < np.radians(1.0)


def test_refine_steps_is_validated(case):
    cal, _ = case
    for bad in (-1, 2.5, 51):
        with pytest.raises(ValueError, match='refine_steps'):
            HandPipeline(cal, refine_steps=bad)
