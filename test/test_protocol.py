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
"""The calibration protocol's coverage checks, on the simulator's true joint angles."""

from hand_kinematics import protocol
from hand_kinematics.simulator import PROTOCOL_TASKS, simulate
import numpy as np


def _q(tasks, rate=100.0):
    return np.concatenate([simulate(t, rate=rate, seed=i).q for i, t in enumerate(tasks)])


def test_protocol_tasks_match():
    assert protocol.PROTOCOL_TASKS == PROTOCOL_TASKS


def test_the_protocol_covers_itself():
    cover = protocol.coverage(_q(PROTOCOL_TASKS))
    assert cover.complete, cover.summary()
    assert 'covers' in cover.summary()


def test_a_grasp_does_not_cover_the_protocol():
    cover = protocol.coverage(_q(('D2', 'D3')))
    assert not cover.complete
    assert set(cover.missing_tasks()) >= {'MCP', 'CURL', 'THUMB'}
    assert 'MCP' in cover.summary()


def test_each_task_covers_its_own_requirements():
    for task in PROTOCOL_TASKS:
        cover = protocol.coverage(_q((task,)))
        assert all(r.task == task for r in cover.met), (task, [r.task for r in cover.met])
        assert not [r for r in cover.missing if r.task == task], task


def test_motion_amount_ignores_noise_on_a_still_hand():
    rng = np.random.default_rng(0)
    still = rng.normal(0.0, np.radians(2.0), (500, 26))
    still[rng.integers(0, 500, 5), 5] = np.radians(15.0)      # a few outliers
    assert protocol.motion_amount(still) < protocol.MIN_MOTION
    assert protocol.motion_amount(_q(('MCP',))) > np.radians(60.0)
