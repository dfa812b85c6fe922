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
"""Tests of the simulated hand's own ground truth (no estimator involved)."""

import time as _time

from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS
from hand_kinematics.model.offsets import default_offsets
from hand_kinematics.simulator import (
    S2_POSTURE, simulate, simulate_sequence, SimulatedTrial, TASKS)
import numpy as np
import pytest

RATE = 50.0


def _lm(trial, name):
    return trial.markers[:, LANDMARKS.index(name)]


def _cor(trial, name):
    return trial.cors[:, CORS.index(name)]


def _marker_cor_pairs():
    """(marker, cor) for every marker that has a CoR (all but the clusters and tips)."""
    pairs = []
    for digit in DIGITS:
        chain = DIGIT_CHAINS[digit]
        for marker, cor in zip(chain.markers[:-1], chain.cor_names):
            if marker is not None and cor is not None and not marker.startswith('BT'):
                pairs.append((marker, cor))
    return pairs


@pytest.fixture(scope='module')
def trials():
    out = {}
    for side in ('right', 'left'):
        for task in TASKS:
            out[task, side] = simulate(task, side=side, rate=RATE, seed=3)
    out['mismatch'] = simulate('D3', rate=RATE, seed=4, bone_mismatch=0.08)
    return out


def _all_trials(trials):
    return list(trials.values())


def test_shapes_and_types(trials):
    trial = trials['D2', 'right']
    assert isinstance(trial, SimulatedTrial)
    n = len(trial.time)
    assert n == int(round(8.0 * RATE)) + 1
    assert trial.time[0] == 0.0 and np.isclose(trial.time[-1], 8.0)
    assert trial.markers.shape == (n, 25, 3)
    assert trial.cors.shape == (n, 15, 3)
    assert trial.tips.shape == (n, 5, 3)
    assert trial.cmc.shape == (n, 2, 3)
    assert trial.q.shape == (n, 26)
    assert trial.hand2world.shape == (n, 4, 4)
    assert trial.phases == [('D2', 0.0, 8.0)]
    vecs = trial.bone_vectors()
    for digit in DIGITS:
        assert vecs[digit].shape == (n, len(DIGIT_CHAINS[digit].bones), 3)
    for task in ('S1', 'S2', 'D1', 'D3'):
        assert len(simulate(task, rate=10.0).time) > 1


def test_bone_lengths_constant(trials):
    for trial in _all_trials(trials):
        vecs = trial.bone_vectors()
        for digit in DIGITS:
            lengths = np.linalg.norm(vecs[digit], axis=2)
            for k, bone in enumerate(DIGIT_CHAINS[digit].bones):
                np.testing.assert_allclose(lengths[:, k], trial.bone_lengths[digit][bone],
                                           rtol=0.0, atol=1e-9, err_msg=f'{digit} {bone}')


def test_bone_mismatch():
    nominal = simulate('S1', rate=RATE).bone_lengths
    mism = simulate('S1', rate=RATE, bone_mismatch=0.1, seed=5).bone_lengths
    again = simulate('S1', rate=RATE, bone_mismatch=0.1, seed=5).bone_lengths
    assert mism == again
    ratios = np.array([mism[d][b] / nominal[d][b] for d in nominal for b in nominal[d]])
    assert np.all(np.abs(ratios - 1.0) <= 0.1) and np.std(ratios) > 0.01
    exact = simulate('S1', rate=RATE, bone_mismatch={('index', 'pp'): 1.05}).bone_lengths
    assert np.isclose(exact['index']['pp'], 1.05 * nominal['index']['pp'])
    assert exact['middle'] == nominal['middle']
    with pytest.raises(ValueError, match='bone_mismatch'):
        simulate('S1', bone_mismatch={('index', 'xx'): 1.05})
    with pytest.raises(ValueError, match='bone_mismatch'):
        simulate('S1', bone_mismatch={('index', 'pp'): 0.05})
    with pytest.raises(ValueError, match='bone_mismatch'):
        simulate('S1', bone_mismatch=-0.1)


def test_markers_at_offset_from_cor(trials):
    offsets = default_offsets()
    for trial in _all_trials(trials):
        for marker, cor in _marker_cor_pairs():
            dist = np.linalg.norm(_lm(trial, marker) - _cor(trial, cor), axis=1)
            np.testing.assert_allclose(dist, offsets[cor], atol=1e-9, err_msg=marker)
        bt0 = np.linalg.norm(_lm(trial, 'BT0') - _cor(trial, 'thumb_cmc'), axis=1)
        np.testing.assert_allclose(bt0, offsets['thumb_cmc'], atol=1e-9)
        tips = trial.markers[:, [LANDMARKS.index(f'Tip{k}') for k in range(1, 6)]]
        np.testing.assert_allclose(tips, trial.tips, atol=1e-12)


def test_custom_offsets_used():
    offsets = {'index_pip': 0.015}
    trial = simulate('D2', rate=RATE, offsets=offsets)
    assert trial.offsets['index_pip'] == 0.015
    dist = np.linalg.norm(_lm(trial, 'PIP2') - _cor(trial, 'index_pip'), axis=1)
    np.testing.assert_allclose(dist, 0.015, atol=1e-9)


def _pairwise(points):
    return np.linalg.norm(points[:, :, None] - points[:, None, :], axis=3)


def test_clusters_rigid(trials):
    for side in ('right', 'left'):
        trial = trials['D3', side]
        for names in (('BH0', 'BHx', 'BHy'), ('BT0', 'BTx', 'BTy')):
            d = _pairwise(np.stack([_lm(trial, n) for n in names], axis=1))
            np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-9)
        cmc = _cor(trial, 'thumb_cmc')
        for name in ('BT0', 'BTx', 'BTy'):
            dist = np.linalg.norm(_lm(trial, name) - cmc, axis=1)
            np.testing.assert_allclose(dist, dist[0], atol=1e-9)
        # the BT cluster does move relative to BH in D3 (it rides on the thumb metacarpal)
        rel = np.linalg.norm(_lm(trial, 'BTx') - _lm(trial, 'BH0'), axis=1)
        assert np.ptp(rel) > 1e-3
    # the clusters are deliberately not orthogonal
    trial = trials['S1', 'right']
    for o, x, y in (('BH0', 'BHx', 'BHy'), ('BT0', 'BTx', 'BTy')):
        ex = _lm(trial, x)[0] - _lm(trial, o)[0]
        ey = _lm(trial, y)[0] - _lm(trial, o)[0]
        cos = ex @ ey / np.linalg.norm(ex) / np.linalg.norm(ey)
        assert 0.02 < abs(cos) < 0.2


def test_s1_fingers_straight(trials):
    for side in ('right', 'left'):
        trial = trials['S1', side]
        assert np.all(trial.q == 0.0)
        pts_all = {d: trial.chain_points(d)[0] for d in DIGITS}
        for digit, pts in pts_all.items():
            dirs = np.diff(pts, axis=0)
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            np.testing.assert_allclose(np.cross(dirs[:-1], dirs[1:]), 0.0, atol=1e-12,
                                       err_msg=digit)
            assert np.all(np.einsum('ij,ij->i', dirs[:-1], dirs[1:]) > 0.0)
        # index and middle collinear with their (fixed) metacarpal: the MCP marker sits
        # dorsal, i.e. perpendicular to the straight finger
        for digit, k in (('index', 2), ('middle', 3)):
            pts = pts_all[digit]
            h = _lm(trial, f'MCP{k}')[0] - pts[0]
            assert abs(h @ (pts[1] - pts[0])) < 1e-12


def _bh_frame(trial):
    o, x, y = (_lm(trial, n) for n in ('BH0', 'BHx', 'BHy'))
    ex = x - o
    ex /= np.linalg.norm(ex, axis=1, keepdims=True)
    ez = np.cross(ex, y - o)
    ez /= np.linalg.norm(ez, axis=1, keepdims=True)
    ey = np.cross(ez, ex)
    return o, np.stack([ex, ey, ez], axis=2)


def _in_bh(trial, points):
    o, rot = _bh_frame(trial)
    return np.einsum('nji,nkj->nki', rot, points - o[:, None])


def test_left_is_mirror_of_right(trials):
    for task in TASKS:
        right, left = trials[task, 'right'], trials[task, 'left']
        np.testing.assert_array_equal(right.q, left.q)
        for arr_r, arr_l in ((right.markers, left.markers), (right.cors, left.cors)):
            np.testing.assert_allclose(_pairwise(arr_r), _pairwise(arr_l), atol=1e-9)
        for trial in (right, left):
            rot = trial.hand2world[:, :3, :3]
            np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
        # in the BH cluster frame, the thumb is on +y for both hands ...
        for trial in (right, left):
            thumb = _in_bh(trial, trial.cors[:, [CORS.index('thumb_cmc')]])[:, 0]
            little = _in_bh(trial, trial.cors[:, [CORS.index('little_mcp')]])[:, 0]
            assert np.all(thumb[:, 1] > 0.02) and np.all(little[:, 1] < -0.02)
        # ... so the mirrored hand's fingers in the BH frame are the right hand's with z -> -z
        pr = _in_bh(right, right.cors)
        pl = _in_bh(left, left.cors)
        np.testing.assert_allclose(pl * [1.0, 1.0, -1.0], pr, atol=1e-9)
    # handedness: the triple (BH x, BH y, palm-to-dorsum) flips between the hands
    for side, sign in (('right', 1.0), ('left', -1.0)):
        trial = trials['S1', side]
        _, rot = _bh_frame(trial)
        # dorsal direction: from a finger CoR to its marker
        dorsal = _lm(trial, 'PIP3') - _cor(trial, 'middle_pip')
        assert np.all(np.sign(np.einsum('ni,ni->n', rot[:, :, 2], dorsal)) == sign)


def test_noise():
    clean = simulate('D1', rate=RATE, seed=1)
    noisy = simulate('D1', rate=RATE, seed=1, noise=0.001)
    same = simulate('D1', rate=RATE, seed=1, noise=0.001)
    err = noisy.markers - clean.markers
    assert abs(np.std(err) - 0.001) < 0.05 * 0.001
    assert abs(np.mean(err)) < 1e-4
    np.testing.assert_array_equal(noisy.markers, same.markers)
    np.testing.assert_array_equal(noisy.cors, clean.cors)
    np.testing.assert_array_equal(noisy.tips, clean.tips)
    # another seed: other noise
    kwargs = {'rate': RATE, 'world_pose': clean.hand2world[0], 'world_motion': False}
    other = simulate('D1', seed=2, noise=0.001, **kwargs)
    other_err = other.markers - simulate('D1', seed=2, **kwargs).markers
    assert abs(np.std(other_err) - 0.001) < 0.05 * 0.001
    assert abs(np.corrcoef(err.ravel(), other_err.ravel())[0, 1]) < 0.05


def test_world_pose_and_motion():
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 3.0]
    static = simulate('D2', rate=RATE, world_pose=pose, world_motion=False)
    np.testing.assert_allclose(static.hand2world, np.broadcast_to(pose, (len(static.time), 4, 4)))
    moving = simulate('D2', rate=RATE, world_pose=pose)
    shift = np.linalg.norm(moving.hand2world[:, :3, 3] - pose[:3, 3], axis=1)
    assert 0.005 < shift.max() <= 0.05 * np.sqrt(3) + 1e-12
    np.testing.assert_allclose(moving.hand2world[[0, -1]], static.hand2world[[0, -1]],
                               atol=1e-12)
    s1 = simulate('S1', rate=RATE, seed=9)
    np.testing.assert_allclose(s1.hand2world, np.broadcast_to(s1.hand2world[0], (
        len(s1.time), 4, 4)))
    np.testing.assert_allclose(s1.hand2world[0, :3, 3], [0.3, -0.1, 1.0])


def test_tasks_start_and_end_at_zero(trials):
    for task in ('D1', 'D2', 'D3'):
        q = trials[task, 'right'].q
        np.testing.assert_allclose(q[[0, -1]], 0.0, atol=1e-12, err_msg=task)
        assert np.abs(q).max() > 0.1
        # smooth: no jumps between samples at 50 Hz
        assert np.abs(np.diff(q, axis=0)).max() < 0.05
    for task in ('D1', 'D2', 'D3'):
        q = simulate(task, rate=RATE, duration=3.3).q
        np.testing.assert_allclose(q[[0, -1]], 0.0, atol=1e-12, err_msg=task)


def test_sequence_continuous():
    seq = simulate_sequence(('S1', 'S2', 'D1', 'D2', 'D3'), rate=RATE, seed=2)
    assert seq.task == 'S1+S2+D1+D2+D3'
    assert [p[0] for p in seq.phases] == list(TASKS)
    assert np.isclose(seq.time[-1], 2 + 2 + 6 + 8 + 8)
    assert np.all(np.diff(seq.time) > 0)
    assert np.abs(np.diff(seq.q, axis=0)).max() < 0.08
    trans = seq.hand2world[:, :3, 3]
    assert np.linalg.norm(np.diff(trans, axis=0), axis=1).max() < 0.01
    # S2 inside the sequence reaches its held posture
    mid = np.argmin(np.abs(seq.time - 3.0))
    np.testing.assert_allclose(seq.q[mid, JOINTS.index('little_cmc_flex')],
                               S2_POSTURE['little_cmc_flex'])
    default = simulate_sequence(rate=RATE)
    assert default.task == 'S1+D1+D2+D3'
    for _, t0, t1 in default.phases:
        for t in (t0, t1):
            k = np.argmin(np.abs(default.time - t))
            np.testing.assert_allclose(default.q[k], 0.0, atol=1e-12)


def test_s2_opposition(trials):
    for side in ('right', 'left'):
        trial = trials['S2', side]
        dist = np.linalg.norm(trial.tips[:, 0] - trial.tips[:, 4], axis=1)
        assert np.all(dist < 0.025)
        np.testing.assert_array_equal(trial.q, np.broadcast_to(trial.q[0], trial.q.shape))
        assert 10.0 <= np.degrees(trial.q[0, JOINTS.index('thumb_ip_pron')]) <= 15.0
    assert np.linalg.norm(trials['S1', 'right'].tips[0, 0] - trials['S1', 'right'].tips[0, 4]) \
        > 0.1


def test_d3_flexes_more_than_d2(trials):
    for joint in ('mcp', 'pip', 'dip'):
        for digit in ('index', 'middle', 'ring', 'little'):
            k = JOINTS.index(f'{digit}_{joint}_flex')
            assert trials['D3', 'right'].q[:, k].max() > trials['D2', 'right'].q[:, k].max()
    k = JOINTS.index('thumb_ip_pron')
    assert np.isclose(np.degrees(trials['D2', 'right'].q[:, k].max()), 10.0)
    assert np.isclose(np.degrees(trials['D3', 'right'].q[:, k].max()), 15.0)


def _angle(a, b):
    cos = np.einsum('ni,ni->n', a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def test_flexion_truth_matches_bone_vectors(trials):
    for key in (('D2', 'right'), ('D3', 'left'), ('S2', 'right'), 'mismatch'):
        trial = trials[key]
        vecs = trial.bone_vectors()
        for digit in ('index', 'middle', 'ring', 'little'):
            v = vecs[digit]
            off = 1 if digit in ('ring', 'little') else 0
            for j, joint in enumerate(('pip', 'dip')):
                angle = _angle(v[:, off + j], v[:, off + j + 1])
                truth = trial.q[:, JOINTS.index(f'{digit}_{joint}_flex')]
                np.testing.assert_allclose(angle, truth, atol=1e-7, err_msg=f'{digit} {joint}')
        # the thumb IP is 2-DoF: the angle between its bones combines pron and flex
        v = vecs['thumb']
        pron = trial.q[:, JOINTS.index('thumb_ip_pron')]
        flex = trial.q[:, JOINTS.index('thumb_ip_flex')]
        np.testing.assert_allclose(np.cos(_angle(v[:, 1], v[:, 2])), np.cos(pron) * np.cos(flex),
                                   atol=1e-9)


def test_flexion_sign_is_volar(trials):
    trial = trials['D3', 'right']
    k = np.argmax(trial.q[:, JOINTS.index('index_pip_flex')])
    mcp, pip, dip = (_cor(trial, n)[k] for n in ('index_mcp', 'index_pip', 'index_dip'))
    dorsal = _lm(trial, 'PIP2')[k] - pip
    # the middle phalanx turns away from the dorsal marker side
    assert (dip - pip) @ dorsal < 0.0
    # ab/ad: positive index_mcp_abd moves the index toward the little side (D1 spread is -)
    d1 = trials['D1', 'right']
    k = np.argmin(d1.q[:, JOINTS.index('index_mcp_abd')])
    pts = _in_bh(d1, d1.cors)[k]
    pts0 = _in_bh(d1, d1.cors)[0]
    assert pts[CORS.index('index_pip'), 1] > pts0[CORS.index('index_pip'), 1] + 0.003


def test_planar_fingers(trials):
    for key in (('D1', 'right'), ('D3', 'right'), ('S2', 'left'), 'mismatch'):
        trial = trials[key]
        for k, digit in enumerate(('index', 'middle', 'ring', 'little'), start=2):
            names = [f'MCP{k}', f'PIP{k}', f'DIP{k}']
            pts = np.concatenate([
                np.stack([_lm(trial, n) for n in names], axis=1),
                np.stack([_cor(trial, f'{digit}_{j}') for j in ('mcp', 'pip', 'dip')], axis=1),
                trial.tips[:, [DIGITS.index(digit)]]], axis=1)
            centred = pts - pts.mean(axis=1, keepdims=True)
            sv = np.linalg.svd(centred, compute_uv=False)
            assert np.all(sv[:, 2] < 1e-9), digit
            assert np.all(sv[:, 1] > 1e-3), digit


def test_hand_length_scales():
    small = simulate('S1', rate=RATE, hand_length=0.16)
    big = simulate('S1', rate=RATE, hand_length=0.20)
    assert np.isclose(big.bone_lengths['index']['pp'] / small.bone_lengths['index']['pp'],
                      0.20 / 0.16)


@pytest.mark.parametrize('kwargs, name', [
    ({'task': 'D4'}, 'task'),
    ({'task': 'S1', 'side': 'up'}, 'side'),
    ({'task': 'S1', 'rate': 0.0}, 'rate'),
    ({'task': 'S1', 'rate': -5.0}, 'rate'),
    ({'task': 'S1', 'duration': 0.0}, 'duration'),
    ({'task': 'S1', 'duration': -1.0}, 'duration'),
    ({'task': 'S1', 'noise': -0.001}, 'noise'),
    ({'task': 'S1', 'offsets': {'index_pip': 10.0}}, 'offsets'),
    ({'task': 'S1', 'offsets': {'nope': 0.01}}, 'offsets'),
    ({'task': 'S1', 'offsets': [0.01]}, 'offsets'),
    ({'task': 'S1', 'hand_length': 183.8}, 'hand_length'),
    ({'task': 'S1', 'world_pose': np.eye(3)}, 'world_pose'),
    ({'task': 'S1', 'world_pose': np.diag([1.0, -1.0, 1.0, 1.0])}, 'world_pose'),
])
def test_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        simulate(**kwargs)


def test_bad_sequence_arguments():
    with pytest.raises(ValueError, match='tasks'):
        simulate_sequence(('S1', 'X'))
    with pytest.raises(ValueError, match='durations'):
        simulate_sequence(('S1', 'D1'), durations=(1.0,))
    with pytest.raises(ValueError, match='durations'):
        simulate_sequence(('S1', 'D1'), durations=(1.0, -1.0))
    with pytest.raises(ValueError, match='side'):
        simulate_sequence(('S1',), side='middle')


def test_fast():
    start = _time.perf_counter()
    trial = simulate('D2', duration=200.0, rate=100.0, noise=0.0005)
    assert len(trial.time) == 20001
    assert _time.perf_counter() - start < 2.0
