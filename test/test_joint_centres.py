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
"""CoRs by intersecting the ||h|| circle about a marker with the bone circle (Appendix 3)."""

from hand_kinematics.kinematics.joint_centres import (
    circle_intersection_volar, cor_in_plane, CorRadii)
import numpy as np


def test_intersection_matches_law_of_cosines_construction():
    """A worked DIP triangle: marker at the origin, tip distal, CoR volar (+y)."""
    cor = np.array([0.0015, 0.009])          # DIP CoR below (volar of) its marker
    flex = np.radians(35)
    tip = cor + 0.018 * np.array([np.cos(flex), np.sin(flex)])
    h, l_dp = np.linalg.norm(cor), 0.018
    p, gap = circle_intersection_volar(tip[None], h, l_dp)
    np.testing.assert_allclose(p[0], cor, atol=1e-12)
    assert gap[0] == 0
    # the paper's alpha: angle at the marker between the tip and the CoR, law of cosines
    length = np.linalg.norm(tip)
    alpha = np.arccos((l_dp ** 2 - length ** 2 - h ** 2) / (-2 * length * h))
    cos_alpha = tip @ cor / (length * h)
    np.testing.assert_allclose(np.cos(alpha), cos_alpha, atol=1e-12)


def test_volar_side_is_chosen_for_any_flexion():
    for deg in (-20, 0, 45, 90, 120):
        cor = np.array([0.0, 0.01])
        flex = np.radians(deg)
        nxt = cor + 0.03 * np.array([np.cos(flex), np.sin(flex)])
        p, _ = circle_intersection_volar(nxt[None], 0.01, 0.03)
        np.testing.assert_allclose(p[0], cor, atol=1e-12)


def test_circles_that_miss_report_the_gap():
    p, gap = circle_intersection_volar(np.array([[0.1, 0.0]]), 0.01, 0.03)
    np.testing.assert_allclose(gap[0], 0.1 - 0.04, atol=0.03)
    assert gap[0] > 0 and np.isfinite(p).all()


def test_cor_in_plane_same_for_one_point_a_batch_and_a_broadcast_stack():
    """One point, part of a batch, the batch and a broadcast stack give the same CoRs."""
    rng = np.random.default_rng(11)
    n = 600
    angle = rng.uniform(-1.0, 1.0, n)
    plane = np.zeros((n, 2, 3))
    plane[:, 0, 0], plane[:, 0, 1] = np.cos(angle), np.sin(angle)
    plane[:, 1, 0], plane[:, 1, 1] = -np.sin(angle), np.cos(angle)
    origin = rng.normal(scale=0.01, size=(n, 3))
    origin[:, 2] = 0.0
    nxt = origin + 0.03 * plane[:, 0] + rng.normal(scale=0.002, size=(n, 3)) * [1, 1, 0]
    cor, gap = cor_in_plane(nxt, plane, origin, 0.01, 0.03)
    # Each CoR is at ||h|| from the marker and l from the next point where the circles meet.
    meet = gap == 0.0
    assert meet.sum() > n // 2
    np.testing.assert_allclose(np.linalg.norm(cor - origin, axis=1)[meet], 0.01, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(cor - nxt, axis=1)[meet], 0.03, atol=1e-12)
    small, small_gap = cor_in_plane(nxt[:5], plane[:5], origin[:5], 0.01, 0.03)
    np.testing.assert_allclose(small, cor[:5], atol=1e-15)
    np.testing.assert_allclose(small_gap, gap[:5], atol=1e-15)
    one, one_gap = cor_in_plane(nxt[3], plane[3], origin[3], 0.01, 0.03)
    assert one.shape == (3,) and np.shape(one_gap) == ()
    np.testing.assert_allclose(one, cor[3], atol=1e-15)
    # A plane stack that broadcasts against the points works on both paths.
    wide, _ = cor_in_plane(nxt, np.broadcast_to(plane, (2, n, 2, 3)), origin, 0.01, 0.03)
    assert wide.shape == (2, n, 3)
    np.testing.assert_allclose(wide[1], cor, atol=1e-15)


def test_cor_in_plane_precomputed_radii_match_plain_radii():
    """Precomputed radii match plain radii (strided views, NaN, miss, coincident points)."""
    rng = np.random.default_rng(3)
    np_err = np.errstate(invalid='ignore', divide='ignore')   # coincident points
    with np_err:
        for n in (5, 2, 600):
            angle = rng.uniform(-2.0, 2.0, (1, n))
            planes = np.zeros((1, n, 4, 2, 3))
            plane = planes[:, :, 1]                 # a non-contiguous view, as the pipeline's
            plane[..., 0, 0], plane[..., 0, 1] = np.cos(angle), np.sin(angle)
            plane[..., 1, 0], plane[..., 1, 1] = -np.sin(angle), np.cos(angle)
            points = np.zeros((1, n, 5, 3))
            origin, nxt = points[:, :, 1], points[:, :, 2]
            origin[...] = rng.normal(scale=0.01, size=(1, n, 3))
            nxt[...] = origin + rng.normal(scale=0.03, size=(1, n, 3))
            nxt[0, 0] = np.nan                      # a missing marker
            nxt[0, 1] = origin[0, 1] + [0.2, 0.0, 0.0]   # circles that miss
            if n > 2:
                plane[0, -1, 1, 2] = np.nan         # a NaN plane
                nxt[0, 2] = origin[0, 2]            # coincident points
            r_h, r_l = rng.uniform(0.005, 0.015, n), rng.uniform(0.02, 0.04, n)
            cor, gap = cor_in_plane(nxt, plane, origin, r_h, r_l)
            assert np.isnan(cor[0, 0]).all() and gap[0, 0] == 0.0
            assert gap[0, 1] > 0.05 and np.isfinite(cor[0, 1]).all()
            radii = CorRadii(r_h, r_l)
            cor2, gap2 = cor_in_plane(nxt, plane, origin, radii)
            np.testing.assert_allclose(cor2, cor, atol=1e-15, rtol=0)
            np.testing.assert_array_equal(gap2, gap)
