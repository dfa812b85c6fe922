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
"""The plausibility gate: markers that do not fit the hand give no confident numbers."""

from hand_kinematics.identification import identify
from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index
from hand_kinematics.pipeline import HandPipeline, PLAUSIBILITY_LIMIT
from hand_kinematics.simulator import simulate
import numpy as np
import pytest

RING = [landmark_index(n) for n in ('MCP4', 'PIP4', 'DIP4', 'Tip4')]
RING_JOINTS = [j for j, n in enumerate(JOINTS) if n.startswith('ring_')]


@pytest.fixture(scope='module')
def case():
    s1 = simulate('S1', duration=0.5, rate=20.0, seed=71)
    cal = identify(s1.markers, s1.hand_length)
    rom = simulate('ROM', duration=10.0, rate=30.0, noise=0.0003, seed=72)
    return cal, rom


@pytest.mark.parametrize('refine_steps', [0, 5])
def test_markers_of_another_body_are_gated(case, refine_steps):
    cal, rom = case
    markers = rom.markers.copy()
    rng = np.random.default_rng(73)
    markers[:, RING] += rng.uniform(-0.3, 0.3, (len(markers), 4, 3))     # body markers
    r = HandPipeline(cal, refine_steps=refine_steps).process(markers)
    ring = DIGITS.index('ring')
    assert r.implausible[:, ring].mean() > 0.9
    assert not r.digit_valid[r.implausible[:, ring], ring].any()
    assert np.isnan(r.q[r.implausible[:, ring]][:, RING_JOINTS]).all()
    # The evidence stays, the other digits are untouched.
    assert np.nanmax(r.errors[:, RING]) > PLAUSIBILITY_LIMIT
    assert not np.delete(r.implausible, ring, axis=1).any()
    ungated = HandPipeline(cal, refine_steps=refine_steps, plausibility_limit=None)
    assert not ungated.process(markers).implausible.any()


def test_a_real_hand_is_not_gated(case):
    cal, rom = case
    for steps in (0, 5):
        assert not HandPipeline(cal, refine_steps=steps).process(rom.markers).implausible.any()


def test_limit_is_validated(case):
    cal, _ = case
    for bad in (0.0, -1.0, 'x', float('nan')):
        with pytest.raises(ValueError, match='plausibility_limit'):
            HandPipeline(cal, plausibility_limit=bad)
