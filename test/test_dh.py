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
"""D-H links and chains: the transform itself, and the closed-form inverse (Appendix 2)."""

from hand_kinematics.kinematics.dh import (
    chain_forward, chain_inverse, chain_links, dh_transform, invert_transform, LAYOUTS,
    transform_points)
from hand_kinematics.model.dh_tables import DH_TABLE
from hand_kinematics.model.names import DIGIT_CHAINS, JOINTS
import numpy as np
import pytest


def _rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    if axis == 'x':
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_dh_transform_is_rz_tz_tx_rx():
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta, d, a, alpha = rng.uniform(-3, 3), rng.normal(), rng.normal(), rng.uniform(-3, 3)
        expected = np.eye(4)
        expected[:3, :3] = _rot('z', theta)
        step = np.eye(4)
        step[2, 3] = d
        expected = expected @ step
        step = np.eye(4)
        step[0, 3] = a
        expected = expected @ step
        step = np.eye(4)
        step[:3, :3] = _rot('x', alpha)
        expected = expected @ step
        np.testing.assert_allclose(dh_transform(theta, d, a, alpha), expected, atol=1e-12)


def test_invert_transform_and_points():
    T = dh_transform(0.3, 0.01, 0.05, 1.2)
    np.testing.assert_allclose(T @ invert_transform(T), np.eye(4), atol=1e-12)
    p = np.array([0.01, -0.02, 0.03])
    np.testing.assert_allclose(transform_points(T, p), (T @ np.append(p, 1))[:3])


def test_layouts_follow_tables_and_names():
    assert tuple(n for d in DIGIT_CHAINS for n in LAYOUTS[d].names) == JOINTS
    for digit, rows in DH_TABLE.items():
        assert len(rows) == sum(DIGIT_CHAINS[digit].dofs)
        # the last row of every table has no twist, every two-DoF group starts with +pi/2
        assert rows[-1][3] == 0.0
    assert DH_TABLE['thumb'][1][3] == pytest.approx(-np.pi / 2)
    assert DH_TABLE['index'][1][3] == 0.0


def test_two_dof_pair_position_formula():
    """Rz(Qa) Rx(pi/2) Rz(Qb) [L 0 0] = L [cQb cQa, cQb sQa, sQb] (model notes)."""
    qa, qb, length = 0.4, -0.7, 0.05
    T = dh_transform(qa, 0, 0, np.pi / 2) @ dh_transform(qb, 0, length, 0)
    expected = length * np.array([np.cos(qb) * np.cos(qa), np.cos(qb) * np.sin(qa), np.sin(qb)])
    np.testing.assert_allclose(T[:3, 3], expected, atol=1e-15)


@pytest.mark.parametrize('digit', list(DIGIT_CHAINS))
def test_inverse_round_trip_with_offsets(digit):
    """The paper's (B1b) lacks 1/cos Q1; the round trip shows the hypot form is right."""
    rng = np.random.default_rng(7)
    layout = LAYOUTS[digit]
    n, ndof = len(layout.dofs), len(layout.names)
    q = rng.uniform(-1.2, 1.2, (50, ndof))
    lengths = rng.uniform(0.015, 0.06, n)
    offsets = np.where(np.array(layout.dofs) == 1, rng.uniform(-0.003, 0.003, n), 0.0)
    theta_offset = rng.uniform(-0.3, 0.3, ndof)
    points, frames = chain_forward(q, lengths, offsets, layout, theta_offset)
    q2, l2, d2, _, frames2 = chain_inverse(points, layout, theta_offset)
    np.testing.assert_allclose(q2, q, atol=1e-9)
    np.testing.assert_allclose(l2, np.broadcast_to(lengths, l2.shape), atol=1e-12)
    np.testing.assert_allclose(d2, np.broadcast_to(offsets, d2.shape), atol=1e-12)
    np.testing.assert_allclose(frames2, frames, atol=1e-9)


def test_inverse_near_ninety_degrees_does_not_divide():
    layout = LAYOUTS['index']
    q = np.array([[np.pi / 2 - 1e-9, 0.3, 0.2, 0.1]])
    points, _ = chain_forward(q, [0.04, 0.025, 0.02], [0, 0, 0], layout)
    q2 = chain_inverse(points, layout)[0]
    assert np.isfinite(q2).all()
    np.testing.assert_allclose(q2[0, 1:], q[0, 1:], atol=1e-6)


def test_locked_rows_hold_zero_and_project():
    layout = LAYOUTS['thumb']
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.5, 0.5, (10, 6))
    points, _ = chain_forward(q, [0.046, 0.036, 0.029], [0, 0, 0], layout)
    q2 = chain_inverse(points, layout, locked=(4,))[0]
    assert np.all(q2[:, 4] == 0.0)
    np.testing.assert_allclose(q2[:, :4], q[:, :4], atol=1e-9)


def test_chain_links_are_explicit_rows():
    layout = LAYOUTS['ring']
    links = chain_links(layout, [0.06, 0.05, 0.03, 0.02], [0, 0, 0.001, -0.001],
                        np.arange(6) * 0.1)
    assert [lk.name for lk in links] == list(layout.names)
    assert links[1].a == 0.06 and links[1].alpha == pytest.approx(-np.pi / 2)
    assert links[4].d == 0.001 and links[5].theta_offset == pytest.approx(0.5)


def test_stacked_chains_match_the_dh_product_and_a_nan_voids_what_is_distal():
    """
    Padded chains: forward is the product of the tables' D-H transforms, inverse undoes it.

    A NaN angle (forward) or a NaN coordinate of a point (inverse) voids the frames of its
    group and everything distal to it, and nothing proximal.
    """
    from hand_kinematics.kinematics.stacked import StackedChains
    names = ('thumb', 'index', 'ring')
    chains = StackedChains([LAYOUTS[name] for name in names])
    rng = np.random.default_rng(5)
    n, n_c, n_g = 6, chains.n_chains, chains.n_groups
    real = chains.two_dof | chains.one_dof
    a = rng.uniform(-1.0, 1.0, (n, n_c, n_g)) * chains.two_dof
    b = rng.uniform(-1.0, 1.0, (n, n_c, n_g)) * real
    lengths = rng.uniform(0.02, 0.05, (n_c, n_g)) * real
    offsets = rng.uniform(-0.003, 0.003, (n_c, n_g)) * chains.one_dof
    points, joint_R = chains.forward(a, b, lengths, offsets)
    for c, name in enumerate(names):
        layout, pad = LAYOUTS[name], chains.pads[c]
        np.testing.assert_array_equal(points[:, c, :pad + 1], 0.0)
        for i in range(n):
            T = np.eye(4)
            row = 0
            for k, dof in enumerate(layout.dofs):
                g = pad + k
                if dof == 2:
                    T = T @ dh_transform(a[i, c, g], 0.0, 0.0, layout.alphas[row])
                d = offsets[c, g] if dof == 1 else 0.0
                np.testing.assert_allclose(
                    joint_R[i, c, g], (T @ dh_transform(b[i, c, g], 0.0, 0.0, 0.0))[:3, :3],
                    rtol=0, atol=1e-12)
                T = T @ dh_transform(b[i, c, g], d, lengths[c, g], layout.alphas[row + dof - 1])
                np.testing.assert_allclose(points[i, c, g + 1], T[:3, 3], rtol=0, atol=1e-12)
                row += dof
    inv = chains.inverse(points, chains.angle_rules(
        [np.zeros(len(chains.row_group[c])) for c in range(n_c)]))
    np.testing.assert_allclose(inv.a, a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.b, b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.L, np.broadcast_to(lengths, inv.L.shape), atol=1e-12)
    np.testing.assert_allclose(inv.d, np.broadcast_to(offsets, inv.d.shape), atol=1e-12)
    np.testing.assert_allclose(inv.joint_R, joint_R, rtol=0, atol=1e-9)
    np.testing.assert_allclose(inv.origin, points[:, :, :-1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(inv.flex_R), False)
    # A NaN angle of the index's second group, a NaN z of the ring's second point.
    g_a, g_p = chains.pads[1] + 1, chains.pads[2] + 1
    a[1, 1, g_a] = np.nan
    nan_points, nan_R = chains.forward(a, b, lengths, offsets)
    assert np.isnan(nan_R[1, 1, g_a:]).all() and np.isnan(nan_points[1, 1, g_a + 1:]).all()
    assert np.isfinite(nan_R[1, 1, :g_a]).all() and np.isfinite(nan_points[1, 1, :g_a + 1]).all()
    assert np.isfinite(np.delete(nan_R, 1, axis=1)).all()
    points[2, 2, g_p + 1, 2] = np.nan
    inv = chains.inverse(points, chains.angle_rules(
        [np.zeros(len(chains.row_group[c])) for c in range(n_c)]))
    for frames in (inv.joint_R, inv.flex_R):
        assert np.isnan(frames[2, 2, g_p:]).all() and np.isfinite(frames[2, 2, :g_p]).all()
    assert np.isnan(inv.b[2, 2, g_p:]).all() and np.isfinite(inv.b[2, 2, :g_p]).all()
    assert np.isfinite(inv.joint_R[[0, 1, 3, 4, 5]]).all()
