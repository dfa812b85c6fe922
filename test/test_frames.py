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
"""Cluster frames {BH}/{BT}: orthonormalisation, degenerate clusters, side reflection."""

from hand_kinematics.kinematics.frames import (
    bh_from_markers, frame_from_axes, frame_from_cluster, mean_rotation, SIDE_REFLECTION)
from hand_kinematics.model.names import landmark_index
import numpy as np
from scipy.spatial.transform import Rotation


def test_non_orthogonal_cluster_gives_orthonormal_frame():
    rng = np.random.default_rng(0)
    R = Rotation.random(5, random_state=1).as_matrix()
    o = rng.normal(size=(5, 3))
    # y edge 8 degrees off perpendicular and 2 mm out of plane
    x_pt = o + R @ np.array([0.04, 0, 0])
    y_pt = o + R @ np.array([0.03 * np.sin(np.radians(8)), 0.03, 0.002])
    T, ok = frame_from_cluster(o, x_pt, y_pt)
    assert ok.all()
    for Ti in T:
        Rt = Ti[:3, :3]
        np.testing.assert_allclose(Rt.T @ Rt, np.eye(3), atol=1e-12)
        assert np.linalg.det(Rt) > 0.999999
    # x along the x edge, model.md's construction
    np.testing.assert_allclose(T[:, :3, 0], (x_pt - o) / 0.04, atol=1e-12)


def test_degenerate_and_missing_clusters_are_flagged():
    o = np.zeros((3, 3))
    x_pt = np.array([[0.04, 0, 0], [0.04, 0, 0], [np.nan, 0, 0]])
    y_pt = np.array([[0.08, 0.0001, 0], [0.0, 0.03, 0], [0, 0.03, 0]])
    T, ok = frame_from_cluster(o, x_pt, y_pt)
    assert ok.tolist() == [False, True, False]
    assert np.isnan(T[0]).all() and np.isnan(T[2]).all()


def test_bh_from_markers_uses_bh_labels():
    m = np.full((1, 25, 3), np.nan)
    m[0, landmark_index('BH0')] = [1, 2, 3]
    m[0, landmark_index('BHx')] = [1.04, 2, 3]
    m[0, landmark_index('BHy')] = [1, 2.03, 3]
    T, ok = bh_from_markers(m)
    assert ok[0]
    np.testing.assert_allclose(T[0, :3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T[0, :3, 3], [1, 2, 3])


def test_mean_rotation_and_frame_from_axes():
    R = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    noisy = np.stack([R @ Rotation.from_rotvec(v).as_matrix()
                      for v in [[0.01, 0, 0], [-0.01, 0, 0]]])
    np.testing.assert_allclose(mean_rotation(noisy), R, atol=1e-4)
    F = frame_from_axes([1, 1, 0], [0, 0, 1])
    np.testing.assert_allclose(F[:, 0], np.array([1, 1, 0]) / np.sqrt(2))
    np.testing.assert_allclose(F[:, 2], [0, 0, 1], atol=1e-12)


def test_reflection_conjugation_keeps_rotations_proper():
    M = SIDE_REFLECTION['left']
    R = Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix()
    assert np.linalg.det(M @ R @ M) > 0.999999
    assert np.linalg.det(M) < 0


def test_palm_fit_is_the_cluster_frame_without_noise_and_steadier_with_it():
    from hand_kinematics.identification import identify
    from hand_kinematics.kinematics.frames import bh_from_palm
    from hand_kinematics.simulator import simulate
    ref = simulate('S1', seed=0)
    cal = identify(ref.markers, ref.hand_length, offsets=ref.offsets)
    trial = simulate('D2', seed=1, duration=2.0, rate=50.0)
    clean, ok = bh_from_markers(trial.markers)
    fit, ok2 = bh_from_palm(trial.markers, cal.palm_template)
    assert ok.all() and ok2.all()
    np.testing.assert_allclose(fit, clean, atol=1e-9)
    noisy = simulate('D2', seed=1, duration=2.0, rate=50.0, noise=0.5e-3)
    jitter = {}
    for name, frames in (('cluster', bh_from_markers(noisy.markers)[0]),
                         ('palm', bh_from_palm(noisy.markers, cal.palm_template)[0])):
        rel = np.swapaxes(clean[:, :3, :3], 1, 2) @ frames[:, :3, :3]
        jitter[name] = np.degrees(Rotation.from_matrix(rel).magnitude()).mean()
    assert jitter['palm'] < 0.6 * jitter['cluster']
    # a missing MCP marker drops out of the fit; a missing BH marker invalidates the frame
    m = noisy.markers.copy()
    m[0, landmark_index('MCP2')] = np.nan
    m[1, landmark_index('BHx')] = np.nan
    frames, ok = bh_from_palm(m, cal.palm_template)
    assert ok[0] and not ok[1] and np.isnan(frames[1]).all()


def test_palm_fit_is_the_kabsch_rotation_of_the_present_markers():
    """Horn's quaternion gives Kabsch's proper rotation (SVD, reflection fixed), per frame."""
    from hand_kinematics.kinematics.frames import _PALM, bh_from_palm
    rng = np.random.default_rng(3)
    template = np.array([[0, 0, 0], [0.035, 0, 0], [0.004, 0.03, 0],
                         [0.07, 0.012, 0.004], [0.075, -0.01, 0.003]])
    n = 120
    R = Rotation.random(n, random_state=4).as_matrix()
    m = rng.normal(size=(n, 25, 3))
    m[:, _PALM] = (np.einsum('nij,kj->nki', R, template) + rng.normal(size=(n, 1, 3))
                   + rng.normal(size=(n, 5, 3)) * 1e-3)
    kind = np.arange(n) % 12
    m[kind == 1, landmark_index('MCP2')] = np.nan
    m[kind == 2, landmark_index('MCP3'), 1] = np.nan
    m[kind == 3, landmark_index('MCP2')] = np.nan
    m[kind == 3, landmark_index('MCP3')] = np.inf
    m[kind == 4, landmark_index('BHy')] = np.nan
    m[kind == 5, landmark_index('BHx')] = m[kind == 5, landmark_index('BH0')] + 1e-3
    m[kind == 6, landmark_index('BHy')] = (
        3 * m[kind == 6, landmark_index('BHx')] - 2 * m[kind == 6, landmark_index('BH0')])
    m[kind == 7, landmark_index('MCP3')] = (   # mirrored: a reflection fits best
        2 * m[kind == 7, landmark_index('BH0')] - m[kind == 7, landmark_index('MCP3')])
    m[kind == 8, landmark_index('MCP2')] += rng.normal(size=(n // 12, 3)) * 0.05
    frames, ok = bh_from_palm(m, template)
    assert ok.sum() == n - 3 * (n // 12)
    assert np.isnan(frames[~ok]).all()
    for i in np.flatnonzero(ok):
        palm = m[i, _PALM]
        present = np.isfinite(palm).all(axis=1)
        t, p = template[present], palm[present]
        H = (t - t.mean(axis=0)).T @ (p - p.mean(axis=0))
        U, _, Vt = np.linalg.svd(H)
        fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ fix @ U.T
        np.testing.assert_allclose(frames[i, :3, :3], R, rtol=0, atol=1e-9)
        np.testing.assert_allclose(frames[i, :3, 3], p.mean(axis=0) - R @ t.mean(axis=0),
                                   rtol=0, atol=1e-9)
        np.testing.assert_array_equal(frames[i, 3], [0.0, 0.0, 0.0, 1.0])
