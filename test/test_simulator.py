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

import dataclasses

from hand_kinematics.model.anthropometry import (
    BONE_FRACTIONS, bone_lengths_from_hand_length, DEFAULT_HAND_LENGTH)
from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS
from hand_kinematics.model.offsets import default_offsets
from hand_kinematics.simulator import (
    DEFAULT_DURATIONS, PROTOCOL_TASKS, random_subject, ROM_RANGES, S2_POSTURE, simulate,
    simulate_sequence, SimulatedSubject, SimulatedTrial, TASKS)
import numpy as np
import pytest

RATE = 50.0
#: The paper's Figure 5 tasks (TASKS also holds the protocol and ROM tasks).
PAPER_TASKS = ('S1', 'S2', 'D1', 'D2', 'D3')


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
    seq = simulate_sequence(PAPER_TASKS, rate=RATE, seed=2)
    assert seq.task == 'S1+S2+D1+D2+D3'
    assert [p[0] for p in seq.phases] == list(PAPER_TASKS)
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


def test_long_trial_is_complete_and_seeded():
    # (Its speed is a benchmark's business, never a test's.)
    trial = simulate('D2', duration=200.0, rate=100.0, noise=0.0005, seed=4)
    assert len(trial.time) == 20001
    assert np.isfinite(trial.markers).all() and np.isfinite(trial.q).all()
    again = simulate('D2', duration=200.0, rate=100.0, noise=0.0005, seed=4)
    np.testing.assert_array_equal(trial.markers, again.markers)


# ---------------------------------------------------------------------------------------------
# Subjects
# ---------------------------------------------------------------------------------------------

def _nominal_subject(**changes):
    fields = {'hand_length': DEFAULT_HAND_LENGTH,
              'bone_lengths': bone_lengths_from_hand_length(DEFAULT_HAND_LENGTH),
              'offsets': default_offsets(), 'axis_tilts': {}}
    fields.update(changes)
    return SimulatedSubject(**fields)


def _bones_without(digit, bone):
    bones = bone_lengths_from_hand_length(DEFAULT_HAND_LENGTH)
    del bones[digit][bone]
    return bones


def _bones_with(digit, bone, value):
    bones = bone_lengths_from_hand_length(DEFAULT_HAND_LENGTH)
    bones[digit][bone] = value
    return bones


@pytest.mark.parametrize('changes, name', [
    ({'hand_length': 183.8}, 'hand_length'),
    ({'hand_length': 'long'}, 'hand_length'),
    ({'hand_length': float('nan')}, 'hand_length'),
    ({'bone_lengths': [0.05]}, 'bone_lengths'),
    ({'bone_lengths': {'index': {}}}, 'bone_lengths'),
    ({'bone_lengths': _bones_without('ring', 'mc')}, 'bone_lengths'),
    ({'bone_lengths': _bones_with('index', 'pp', 48.7)}, 'bone_lengths'),
    ({'bone_lengths': _bones_with('index', 'pp', -0.04)}, 'bone_lengths'),
    ({'bone_lengths': _bones_with('thumb', 'dp', 'x')}, 'bone_lengths'),
    ({'offsets': {'index_pip': 0.01}}, 'offsets'),
    ({'offsets': dict(default_offsets(), index_pip=10.0)}, 'offsets'),
    ({'offsets': dict(default_offsets(), nope=0.01)}, 'offsets'),
    ({'offsets': 0.01}, 'offsets'),
    ({'axis_tilts': {'index_pip': (0.05,)}}, 'axis_tilts'),
    ({'axis_tilts': {'index_pip': (5.0, 0.0)}}, 'axis_tilts'),
    ({'axis_tilts': {'index_pip': (np.nan, 0.0)}}, 'axis_tilts'),
    ({'axis_tilts': {'index_knuckle': (0.0, 0.0)}}, 'axis_tilts'),
    ({'axis_tilts': [(0.0, 0.0)]}, 'axis_tilts'),
])
def test_subject_validation(changes, name):
    with pytest.raises(ValueError, match=name):
        _nominal_subject(**changes)


def test_subject_is_frozen():
    subject = random_subject(0, oblique=True)
    with pytest.raises(dataclasses.FrozenInstanceError):
        subject.hand_length = 0.2
    with pytest.raises(TypeError):
        subject.offsets['index_pip'] = 0.02
    with pytest.raises(TypeError):
        subject.bone_lengths['index']['pp'] = 0.05
    assert hash(subject) == hash(random_subject(0, oblique=True))
    assert dataclasses.replace(subject, axis_tilts={}).axis_tilts == {}


@pytest.mark.parametrize('kwargs, name', [
    ({'hand_length': 0.17}, 'hand_length'),
    ({'offsets': {'index_pip': 0.01}}, 'offsets'),
    ({'bone_mismatch': 0.05}, 'bone_mismatch'),
    ({'bone_mismatch': {('index', 'pp'): 1.05}}, 'bone_mismatch'),
])
def test_subject_excludes_its_own_parameters(kwargs, name):
    subject = random_subject(1)
    with pytest.raises(ValueError, match=name):
        simulate('S1', rate=RATE, subject=subject, **kwargs)
    with pytest.raises(ValueError, match=name):
        simulate_sequence(('S1', 'MCP'), rate=RATE, subject=subject, **kwargs)
    with pytest.raises(ValueError, match='subject'):
        simulate('S1', rate=RATE, subject={'hand_length': 0.18})


@pytest.mark.parametrize('kwargs, name', [
    ({'hand_length': 183.8}, 'hand_length'),
    ({'bone_sd': -0.01}, 'bone_sd'),
    ({'bone_sd': 0.5}, 'bone_sd'),
    ({'offset_sd': 2.0}, 'offset_sd'),
    ({'offset_sd': 'x'}, 'offset_sd'),
])
def test_random_subject_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        random_subject(0, **kwargs)


def test_random_subject_reproducible_and_spread():
    assert random_subject(7) == random_subject(7)
    assert random_subject(7, oblique=True) == random_subject(7, oblique=True)
    assert random_subject(7) != random_subject(8)
    # the axes are drawn from their own stream: oblique never changes bones or offsets
    plain, oblique = random_subject(7), random_subject(7, oblique=True)
    assert plain.bone_lengths == oblique.bone_lengths and plain.offsets == oblique.offsets
    assert plain.axis_tilts == {} and set(oblique.axis_tilts) == set(JOINTS)
    # bone deviations: relative sd as requested, clipped at 3 sd, per bone (not per digit)
    hl = 0.19
    nominal = bone_lengths_from_hand_length(hl)
    subjects = [random_subject(s, hand_length=hl, bone_sd=0.06) for s in range(40)]
    ratios = np.array([[sub.bone_lengths[d][b] / nominal[d][b] for d in BONE_FRACTIONS
                        for b in BONE_FRACTIONS[d]] for sub in subjects])
    assert ratios.size == 40 * 19
    assert abs(ratios.std() - 0.06) < 0.006 and abs(ratios.mean() - 1.0) < 0.006
    assert np.all(np.abs(ratios - 1.0) <= 3 * 0.06 + 1e-12)
    assert abs(np.corrcoef(ratios[:, 5], ratios[:, 6])[0, 1]) < 0.4
    assert all(sub.hand_length == hl for sub in subjects)
    # offsets: default + N(0, sd), clipped into [4, 15] mm
    defaults = default_offsets()
    dev = np.array([[sub.offsets[c] - defaults[c] for c in CORS] for sub in subjects])
    assert abs(dev.std() - 0.002) < 0.0003 and abs(dev.mean()) < 0.0003
    wide = [random_subject(s, offset_sd=0.005).offsets for s in range(20)]
    values = np.array([[o[c] for c in CORS] for o in wide])
    assert values.min() >= 0.004 and values.max() <= 0.015
    assert np.isclose(values.min(), 0.004) or np.isclose(values.max(), 0.015)
    # sd 0: the tables exactly
    exact = random_subject(3, bone_sd=0.0, offset_sd=0.0)
    assert exact.bone_lengths == bone_lengths_from_hand_length(DEFAULT_HAND_LENGTH)
    assert exact.offsets == default_offsets()


@pytest.mark.parametrize('oblique, side', [(False, 'right'), (True, 'right'), (True, 'left')])
def test_subject_truth_rigid(oblique, side):
    subject = random_subject(11, hand_length=0.175, bone_sd=0.07, offset_sd=0.0025,
                             oblique=oblique)
    trial = simulate_sequence(('THUMB', 'ROM'), rate=25.0, seed=5, side=side, noise=0.0,
                              subject=subject)
    assert trial.hand_length == subject.hand_length
    assert trial.bone_lengths == subject.bone_lengths
    assert trial.offsets == subject.offsets and trial.offsets != default_offsets()
    assert trial.axis_tilts == subject.axis_tilts
    assert isinstance(trial.bone_lengths, dict) and isinstance(trial.offsets, dict)
    for marker, cor in _marker_cor_pairs():
        dist = np.linalg.norm(_lm(trial, marker) - _cor(trial, cor), axis=1)
        np.testing.assert_allclose(dist, subject.offsets[cor], rtol=0.0, atol=1e-9,
                                   err_msg=marker)
    bt0 = np.linalg.norm(_lm(trial, 'BT0') - _cor(trial, 'thumb_cmc'), axis=1)
    np.testing.assert_allclose(bt0, subject.offsets['thumb_cmc'], rtol=0.0, atol=1e-9)
    vecs = trial.bone_vectors()
    for digit in DIGITS:
        lengths = np.linalg.norm(vecs[digit], axis=2)
        for k, bone in enumerate(DIGIT_CHAINS[digit].bones):
            np.testing.assert_allclose(lengths[:, k], subject.bone_lengths[digit][bone],
                                       rtol=0.0, atol=1e-9, err_msg=f'{digit} {bone}')
    # the index and middle metacarpals place the MCP: the distance to the cluster on the
    # 3rd metacarpal is rigid
    for name in ('index_mcp', 'middle_mcp'):
        d = np.linalg.norm(_cor(trial, name) - _lm(trial, 'BH0'), axis=1)
        np.testing.assert_allclose(d, d[0], atol=1e-9)


def test_subject_seed_streams():
    # a subject does not change the pose, the motion or the noise of a seed
    subject = random_subject(4)
    a = simulate('D2', rate=RATE, seed=6, noise=0.001, subject=subject)
    b = simulate('D2', rate=RATE, seed=6, noise=0.001)
    np.testing.assert_array_equal(a.hand2world, b.hand2world)
    np.testing.assert_array_equal(a.q, b.q)
    clean_a = simulate('D2', rate=RATE, seed=6, subject=subject)
    clean_b = simulate('D2', rate=RATE, seed=6)
    np.testing.assert_allclose(a.markers - clean_a.markers, b.markers - clean_b.markers,
                               atol=1e-15)
    assert np.abs(a.cors - b.cors).max() > 1e-3


# ---------------------------------------------------------------------------------------------
# Oblique axes
# ---------------------------------------------------------------------------------------------

def test_zero_tilts_reproduce_the_ideal_trial_exactly():
    ideal = simulate('D3', rate=RATE, seed=2, side='left')
    for tilts in ({}, {j: (0.0, 0.0) for j in JOINTS}):
        trial = simulate('D3', rate=RATE, seed=2, side='left',
                         subject=_nominal_subject(axis_tilts=tilts))
        for name in ('markers', 'cors', 'tips', 'cmc', 'q', 'hand2world'):
            np.testing.assert_array_equal(getattr(trial, name), getattr(ideal, name),
                                          err_msg=name)
    subject = random_subject(5)
    zero = dataclasses.replace(subject, axis_tilts={j: (0.0, 0.0) for j in JOINTS})
    a, b = (simulate('ROM', rate=RATE, subject=s) for s in (subject, zero))
    np.testing.assert_array_equal(a.markers, b.markers)


def test_oblique_tilt_magnitudes():
    for seed in range(5):
        subject = random_subject(seed, oblique=True)
        for joint, (tilt_a, tilt_b) in subject.axis_tilts.items():
            prefix = joint.rsplit('_', 1)[0]
            lo, hi = (5.0, 10.0) if prefix in ('ring_cmc', 'ring_mcp', 'little_cmc',
                                               'little_mcp') else (2.0, 6.0)
            tilts = [tilt_b] if not joint.endswith('_flex') else [tilt_a, tilt_b]
            for tilt in np.degrees(np.abs(tilts)):
                assert lo - 1e-9 <= tilt <= hi + 1e-9, joint
            if not joint.endswith('_flex'):
                # the joint's two axes are 3-8 deg off perpendicular
                cos = subject.joint_axis(joint) @ subject.joint_axis(f'{prefix}_flex')
                assert 3.0 - 1e-6 <= abs(np.degrees(np.arcsin(cos))) <= 8.0 + 1e-6, joint
        for joint in JOINTS:
            assert np.isclose(np.linalg.norm(subject.joint_axis(joint)), 1.0)
    ideal = random_subject(0)
    np.testing.assert_array_equal(ideal.joint_axis('index_pip_flex'), [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(ideal.joint_axis('index_mcp_abd'), [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match='joint'):
        ideal.joint_axis('index_knuckle')


def _in_hand(trial, points):
    """World points (N, 3) of a right hand in H."""
    rot, trans = trial.hand2world[:, :3, :3], trial.hand2world[:, :3, 3]
    return np.einsum('nji,nj->ni', rot, points - trans)


def _plane_normal(points):
    centred = points - points.mean(axis=0)
    return np.linalg.svd(centred)[2][2]


def _axis_angle_deg(a, b):
    return np.degrees(np.arccos(min(1.0, abs(a @ b))))


def _index_axes(subject):
    """Index PIP and MCP flexion axes in H, estimated from the truth points of CURL and MCP."""
    curl = simulate('CURL', rate=RATE, seed=1, subject=subject)
    mcp = simulate('MCP', rate=RATE, seed=1, subject=subject)
    moving = curl.q[:, JOINTS.index('index_pip_flex')] > 0.05
    u_pip = _plane_normal(_in_hand(curl, _cor(curl, 'index_dip'))[moving])
    moving = mcp.q[:, JOINTS.index('index_mcp_flex')] > 0.05
    u_mcp = _plane_normal(_in_hand(mcp, _cor(mcp, 'index_pip'))[moving])
    return u_pip, u_mcp


def test_oblique_axes_are_oblique():
    u_pip, u_mcp = _index_axes(random_subject(2))
    assert _axis_angle_deg(u_pip, u_mcp) < 1e-6
    subject = random_subject(2, oblique=True)
    u_pip, u_mcp = _index_axes(subject)
    angle = _axis_angle_deg(u_pip, u_mcp)
    assert angle > 1.0
    # ... and it is the angle between the subject's own axes (the MCP is at zero in CURL)
    truth = _axis_angle_deg(subject.joint_axis('index_pip_flex'),
                            subject.joint_axis('index_mcp_flex'))
    assert abs(angle - truth) < 1e-6
    # zero angles are still S1: straight digits
    trial = simulate('S1', rate=10.0, subject=subject)
    for digit in DIGITS:
        dirs = np.diff(trial.chain_points(digit)[0], axis=0)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        np.testing.assert_allclose(np.cross(dirs[:-1], dirs[1:]), 0.0, atol=1e-12)


def test_oblique_truth_angle_is_about_the_tilted_axis():
    # a 1-DoF joint turns the distal bone about its axis u by q: the angle between the bones
    # obeys cos(angle) = cos q + (1 - cos q) (u . x)^2, x the proximal bone's direction
    subject = random_subject(9, oblique=True)
    trial = simulate('CURL', rate=RATE, subject=subject)
    vecs = trial.bone_vectors()
    for digit in ('index', 'middle', 'ring', 'little'):
        off = 1 if digit in ('ring', 'little') else 0
        for j, joint in enumerate(('pip', 'dip')):
            name = f'{digit}_{joint}_flex'
            q = trial.q[:, JOINTS.index(name)]
            ux = subject.joint_axis(name)[0]
            cos = np.cos(_angle(vecs[digit][:, off + j], vecs[digit][:, off + j + 1]))
            np.testing.assert_allclose(cos, np.cos(q) + (1.0 - np.cos(q)) * ux ** 2,
                                       atol=1e-9, err_msg=name)
            assert abs(ux) > np.sin(np.radians(1.0))
    # with oblique axes the fingers no longer flex in one plane
    trial = simulate('D3', rate=RATE, subject=subject)
    pts = np.stack([_cor(trial, f'index_{j}') for j in ('mcp', 'pip', 'dip')]
                   + [trial.tips[:, DIGITS.index('index')]], axis=1)
    sv = np.linalg.svd(pts - pts.mean(axis=1, keepdims=True), compute_uv=False)
    assert sv[:, 2].max() > 1e-5  # the ideal hand: < 1e-9 (test_planar_fingers)


# ---------------------------------------------------------------------------------------------
# Protocol and range-of-motion tasks
# ---------------------------------------------------------------------------------------------

NEW_TASKS = PROTOCOL_TASKS + ('ROM',)


@pytest.fixture(scope='module')
def protocol():
    return {task: simulate(task, rate=RATE, seed=3) for task in NEW_TASKS}


def _q(trial, name):
    return np.degrees(trial.q[:, JOINTS.index(name)])


def _ptp(trial, name):
    return np.ptp(_q(trial, name))


def _assert_plausible(q, label):
    """Joint angles (N, 26) rad within anatomical limits."""
    deg = np.degrees(q)
    for k, name in enumerate(JOINTS):
        if name.endswith('_flex'):
            assert deg[:, k].min() >= -5.0 - 1e-9, (label, name)
        if name.endswith(('mcp_flex',)) and not name.startswith('thumb'):
            assert deg[:, k].max() <= 90.0, (label, name)
        if name.endswith('pip_flex'):
            assert deg[:, k].max() <= 110.0, (label, name)
        if name.endswith('dip_flex'):
            assert deg[:, k].max() <= 80.0, (label, name)
        if name.endswith('_abd'):
            assert np.abs(deg[:, k]).max() <= 25.0 + 1e-9, (label, name)
        if name.endswith('cmc_flex') and not name.startswith('thumb'):
            assert np.abs(deg[:, k]).max() <= 10.0, (label, name)
    assert np.abs(deg[:, JOINTS.index('thumb_ip_pron')]).max() <= 15.0


def test_new_tasks_listed():
    assert PROTOCOL_TASKS == ('MCP', 'CURL', 'SPREAD', 'THUMB')
    assert set(NEW_TASKS) <= set(TASKS) and set(TASKS) == set(DEFAULT_DURATIONS)
    assert DEFAULT_DURATIONS['ROM'] >= 20.0


@pytest.mark.parametrize('task', NEW_TASKS)
def test_new_task_start_end_range_smooth(protocol, task):
    trial = protocol[task]
    assert np.isclose(trial.time[-1], DEFAULT_DURATIONS[task])
    np.testing.assert_allclose(trial.q[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(trial.hand2world[-1], trial.hand2world[0], atol=1e-12)
    assert np.ptp(trial.hand2world[:, :3, 3], axis=0).max() > 0.005  # the slow world motion
    assert np.abs(np.diff(trial.q, axis=0)).max() < 0.08  # rad per 20 ms
    _assert_plausible(trial.q, task)
    for duration in (3.3, 41.0):
        q = simulate(task, rate=RATE, duration=duration).q
        np.testing.assert_allclose(q[[0, -1]], 0.0, atol=1e-12)
        _assert_plausible(q, f'{task} {duration} s')


def test_mcp_task(protocol):
    trial = protocol['MCP']
    fingers = ('index', 'middle', 'ring', 'little')
    for k, digit in enumerate(fingers):
        assert _ptp(trial, f'{digit}_mcp_flex') > 60.0
        assert _ptp(trial, f'{digit}_pip_flex') < 1.0 and _ptp(trial, f'{digit}_dip_flex') < 1.0
        assert _ptp(trial, f'{digit}_mcp_abd') < 1.0
        # one finger at a time: in its quarter of the trial the others are still
        quarter = (trial.time > k * 4.0) & (trial.time < (k + 1) * 4.0)
        for other in fingers:
            flex = _q(trial, f'{other}_mcp_flex')[quarter]
            assert (flex.max() > 60.0) == (other == digit)
            if other != digit:
                assert np.all(flex == 0.0)
        # two cycles per finger
        flex = _q(trial, f'{digit}_mcp_flex')[quarter]
        peaks = np.sum((flex[1:-1] > flex[:-2]) & (flex[1:-1] >= flex[2:]) & (flex[1:-1] > 30))
        assert peaks == 2
    for digit, (lo, hi) in (('ring', (1.0, 6.0)), ('little', (2.0, 8.0))):
        assert lo < _q(trial, f'{digit}_cmc_flex').max() < hi
    for name in JOINTS:
        if name.startswith('thumb'):
            assert _ptp(trial, name) == 0.0


def test_curl_task(protocol):
    trial = protocol['CURL']
    for digit in ('index', 'middle', 'ring', 'little'):
        assert _ptp(trial, f'{digit}_pip_flex') > 80.0
        assert _ptp(trial, f'{digit}_dip_flex') > 50.0
        assert _ptp(trial, f'{digit}_mcp_flex') < 1.0 and _ptp(trial, f'{digit}_mcp_abd') < 1.0
        # the DIP lags the PIP: it starts and peaks later
        pip, dip = _q(trial, f'{digit}_pip_flex'), _q(trial, f'{digit}_dip_flex')
        assert np.argmax(pip > 1.0) < np.argmax(dip > 1.0)
        assert np.argmax(pip) < np.argmax(dip)
    assert _ptp(trial, 'thumb_ip_flex') > 50.0
    assert _ptp(trial, 'thumb_mcp_flex') == 0.0 and _ptp(trial, 'thumb_cmc_flex') == 0.0


def test_spread_task(protocol):
    trial = protocol['SPREAD']
    for digit, amp in (('index', 15.0), ('middle', 6.0), ('ring', 15.0), ('little', 15.0)):
        abd = _q(trial, f'{digit}_mcp_abd')
        assert np.ptp(abd) > amp
        assert _ptp(trial, f'{digit}_pip_flex') == 0.0
        # ab/ad excited at two flexions: straight and at 30 deg MCP flexion
        flex = _q(trial, f'{digit}_mcp_flex')
        wide = np.abs(abd) > 0.5 * np.abs(abd).max()
        assert flex[wide].min() < 1.0 and flex[wide].max() > 25.0
        assert np.isclose(flex.max(), 30.0)
    # spread: index radial (-), ring and little ulnar (+), together
    k = np.argmax(_q(trial, 'little_mcp_abd'))
    assert _q(trial, 'index_mcp_abd')[k] < -15.0 and _q(trial, 'ring_mcp_abd')[k] > 10.0


def test_thumb_task(protocol):
    trial = protocol['THUMB']
    for name, amp in (('thumb_cmc_abd', 40.0), ('thumb_cmc_flex', 40.0),
                      ('thumb_mcp_abd', 20.0), ('thumb_mcp_flex', 20.0),
                      ('thumb_ip_flex', 40.0), ('thumb_ip_pron', 8.0)):
        assert _ptp(trial, name) > amp, name
    # circumduction (the last 5 s): the CMC traces a cone of +-25 deg about 25 deg flexion
    circ = trial.time > 7.0
    abd, flex = _q(trial, 'thumb_cmc_abd')[circ], _q(trial, 'thumb_cmc_flex')[circ]
    np.testing.assert_allclose(np.hypot(abd, flex - 25.0), 25.0, atol=1e-9)
    assert abd.min() < -24.0 and abd.max() > 24.0 and flex.max() > 49.0
    for name in ('ring_cmc_abd', 'ring_cmc_flex', 'little_cmc_abd', 'little_cmc_flex'):
        assert 1.0 < _ptp(trial, name) <= 10.0, name  # the palm arc, a few degrees
    # opposition: the thumb tip reaches each fingertip in turn
    for k, digit in enumerate(('index', 'middle', 'ring', 'little'), start=1):
        dist = np.linalg.norm(trial.tips[:, 0] - trial.tips[:, k], axis=1)
        assert dist.min() < 0.02, digit


def test_rom_task(protocol):
    trial = protocol['ROM']
    deg = np.degrees(trial.q)
    for k, name in enumerate(JOINTS):
        lo, hi = np.degrees(ROM_RANGES[name])
        assert lo - 1e-9 <= deg[:, k].min() and deg[:, k].max() <= hi + 1e-9, name
        assert np.ptp(deg[:, k]) > 0.5 * (hi - lo), name
    for seed in (3, 4, 5):
        q = trial.q if seed == 3 else simulate('ROM', rate=25.0, seed=seed).q
        r = np.corrcoef(q.T)
        np.fill_diagonal(r, 0.0)
        assert np.abs(r).max() < 0.5, seed
    # the phases come from the seed
    assert not np.allclose(simulate('ROM', rate=10.0, seed=1).q,
                           simulate('ROM', rate=10.0, seed=2).q)
    np.testing.assert_array_equal(simulate('ROM', rate=10.0, seed=1).q,
                                  simulate('ROM', rate=10.0, seed=1, noise=0.001).q)


def test_protocol_sequence_continuous():
    tasks = ('S1',) + PROTOCOL_TASKS + ('ROM',)
    subject = random_subject(6, oblique=True)
    seq = simulate_sequence(tasks, rate=RATE, seed=4, subject=subject)
    assert seq.task == '+'.join(tasks)
    assert [p[0] for p in seq.phases] == list(tasks)
    assert np.isclose(seq.time[-1], sum(DEFAULT_DURATIONS[t] for t in tasks))
    assert np.abs(np.diff(seq.q, axis=0)).max() < 0.08
    assert np.linalg.norm(np.diff(seq.hand2world[:, :3, 3], axis=0), axis=1).max() < 0.01
    assert np.linalg.norm(np.diff(seq.markers, axis=0), axis=2).max() < 0.03
    for _, t0, t1 in seq.phases:
        for t in (t0, t1):
            k = np.argmin(np.abs(seq.time - t))
            np.testing.assert_allclose(seq.q[k], 0.0, atol=1e-12)
    _assert_plausible(seq.q, 'sequence')
    # each phase is the task on its own (angles are phase-relative; ROM's phases are seeded)
    alone = simulate('CURL', rate=RATE, seed=4)
    t0 = seq.phases[2][1]
    k0 = int(round(t0 * RATE))
    np.testing.assert_allclose(seq.q[k0:k0 + len(alone.time) - 1], alone.q[:-1], atol=1e-12)
