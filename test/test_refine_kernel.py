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
The compiled refinement kernel (``kinematics.refine_kernel``) equals the numpy reference.

Frames come from the independent simulator: random subjects with oblique joint axes,
identified from motion (tilted calibrations, both hands), and table-identified calibrations
of every thumb and palm variant and with polynomial ``d_k(q_k)``. Digits are knocked out (a
marker missing, or left out as the pipeline leaves out an implausible digit: invalid with
finite closed-form angles), frames lose a cluster marker or everything. Every output of
``Refiner.refine`` and the marker errors must agree to 1e-9, with NaN in the same places.
"""

from hand_kinematics.compiled import kernel_available
from hand_kinematics.identification import identify, identify_dynamic
from hand_kinematics.kinematics import refine_kernel
from hand_kinematics.model.names import DIGITS, landmark_index
from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline, to_bh
from hand_kinematics.refinement import DEFAULT_ITERATIONS, Refiner
from hand_kinematics.simulator import (
    PROTOCOL_TASKS, random_subject, simulate, simulate_sequence)
from hand_kinematics.subject import identify_subject
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not kernel_available(), reason='numba kernel unavailable')

ATOL = 1e-9
NAMES = ('q', 'cors', 'cor2bh', 'markers_hat', 'skeletal_d', 'bh2w', 'X')
#: Short protocol trials (s) at 40 Hz: enough for an identification with tilts.
DURATIONS = {'MCP': 8.0, 'CURL': 9.0, 'SPREAD': 4.0, 'THUMB': 6.0}


def _judging_frames(side, seed, **kw):
    """Return a seeded grasp sequence (N, 25, 3) with 0.3 mm noise."""
    return simulate_sequence(('D2', 'D3'), durations=(2.0, 2.0), side=side, rate=25.0,
                             noise=0.0003, seed=seed, **kw).markers


@pytest.fixture(scope='module', params=['right', 'left'])
def oblique(request):
    """Return a random subject's tilted calibration (identified from motion) and frames."""
    side = request.param
    seed = {'right': 61, 'left': 62}[side]
    subject = random_subject(seed, bone_sd=0.05, oblique=True)
    kw = {'subject': subject, 'rate': 40.0, 'noise': 0.0002, 'side': side}
    s1 = simulate('S1', duration=1.0, seed=seed + 1, **kw)
    trials = [simulate(t, duration=DURATIONS[t], seed=seed + 2 + i, **kw).markers
              for i, t in enumerate(PROTOCOL_TASKS)]
    cal = identify_subject(s1.markers, trials, subject.hand_length, side=side,
                           max_dynamic_frames=600).calibration
    assert cal.tilted
    return cal, _judging_frames(side, seed + 10, subject=subject)


def _damaged(markers, rng):
    """Knock out markers: a digit marker in a fifth of the frames, a cluster marker, a frame."""
    m = markers.copy()
    digit_markers = [i for d in DIGITS for i in DIGIT_INDEX[d].needed]
    for t in rng.choice(len(m), len(m) // 5, replace=False):
        m[t, rng.choice(digit_markers)] = np.nan
    m[3, landmark_index('BHx')] = np.nan
    m[5] = np.nan
    return m


def _inputs(cal, markers, rng):
    """Return Refiner.refine's inputs from the closed form, some digits left out."""
    closed = HandPipeline(cal).process(markers)
    X = to_bh(markers, closed.bh2w, cal.side)
    valid = closed.digit_valid & ~closed.implausible
    # Left out as the pipeline leaves out an implausible digit: its closed-form angles stay.
    out = rng.random(valid.shape) < 0.05
    return X, closed.q, valid & ~out, closed.bh2w


def _assert_same(kernel, reference):
    """Every output equal to ATOL, NaN in the same places; the marker errors too."""
    for name, a, b in zip(NAMES, kernel, reference):
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=f'NaN of {name}')
        np.testing.assert_allclose(a, b, atol=ATOL, rtol=0.0, err_msg=name)
    errors = [np.linalg.norm(out[3] - out[6], axis=-1) for out in (kernel, reference)]
    np.testing.assert_array_equal(np.isnan(errors[0]), np.isnan(errors[1]))
    np.testing.assert_allclose(errors[0], errors[1], atol=ATOL, rtol=0.0)


def _compare(cal, markers, seed, steps=(DEFAULT_ITERATIONS,)):
    rng = np.random.default_rng(seed)
    args = _inputs(cal, _damaged(markers, rng), rng)
    fast, slow = Refiner(cal, kernel='numba'), Refiner(cal, kernel='numpy')
    assert fast.kernel == 'numba' and slow.kernel == 'numpy'
    for k in steps:
        _assert_same(fast.refine(*args, k), slow.refine(*args, k))
    return fast, args


def test_equals_the_reference_with_tilted_axes(oblique):
    """Calibrations identified from motion (tilted axes), right and left hands."""
    cal, markers = oblique
    fast, args = _compare(cal, markers, 1, steps=(0, 1, 3, DEFAULT_ITERATIONS))
    # The knocked-out digits and frames came back NaN, the others finite.
    q = fast.refine(*args, DEFAULT_ITERATIONS)[0]
    valid = args[2]
    for c, d in enumerate(DIGITS):
        cols = DIGIT_INDEX[d].joint_slice
        assert np.isnan(q[~valid[:, c], cols]).all()
        assert np.isfinite(q[valid[:, c], cols]).all()
    assert (~valid).any(axis=0).all() and np.isnan(q[5]).all()


@pytest.mark.parametrize('side, variant', [
    ('right', {}), ('left', {}),
    ('left', {'thumb_dof': 4, 'palm_arc': 'static'}), ('right', {'thumb_dof': 5})])
def test_equals_the_reference_without_tilts(side, variant):
    """Table-identified calibrations (no tilts): both hands, thumb and palm variants."""
    s1 = simulate('S1', side=side, duration=0.5, rate=20.0, seed=71)
    cal = identify(s1.markers, s1.hand_length, side, **variant)
    assert not cal.tilted
    _compare(cal, _judging_frames(side, 72), 2, steps=(2, DEFAULT_ITERATIONS))


def test_equals_the_reference_with_polynomial_offsets():
    """A calibration with fitted d_k(q_k): d at the closed-form q, held during the steps."""
    s1 = simulate('S1', duration=0.5, rate=20.0, seed=41)
    d2 = simulate('D2', duration=4.0, rate=25.0, seed=42)
    cal = identify_dynamic(identify(s1.markers, s1.hand_length), [d2.markers], degree=2)
    fast, args = _compare(cal, _judging_frames('right', 43), 3)
    assert fast._constants.d_poly.shape[-1] == 3
    assert np.any(fast.refine(*args, DEFAULT_ITERATIONS)[4])


def test_single_frames_and_threads_do_not_change_the_results(oblique):
    """Serial, parallel and one frame at a time: the same frame function, bit for bit."""
    cal, markers = oblique
    rng = np.random.default_rng(4)
    args = _inputs(cal, _damaged(markers[:40], rng), rng)
    refiner = Refiner(cal)
    constants = refiner._constants
    serial = refine_kernel.refine_frames(constants, *args, DEFAULT_ITERATIONS, parallel=False)
    parallel = refine_kernel.refine_frames(constants, *args, DEFAULT_ITERATIONS,
                                           parallel=True)
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a, b)
    for t in range(0, 40, 7):
        one = refiner.refine(*(a[t:t + 1] for a in args), DEFAULT_ITERATIONS)
        for a, b in zip(one, serial):
            np.testing.assert_array_equal(a[0], b[t])
    # Most frames converge in a few steps (docs/method.md).
    assert np.median(serial.steps) <= 4


def test_kernel_option():
    s1 = simulate('S1', duration=0.3, rate=20.0, seed=81)
    cal = identify(s1.markers, s1.hand_length)
    assert Refiner(cal).kernel == 'numba'
    assert Refiner(cal, kernel='auto').kernel == 'numba'
    assert Refiner(cal, kernel='numpy')._constants is None
    for bad in ('cuda', 'Numba', '', None, 1):
        with pytest.raises(ValueError, match='kernel'):
            Refiner(cal, kernel=bad)


def test_model_markers_equal_the_reference(oblique):
    """The tilted validation path (``Refiner.model_markers``): NaN angles give NaN alike."""
    cal, _ = oblique
    rng = np.random.default_rng(5)
    fast, slow = Refiner(cal, kernel='numba'), Refiner(cal, kernel='numpy')
    theta = fast.theta_offset + rng.normal(0.0, 0.3, (30, len(fast.theta_offset)))
    theta[rng.random(theta.shape) < 0.03] = np.nan
    wide = np.concatenate([theta, theta], axis=1)        # a strided view, as the pipeline's
    a, b = fast.model_markers(wide[:, :theta.shape[1]]), slow.model_markers(theta)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, atol=1e-12, rtol=0.0)
    assert np.isnan(a).any() and np.isfinite(a).any()
