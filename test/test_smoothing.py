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
"""The One-Euro filter of the teleoperation input (retargeting.smoothing)."""

import math

from hand_kinematics.identification import default_calibration
from hand_kinematics.model.names import JOINTS
from hand_kinematics.retargeting.config import config_from_dict, ConfigError
from hand_kinematics.retargeting.keypoints import human_from_q
from hand_kinematics.retargeting.smoothing import (
    HumanSmoother, OneEuroFilter, OneEuroSettings, SMOOTHING_DEFAULTS)
import numpy as np
import pytest
from scipy.signal import lfilter

RATE = 100.0


def run(settings, x, rate=RATE):
    """Filter the rows of ``x`` (N, k) sampled at ``rate``."""
    f = OneEuroFilter(settings, x.shape[1])
    return np.array([f(row, i / rate) for i, row in enumerate(x)])


def test_without_beta_it_is_a_first_order_low_pass():
    # Oracle: scipy's IIR y[n] = y[n-1] + a (x[n] - y[n-1]), started at x[0].
    x = np.random.default_rng(3).normal(size=(300, 2)).cumsum(axis=0)
    cutoff = 3.0
    a = 1.0 / (1.0 + RATE / (2.0 * math.pi * cutoff))
    y = run(OneEuroSettings(min_cutoff=cutoff, beta=0.0), x)
    expected = np.stack([lfilter([a], [1.0, a - 1.0], col[1:], zi=[(1.0 - a) * col[0]])[0]
                         for col in x.T], axis=1)
    np.testing.assert_allclose(y[0], x[0])
    np.testing.assert_allclose(y[1:], expected, rtol=0, atol=1e-12)


def test_still_noise_is_smoothed_and_fast_motion_follows():
    rng = np.random.default_rng(4)
    t = np.arange(400) / RATE
    still = 0.3 + rng.normal(scale=0.01, size=(400, 1))
    y = run(SMOOTHING_DEFAULTS, still)
    assert y[100:].std() < still[100:].std() / 3          # noise of a held hand
    # A fast flexion (1.5 rad in 0.3 s): a larger beta lags less.
    ramp = np.clip((t - 1.0) / 0.3, 0.0, 1.0)[:, None] * 1.5
    lag = [np.abs(run(OneEuroSettings(min_cutoff=1.0, beta=b), ramp) - ramp).max()
           for b in (0.0, 0.5, 5.0)]
    assert lag[0] > lag[1] > lag[2]


def test_nan_passes_and_restarts():
    f = OneEuroFilter(SMOOTHING_DEFAULTS, 2)
    f(np.array([0.0, 0.0]), 0.0)
    f(np.array([1.0, 1.0]), 0.01)
    out = f(np.array([np.nan, 1.0]), 0.02)
    assert np.isnan(out[0]) and np.isfinite(out[1])
    out = f(np.array([5.0, 1.0]), 0.03)
    assert out[0] == 5.0                                   # restarted, unfiltered
    # Time not moving forward restarts everything.
    out = f(np.array([7.0, 7.0]), 0.03)
    np.testing.assert_array_equal(out, [7.0, 7.0])


@pytest.mark.parametrize('values, word', [
    ({'min_cutoff': 0.0}, 'min_cutoff'), ({'beta': -1.0}, 'beta'),
    ({'d_cutoff': float('nan')}, 'd_cutoff')])
def test_settings_are_validated(values, word):
    with pytest.raises(ValueError, match=word):
        OneEuroSettings(**values)


def minimal(**extra):
    data = {'side': 'right', 'base_link': 'palm',
            'fingers': {'index': {'human': 'index', 'tip_link': 'tip'}}}
    data.update(extra)
    return data


def test_configuration_entry():
    assert config_from_dict(minimal()).smoothing == SMOOTHING_DEFAULTS
    assert config_from_dict(minimal(smoothing=None)).smoothing is None
    cfg = config_from_dict(minimal(smoothing={'min_cutoff': 1.0, 'beta': 2.0}))
    assert cfg.smoothing == OneEuroSettings(min_cutoff=1.0, beta=2.0)
    with pytest.raises(ConfigError, match='smoothing: unknown keys'):
        config_from_dict(minimal(smoothing={'cutoff': 1.0}))
    with pytest.raises(ConfigError, match='min_cutoff'):
        config_from_dict(minimal(smoothing={'min_cutoff': -1.0}))


def test_human_smoother_rebuilds_keypoints_from_filtered_angles():
    cal = default_calibration(side='right')
    rng = np.random.default_rng(5)
    q = np.tile(np.linspace(0.0, 0.8, len(JOINTS)), (50, 1)) + rng.normal(
        scale=0.01, size=(50, len(JOINTS)))
    q[20:25, JOINTS.index('index_pip_flex')] = np.nan
    smoother = HumanSmoother(cal, SMOOTHING_DEFAULTS)
    times = np.arange(len(q)) / RATE
    hand = smoother.smooth(q, times)
    direct = human_from_q(cal, hand.q)
    np.testing.assert_allclose(hand.tips, direct.tips, equal_nan=True)
    assert not hand.valid[22, 1] and hand.valid[30, 1]
    assert np.nanstd(np.diff(hand.q[30:], axis=0)) < np.nanstd(np.diff(q[30:], axis=0))
    off = HumanSmoother(cal, None).smooth(q, times)
    np.testing.assert_array_equal(off.q, q)
