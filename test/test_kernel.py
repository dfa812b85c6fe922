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
The compiled kernel (``kinematics.kernel``) equals the numpy reference to 1e-9.

Every ``HandResult`` field is compared (NaN at the same places, booleans equal) on seeded
simulator trials of both sides with noise, frames with missing markers, invalid digits,
degenerate BH clusters and implausible digits, for every model variant: thumb DoF, palm arc,
{BH} fit, CoR order, 0-3 refinements, the plausibility gate, the Gauss-Newton refinement
(``refine_steps``: the kernel's closed form then the refinement kernel, against the numpy
closed form and refinement), calibrations from
``identify_reference`` (with and without a dynamic ``d(q)`` fit) and from
``subject.identify_subject`` (with its tilted joint axes, whose model markers the numpy
model supplies between the kernel's two halves, and with the tilts removed). Single frames
(the serial entry point), short and long batches (the parallel one) are all checked.
Timings are never asserted (``benchmarks/bench_kernel.py`` measures them).
"""

import dataclasses
import json
import os
from pathlib import Path
import subprocess
import sys

from hand_kinematics.compiled import kernel_available
from hand_kinematics.identification import identify
from hand_kinematics.kinematics import kernel as kernel_module
from hand_kinematics.model.names import landmark_index
from hand_kinematics.pipeline import (
    HandPipeline, HandResult, MAX_PLAUSIBLE_CLUSTER_EDGE, PLAUSIBILITY_LIMIT)
from hand_kinematics.simulator import PROTOCOL_TASKS, random_subject, simulate
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not kernel_available(), reason='numba kernel unavailable')

TOL = 1e-9
FIELDS = [f.name for f in dataclasses.fields(HandResult)]
SEED = 1200


def assert_same(actual, expected, what=''):
    """Assert two HandResults are equal to ``TOL`` with NaN at the same places."""
    for name in FIELDS:
        a, e = getattr(actual, name), getattr(expected, name)
        if name == 'fitted':
            assert a == e, f'{what} fitted'
            continue
        a, e = np.asarray(a), np.asarray(e)
        assert a.shape == e.shape and a.dtype == e.dtype, (
            f'{what} {name}: {a.shape} {a.dtype} != {e.shape} {e.dtype}')
        if e.dtype == bool:
            assert (a == e).all(), f'{what} {name}: booleans differ'
            continue
        nan = np.isnan(e)
        assert (np.isnan(a) == nan).all(), f'{what} {name}: NaN positions differ'
        if (~nan).any():
            worst = np.abs(a[~nan] - e[~nan]).max()
            assert worst <= TOL, f'{what} {name}: differs by {worst:.3e}'


def damaged(markers, rng):
    """Return a copy of ``markers`` (N >= 12) with every kind of bad frame in it."""
    m = markers.copy()
    m[1:4, landmark_index('PIP3')] = np.nan            # middle invalid
    m[2, landmark_index('Tip1')] = np.nan              # and the thumb
    m[3, landmark_index('MCP2')] = np.nan              # the palm fit drops MCP2
    m[4, landmark_index('MCP3')] = np.nan
    m[5, [landmark_index(n) for n in ('MCP4', 'PIP4', 'DIP4', 'Tip4')]] = np.nan
    m[6, landmark_index('BH0')] = np.nan               # no {BH}
    bh0, bhx, bhy = (landmark_index(n) for n in ('BH0', 'BHx', 'BHy'))
    m[7, bhy] = 0.5 * (m[7, bh0] + m[7, bhx])          # collinear BH cluster
    m[8, bhx] = m[8, bh0] + 1e-4                       # BH edge too short
    m[9, landmark_index('DIP5')] += 0.08               # implausible little finger
    m[10, landmark_index('Tip2')] += rng.normal(0.0, 0.01, 3)
    m[11, landmark_index('BTx')] = np.nan              # not needed by any digit
    m[-1] = np.nan                                     # nothing at all
    return m


def trial_markers(side, seed, task='D2', frames=40, noise=0.0005):
    """Seeded simulator frames of ``task``, damaged."""
    trial = simulate(task, side=side, duration=2.0, rate=frames / 2.0, noise=noise, seed=seed)
    return damaged(trial.markers, np.random.default_rng(seed))


def calibrate(side, seed, **kw):
    """Return a calibration from a seeded noise-free S1 (``identify``)."""
    s1 = simulate('S1', side=side, duration=0.5, rate=20.0, seed=seed)
    dynamic = kw.pop('dynamic', None)
    if dynamic:
        kw['dynamic'] = [simulate(dynamic, side=side, duration=2.0, rate=30.0,
                                  seed=seed + 1).markers]
    return identify(s1.markers, s1.hand_length, side=side, offsets=s1.offsets, **kw)


def compare(cal, markers, what, single=4, **kw):
    """Kernel vs reference on ``markers``: the batch and its first ``single`` frames."""
    fast = HandPipeline(cal, kernel='numba', **kw)
    slow = HandPipeline(cal, kernel='numpy', **kw)
    assert fast.kernel == 'numba' and slow.kernel == 'numpy'
    expected = slow.process(markers)
    assert_same(fast.process(markers), expected, f'{what} batch')
    # Into given arrays (``out``), filled with garbage first: the same results.
    out = HandResult.empty(len(markers))
    for name in (n for n in FIELDS if n != 'fitted'):
        getattr(out, name).fill(True if getattr(out, name).dtype == bool else -7.0)
    assert fast.process(markers, out=out) is out
    assert_same(out, expected, f'{what} batch into out')
    for i in range(single):
        assert_same(fast.process(markers[i]), slow.process(markers[i]), f'{what} frame {i}')
    frame = HandResult.empty(1)
    assert_same(fast.process(markers[0], out=frame), slow.process(markers[0]),
                f'{what} frame 0 into out')
    short = markers[:3]                                 # below the parallel threshold
    assert_same(fast.process(short), slow.process(short), f'{what} short batch')


VARIANTS = [
    ('right', {}),
    ('left', {}),
    ('right', {'thumb_dof': 4, 'palm_arc': 'static'}),
    ('left', {'thumb_dof': 5}),
    ('left', {'thumb_dof': 4, 'palm_arc': 'static', 'bh_fit': 'cluster'}),
    ('right', {'bh_fit': 'cluster', 'cor_order': 'distal'}),
    ('right', {'dynamic': 'D1', 'degree': 2}),
    ('left', {'dynamic': 'D3', 'degree': 3, 'palm_arc': 'static'}),
]


@pytest.mark.parametrize('index', range(len(VARIANTS)))
def test_model_variants(index):
    side, kw = VARIANTS[index]
    cal = calibrate(side, SEED + 10 * index, **dict(kw))
    markers = trial_markers(side, SEED + 10 * index + 5)
    compare(cal, markers, f'{side} {kw}')


@pytest.mark.parametrize('side', ['right', 'left'])
def test_refinements_orders_and_gate(side):
    cal = calibrate(side, SEED + 100)
    markers = trial_markers(side, SEED + 101, task='D3', frames=24)
    for cor_order in ('proximal', 'distal'):
        for refinements in range(4):
            for limit in (None, 0.05, 0.004):
                compare(cal, markers, f'{side} {cor_order} {refinements} {limit}', single=2,
                        refinements=refinements, cor_order=cor_order,
                        plausibility_limit=limit)


@pytest.mark.parametrize('index', [0, 1, 2, 4, 7])
def test_refined_model_variants(index):
    """The refinement on the kernel's closed form == the numpy closed form and refinement."""
    side, kw = VARIANTS[index]
    cal = calibrate(side, SEED + 10 * index, **dict(kw))
    markers = trial_markers(side, SEED + 10 * index + 7, frames=24)
    for steps in (1, 3):
        compare(cal, markers, f'{side} {kw} refined {steps}', single=2, refine_steps=steps)


def test_top_eigenvector_against_eigh():
    """The palm fit's eigen solver (Newton + adjugate) == numpy's eigh, up to sign."""
    rng = np.random.default_rng(SEED + 400)
    matrices = [np.diag([0.3, -1.0, 2.0, 0.5]),            # diagonal: a one-hot adjugate
                np.diag([1.0, 1.0, 1.0, 3.0])]              # a repeated lower eigenvalue
    for _ in range(200):
        a = rng.normal(size=(4, 4)) * 10.0 ** rng.uniform(-4, 2)
        matrices.append(a + a.T)
    for A in matrices:
        values, vectors = np.linalg.eigh(A)
        q = np.empty(4)
        kernel_module._top_eigenvector(A.copy(), q)
        assert abs(abs(q @ vectors[:, 3]) - 1.0) < 1e-12, (A, q, values)


def test_serial_chunks_equal_parallel():
    """The serial frame loop over several chunks (a partial last) == the parallel batch."""
    cal = calibrate('left', SEED + 300)
    markers = np.ascontiguousarray(trial_markers('left', SEED + 301, frames=100))
    constants = HandPipeline(cal, kernel='numba')._constants
    assert len(markers) > 3 * kernel_module._CHUNK
    serial = kernel_module._solve_serial(markers, *constants)
    parallel = kernel_module.solve(markers, constants)
    for name, a, b in zip(kernel_module.RESULT_NAMES, serial, parallel):
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_random_poses_many_seeds():
    """Random poses (ROM, protocol tasks) of several seeds, in one long parallel batch."""
    cal = calibrate('right', SEED + 200)
    parts = [simulate(task, duration=1.0, rate=30.0, noise=0.0008, seed=SEED + 201 + i).markers
             for i, task in enumerate(('ROM', 'CURL', 'SPREAD', 'THUMB', 'D1', 'S2'))]
    markers = np.concatenate(parts)
    compare(cal, markers, 'random poses', single=0)
    # Non-contiguous input (every other frame) runs the same.
    compare(cal, markers[::2], 'strided', single=0)


#: A calibration from ``subject.identify_subject`` (made by running this module as a script,
#: ``python3 test/test_kernel.py``: the bundle adjustment takes minutes, too long for a test).
MOTION_CALIBRATION = Path(__file__).resolve().parent / 'data' / 'kernel_motion_calibration.yaml'
MOTION_SEED = 1500


def motion_subject():
    """Return the simulated subject of ``MOTION_CALIBRATION``."""
    return random_subject(MOTION_SEED, bone_sd=0.05, oblique=True)


def make_motion_calibration(path=MOTION_CALIBRATION):
    """Identify ``motion_subject`` from seeded protocol trials and save the calibration."""
    from hand_kinematics.calibration import save_calibration
    from hand_kinematics.subject import identify_subject
    subject = motion_subject()
    kw = {'subject': subject, 'rate': 25.0, 'noise': 0.0002}
    s1 = simulate('S1', duration=1.0, seed=MOTION_SEED + 1, **kw)
    durations = {'MCP': 6.0, 'CURL': 6.0, 'SPREAD': 4.0, 'THUMB': 5.0}
    trials = [simulate(task, duration=durations[task], seed=MOTION_SEED + 2 + i, **kw).markers
              for i, task in enumerate(PROTOCOL_TASKS)]
    cal = identify_subject(s1.markers, trials, subject.hand_length,
                           max_dynamic_frames=300).calibration
    save_calibration(cal, path)


@pytest.fixture(scope='module')
def motion_calibration():
    """Return the calibration identified from motion (tilted axes, fitted d(q)), subject."""
    from hand_kinematics.calibration import load_calibration
    return load_calibration(MOTION_CALIBRATION), motion_subject()


def test_tilted_axes_synthetic():
    """Tilted axes on a table calibration (every digit, both sides), the hybrid path."""
    rng = np.random.default_rng(SEED + 330)
    for side in ('right', 'left'):
        cal = calibrate(side, SEED + 331)
        for dc in cal.digits.values():
            dc.axis_tilts = rng.normal(0.0, 0.03, (len(dc.skeletal_theta_offset), 2))
        assert cal.tilted
        compare(cal, trial_markers(side, SEED + 332, frames=24), f'{side} tilted',
                refinements=2)


def test_motion_calibration_tilted(motion_calibration):
    """Tilted axes: kernel closed form + numpy model markers + kernel outputs == reference."""
    cal, subject = motion_calibration
    assert cal.tilted
    assert cal.method == 'motion'
    trial = simulate('D2', duration=2.0, rate=20.0, noise=0.0004, seed=SEED + 310,
                     subject=subject)
    compare(cal, damaged(trial.markers, np.random.default_rng(0)), 'tilted')
    compare(cal, damaged(trial.markers[:16], np.random.default_rng(2)), 'tilted, refined',
            single=2, refine_steps=3)


def test_motion_calibration_without_tilts(motion_calibration):
    cal, subject = motion_calibration
    flat = dataclasses.replace(cal, digits={
        d: dataclasses.replace(dc, axis_tilts=None) for d, dc in cal.digits.items()})
    assert not flat.tilted
    trial = simulate('D1', duration=2.0, rate=20.0, noise=0.0004, seed=SEED + 320,
                     subject=subject)
    compare(flat, damaged(trial.markers, np.random.default_rng(1)), 'motion, no tilts',
            refinements=2, cor_order='distal')


def test_millimetres_raise_in_both():
    cal = calibrate('right', SEED + 400)
    markers = simulate('D1', duration=0.5, rate=40.0, seed=SEED + 401).markers * 1000.0
    for kernel in ('numba', 'numpy'):
        pipe = HandPipeline(cal, kernel=kernel)
        with pytest.raises(ValueError, match='millimetres'):
            pipe.process(markers)
        with pytest.raises(ValueError, match='millimetres'):
            pipe.process(markers[0])
        with pytest.raises(ValueError, match='millimetres'):
            pipe.process(markers, out=HandResult.empty(len(markers)))


def test_process_into_out_reuses_and_checks_it():
    """``out``: the same results in the same memory, both kernels; a wrong out is refused."""
    cal = calibrate('left', SEED + 450)
    markers = trial_markers('left', SEED + 451, frames=32)
    for kernel in ('numba', 'numpy'):
        pipe = HandPipeline(cal, kernel=kernel)
        out = HandResult.empty(len(markers))
        q = out.q
        first = pipe.process(markers[::-1].copy(), out=out)
        assert first is out and out.q is q              # written in place
        assert_same(pipe.process(markers, out=out), pipe.process(markers), f'{kernel} reused')
        assert out.q is q and not out.fitted
        before = out.q.copy()
        bad = [('frames', HandResult.empty(len(markers) - 1), 'q: expected'),
               ('dtype', dataclasses.replace(out, errors=out.errors.astype(np.float32)),
                'errors: expected'),
               ('layout', dataclasses.replace(out, cors=np.asfortranarray(out.cors)),
                'cors: expected'),
               ('type', {'q': out.q}, 'out must be a HandResult')]
        readonly = dataclasses.replace(out, bh2w=out.bh2w.copy())
        readonly.bh2w.flags.writeable = False
        bad.append(('read-only', readonly, 'bh2w: expected'))
        for what, wrong, message in bad:
            with pytest.raises(ValueError, match=message):
                pipe.process(markers, out=wrong)
        np.testing.assert_array_equal(out.q, before, err_msg=f'{kernel}: a refused out')
        # Chunks into frames() views of one result: that result is the whole trial's.
        whole = HandResult.empty(len(markers))
        for start in range(0, len(markers), 10):
            view = whole.frames(start, start + 10)
            assert pipe.process(markers[start:start + 10], out=view) is view
        assert np.shares_memory(whole.frames(5, 7).cor2bh, whole.cor2bh)
        assert_same(whole, pipe.process(markers), f'{kernel} chunks into frames()')
    with pytest.raises(ValueError, match='positive integer'):
        HandResult.empty(0)


def test_kernel_option():
    cal = calibrate('right', SEED + 500)
    for bad in ('fast', 'NUMBA', None, 1):
        with pytest.raises(ValueError, match='kernel'):
            HandPipeline(cal, kernel=bad)
    # The refinement runs on the kernel's closed form ('auto' takes it too).
    assert HandPipeline(cal, refine_steps=1).kernel == 'numba'
    assert HandPipeline(cal, kernel='numba', refine_steps=2).kernel == 'numba'
    assert HandPipeline(cal).kernel == 'numba'
    HandPipeline(cal, kernel='numpy').warm_up()          # a no-op


def test_constants_are_fixed_types():
    """Every calibration gives constants of the same numba types: one compilation."""
    a = HandPipeline(calibrate('right', SEED + 600))._constants
    b = HandPipeline(calibrate('left', SEED + 601, thumb_dof=4, palm_arc='static',
                               dynamic='D1', degree=3), plausibility_limit=None)._constants
    assert isinstance(a, kernel_module.PackedConstants)
    for x, y in zip(a, b):
        assert x.dtype == y.dtype and x.ndim == y.ndim == 1 + (x is a.layout)
        assert x.flags.c_contiguous and y.flags.c_contiguous


def test_packed_constants_unpack_to_the_same_arrays():
    """``pack`` then the kernel's ``_unpack`` gives back every field: shape, dtype, values."""
    for cal, limit in ((calibrate('right', SEED + 600), PLAUSIBILITY_LIMIT),
                       (calibrate('left', SEED + 601, thumb_dof=4, palm_arc='static',
                                  dynamic='D1', degree=3), None)):
        pipe = HandPipeline(cal, plausibility_limit=limit)
        constants = kernel_module.kernel_constants(
            pipe._hand, cal, pipe.refinements, pipe.cor_order, limit,
            MAX_PLAUSIBLE_CLUSTER_EDGE)
        unpacked = kernel_module._unpack(*kernel_module.pack(constants))
        assert type(unpacked).__name__ == 'KernelConstants'
        for name in kernel_module.KernelConstants._fields:
            x, y = getattr(constants, name), getattr(unpacked, name)
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=name)
    with pytest.raises(ValueError, match='field bones'):
        kernel_module.pack(constants._replace(bones=constants.bones.astype(np.float32)))


_CHILD = """
import json, logging, sys
import numpy as np
logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
from hand_kinematics.calibration import calibration_from_dict
from hand_kinematics.pipeline import HandPipeline
cal = calibration_from_dict(json.loads(sys.argv[1]))
markers = np.load(sys.argv[2])
pipes = [HandPipeline(cal), HandPipeline(cal, refinements=2)]
assert all(p.kernel == 'numpy' for p in pipes), [p.kernel for p in pipes]
r = pipes[0].process(markers)
np.savez(sys.argv[3], **{k: v for k, v in vars(r).items() if k != 'fitted'})
"""


def test_environment_forces_numpy(tmp_path):
    """``HAND_KINEMATICS_KERNEL=numpy``: the reference runs, said once in the log."""
    from hand_kinematics.calibration import calibration_to_dict
    cal = calibrate('left', SEED + 700)
    markers = trial_markers('left', SEED + 701, frames=20)
    np.save(tmp_path / 'm.npy', markers)
    env = dict(os.environ, HAND_KINEMATICS_KERNEL='numpy')
    root = Path(__file__).resolve().parents[1]
    env['PYTHONPATH'] = os.pathsep.join([str(root), env.get('PYTHONPATH', '')])
    done = subprocess.run(
        [sys.executable, '-c', _CHILD, json.dumps(calibration_to_dict(cal)),
         str(tmp_path / 'm.npy'), str(tmp_path / 'r.npz')],
        env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines()
                if 'compiled kernel unavailable' in line]
    assert len(warnings) == 1, done.stderr
    assert 'HAND_KINEMATICS_KERNEL=numpy' in warnings[0]
    with np.load(tmp_path / 'r.npz') as data:
        child = HandResult(fitted=False, **{k: data[k] for k in data.files})
    assert_same(child, HandPipeline(cal, kernel='numpy').process(markers), 'environment')
    assert_same(child, HandPipeline(cal, kernel='numba').process(markers), 'kernel')


if __name__ == '__main__':
    make_motion_calibration()
