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
Refactoring consistency of the kinematics core against frozen outputs.

``test/data/fast_path_reference.npz`` holds seeded simulator inputs and the outputs of
``identify``, ``HandPipeline.process`` (in the paper's distal CoR order, the only one the
reference knew) and ``model_forward`` as computed by the original
(pre-optimisation, per-digit 4x4) implementation, commit 52442d9. These tests check that the
fast implementation reproduces them to 1e-9 (NaN at the same places). They say nothing about
accuracy against the truth, which other tests check.

The file was made by running this module as a script (``python3 test/test_fast_path.py``)
against that commit; re-running it against the current code would only freeze the current
code, so do not regenerate it unless an intended change of the numbers is reviewed.

The keys under ``default/`` freeze the package's DEFAULT mode (CoRs proximal to distal, {BH}
by the rigid palm fit), as computed by commit 19b7441 before the core was optimised for it:
default and ``thumb_dof=4, palm_arc='static'`` calibrations from ``identify`` (one refined
with a dynamic trial), seeded trials of both sides, with missing digit markers, missing MCP2
/ MCP3 markers (which the palm fit drops) and degenerate BH clusters. They were added with
``python3 test/test_fast_path.py default`` (which leaves the other keys as they are).
"""

import json
from pathlib import Path

from hand_kinematics.calibration import calibration_from_dict, calibration_to_dict
from hand_kinematics.identification import identify
from hand_kinematics.model.names import DIGITS, landmark_index
from hand_kinematics.pipeline import HandPipeline, model_forward
import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / 'data' / 'fast_path_reference.npz'
TOL = 1e-9
RESULT_FIELDS = ('q', 'Q', 'cors', 'cor2bh', 'markers_hat', 'errors', 'bh2w', 'bh_valid',
                 'digit_valid', 'gap', 'skeletal_d')
MODEL_FIELDS = ('cors', 'tips', 'cor2bh', 'markers')
FRAMES_PER_TRIAL = 5
#: Made-up d_k(q_k) coefficients (m/rad^k, highest power first) for the one-DoF bones.
D_POLY_EXAMPLE = {
    'index': [[0.0], [0.002, -0.001, 0.0005], [-0.001, 0.0003]],
    'ring': [[0.0], [0.0], [0.0015, 0.0002, -0.0004], [0.0007]],
}

#: Calibration variants: (key, side, identify keyword arguments, dynamic trial or None).
CALIBRATIONS = (
    ('right', 'right', {}, None),
    ('left', 'left', {}, None),
    ('right_t4_static', 'right', {'thumb_dof': 4, 'palm_arc': 'static'}, None),
    ('left_t4_static', 'left', {'thumb_dof': 4, 'palm_arc': 'static'}, None),
    ('left_t5', 'left', {'thumb_dof': 5}, None),
    ('right_dynamic', 'right', {'degree': 2}, 'D1'),
)


def _assert_close(actual, expected, what):
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f'{what}: shape {actual.shape} != {expected.shape}'
    if expected.dtype == bool:
        assert (actual == expected).all(), f'{what}: boolean mask differs'
        return
    nan = np.isnan(expected)
    assert (np.isnan(actual) == nan).all(), f'{what}: NaN positions differ'
    if (~nan).any():
        worst = np.abs(actual[~nan] - expected[~nan]).max()
        assert worst <= TOL, f'{what}: differs by {worst:.3e}'


@pytest.fixture(scope='module')
def reference():
    with np.load(DATA, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _calibration(reference, key):
    data = json.loads(str(reference[f'cal_{key}_dict']))
    # Frozen before the palm fit and the CoR order existed: the paper's choices, which are
    # what the reference computed (the palm template is then unused).
    data['model'].update(cor_order='distal', bh_fit='cluster')
    data.setdefault('palm_template', [[0.0, 0.0, 0.0]] * 5)
    return calibration_from_dict(data)


def _case_names(reference):
    return sorted({k.split('/')[0] for k in reference if k.startswith('case_')})


def _digits_arrays(cal):
    """Every number of a calibration's digit models, flattened, in a fixed order."""
    parts = [np.asarray(cal.bt2bh).ravel()]
    for digit in DIGITS:
        dc = cal.digits[digit]
        for name in ('surface_base', 'skeletal_base', 'surface_theta_offset',
                     'skeletal_theta_offset', 'surface_offsets', 'marker_offsets',
                     'bone_lengths'):
            parts.append(np.asarray(getattr(dc, name), dtype=float).ravel())
        parts.append(np.concatenate([np.asarray(p, dtype=float) for p in dc.d_poly]))
    return np.concatenate(parts)


def test_identify_unchanged(reference):
    for key, side, kwargs, _ in CALIBRATIONS:
        kwargs = dict(kwargs)
        dyn = reference.get(f'cal_{key}_dynamic')
        if dyn is not None:
            kwargs['dynamic'] = [dyn]
        cal = identify(reference[f'cal_{key}_reference'], float(reference['hand_length']),
                       side=side, offsets=json.loads(str(reference['offsets'])),
                       cor_order='distal', bh_fit='cluster', **kwargs)
        frozen = _calibration(reference, key)
        _assert_close(_digits_arrays(cal), _digits_arrays(frozen), f'identify {key}')
        # identify now reports the q-Q regression only for joints that move (a rule added
        # after the reference was frozen): compare the joints it reports.
        assert set(cal.regression) <= set(frozen.regression)
        for joint, fit in cal.regression.items():
            for name, value in fit.items():
                _assert_close(value, frozen.regression[joint][name],
                              f'identify {key} regression {joint}.{name}')


def test_process_batch_unchanged(reference):
    names = _case_names(reference)
    assert len(names) >= 40
    for name in names:
        cal = _calibration(reference, str(reference[f'{name}/calibration']))
        # The frozen outputs predate the plausibility gate, which some of their cases trip.
        pipe = HandPipeline(cal, cor_order='distal', plausibility_limit=None)
        result = pipe.process(reference[f'{name}/markers'])
        for field in RESULT_FIELDS:
            _assert_close(getattr(result, field), reference[f'{name}/{field}'],
                          f'{name} {field}')


def test_process_chunked_unchanged(reference):
    """A long batch runs in chunks; chunking must not change any number."""
    for name in _case_names(reference)[1::4]:
        cal = _calibration(reference, str(reference[f'{name}/calibration']))
        pipe = HandPipeline(cal, cor_order='distal', plausibility_limit=None)
        pipe.CHUNK = 3
        result = pipe.process(reference[f'{name}/markers'])
        for field in RESULT_FIELDS:
            _assert_close(getattr(result, field), reference[f'{name}/{field}'],
                          f'{name} chunked {field}')


def test_process_single_frames_unchanged(reference):
    for name in _case_names(reference)[::3]:
        cal = _calibration(reference, str(reference[f'{name}/calibration']))
        pipe = HandPipeline(cal, cor_order='distal', plausibility_limit=None)
        markers = reference[f'{name}/markers']
        for i in range(len(markers)):
            result = pipe.process(markers[i])
            for field in RESULT_FIELDS:
                _assert_close(getattr(result, field), reference[f'{name}/{field}'][i:i + 1],
                              f'{name} frame {i} {field}')


def test_model_forward_unchanged(reference):
    keys = [k[len('model_'):-len('/q')] for k in reference if k.startswith('model_')
            and k.endswith('/q')]
    assert len(keys) == len(CALIBRATIONS) + 1
    for key in keys:
        cal = _calibration(reference, key)
        out = model_forward(cal, reference[f'model_{key}/q'])
        for field, value in zip(MODEL_FIELDS, out):
            _assert_close(value, reference[f'model_{key}/{field}'], f'model_forward {key}')


# ------------------------------------------------------------------------- generation

def _subsample(markers, n=FRAMES_PER_TRIAL):
    return markers[np.linspace(0, len(markers) - 1, n).round().astype(int)]


def _damaged(markers):
    """Copy of ``markers`` with missing digit markers and degenerate BH clusters."""
    m = markers.copy()
    m[1:4, landmark_index('PIP3')] = np.nan            # middle invalid in frames 1-3
    m[2, landmark_index('Tip1')] = np.nan              # and the thumb in frame 2
    m[5, [landmark_index(n) for n in ('MCP4', 'PIP4', 'DIP4', 'Tip4')]] = np.nan
    m[6:, landmark_index('DIP5')] = np.nan             # little invalid from frame 6 on
    bh0, bhx, bhy = (landmark_index(n) for n in ('BH0', 'BHx', 'BHy'))
    m[7, bhy] = 0.5 * (m[7, bh0] + m[7, bhx])          # collinear BH cluster
    m[8, bhx] = m[8, bh0] + 1e-4                       # BH edge too short
    m[9, bh0] = np.nan                                 # BH origin missing
    return m


def generate_reference(path=DATA):
    """Write the reference file with the CURRENT code (see the module docstring)."""
    from hand_kinematics.simulator import simulate
    out = {}
    ref_right = simulate('S1', side='right', duration=0.2, rate=50.0, seed=1)
    out['hand_length'] = np.array(ref_right.hand_length)
    out['offsets'] = np.array(json.dumps(ref_right.offsets))
    cals = {}
    for key, side, kwargs, dyn_task in CALIBRATIONS:
        ref = simulate('S1', side=side, duration=0.2, rate=50.0, seed=1)
        kwargs = dict(kwargs)
        out[f'cal_{key}_reference'] = ref.markers
        if dyn_task is not None:
            dyn = simulate(dyn_task, side=side, duration=6.0, rate=6.0, seed=3).markers
            out[f'cal_{key}_dynamic'] = dyn
            kwargs['dynamic'] = [dyn]
        cal = identify(ref.markers, ref.hand_length, side=side, offsets=ref.offsets,
                       cor_order='distal', bh_fit='cluster', **kwargs)
        data = calibration_to_dict(cal)
        data['info'] = {}
        out[f'cal_{key}_dict'] = np.array(json.dumps(data))
        cals[key] = calibration_from_dict(json.loads(json.dumps(data)))
    # A calibration with clearly non-zero d_k(q_k) polynomials (the simulated hand has d = 0).
    data = json.loads(str(out['cal_right_dict']))
    for digit, polys in D_POLY_EXAMPLE.items():
        data['digits'][digit]['d_poly'] = polys
    out['cal_right_dpoly_dict'] = np.array(json.dumps(data))
    cals['right_dpoly'] = calibration_from_dict(data)
    cases = []
    for side in ('right', 'left'):
        for task in ('S1', 'S2', 'D1', 'D3'):
            for noise in (0.0, 0.0005):
                m = simulate(task, side=side, rate=20.0, noise=noise, seed=7).markers
                cases.append((f'{side}_{task}_{noise * 1e3:g}mm', side, _subsample(m)))
        m = simulate('D3', side=side, rate=20.0, noise=0.0005, seed=8).markers
        cases.append((f'{side}_damaged', side, _damaged(_subsample(m, 10))))
    for key in [c[0] for c in CALIBRATIONS] + ['right_dpoly']:
        for task in ('S2', 'D1', 'D3'):
            m = simulate(task, side=side, rate=20.0, noise=0.0005, seed=9).markers
            cases.append((f'{key}_{task}', key, _subsample(m, 4)))
        cases.append((f'{key}_damaged', key, _damaged(_subsample(m, 10))))
    for i, (label, key, markers) in enumerate(cases):
        name = f'case_{i:03d}_{label}'
        out[f'{name}/calibration'] = np.array(key)
        out[f'{name}/markers'] = markers
        result = HandPipeline(cals[key], cor_order='distal').process(markers)
        for field in RESULT_FIELDS:
            out[f'{name}/{field}'] = getattr(result, field)
        if label.endswith('_D3') and key in cals:
            q = np.nan_to_num(result.q)
            out[f'model_{key}/q'] = q
            for field, value in zip(MODEL_FIELDS, model_forward(cals[key], q)):
                out[f'model_{key}/{field}'] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **out)
    return path


# ------------------------------------------------------------- default mode (palm, proximal)

#: Default-mode calibrations: (key, side, identify keyword arguments, dynamic trial or None).
DEFAULT_CALIBRATIONS = (
    ('right', 'right', {}, None),
    ('left', 'left', {}, None),
    ('right_t4_static', 'right', {'thumb_dof': 4, 'palm_arc': 'static'}, None),
    ('left_t4_static', 'left', {'thumb_dof': 4, 'palm_arc': 'static'}, None),
    ('right_dynamic', 'right', {'degree': 2}, 'D1'),
)


def _default_calibration(reference, key):
    return calibration_from_dict(json.loads(str(reference[f'default/cal_{key}_dict'])))


def _default_case_names(reference):
    return sorted({k.split('/')[1] for k in reference if k.startswith('default/case_')})


def _default_cases(reference, stride=1):
    for name in _default_case_names(reference)[::stride]:
        key = str(reference[f'default/{name}/calibration'])
        yield name, _default_calibration(reference, key), reference[f'default/{name}/markers']


def _check_result(result, reference, name, rows=slice(None), what=''):
    for field in RESULT_FIELDS:
        _assert_close(getattr(result, field), reference[f'default/{name}/{field}'][rows],
                      f'default {name}{what} {field}')


def test_default_calibrations_are_default(reference):
    for key, *_ in DEFAULT_CALIBRATIONS:
        cal = _default_calibration(reference, key)
        assert (cal.cor_order, cal.bh_fit) == ('proximal', 'palm')


def test_default_identify_unchanged(reference):
    """
    Check identify = the frozen default calibration + ``reanchor`` (the intended change).

    ``identification.reanchor`` (added after the freeze) makes the reference posture zero for
    the pass ``HandPipeline`` runs and the model exact there; it changes the theta offsets
    and h vectors only. Re-anchoring the frozen static calibrations must give today's
    ``identify``. The dynamic calibration's d(q) fits and regression are fitted to the
    re-anchored q, so for it only the parts ``reanchor`` leaves alone are compared.
    """
    import copy
    from hand_kinematics.identification import _mean_reference, reanchor
    for key, side, kwargs, _ in DEFAULT_CALIBRATIONS:
        kwargs = dict(kwargs)
        ref = reference[f'default/cal_{key}_reference']
        dyn = reference.get(f'default/cal_{key}_dynamic')
        if dyn is not None:
            kwargs['dynamic'] = [dyn]
        cal = identify(ref, float(reference['hand_length']), side=side,
                       offsets=json.loads(str(reference['offsets'])), **kwargs)
        frozen = _default_calibration(reference, key)
        _assert_close(cal.palm_template, frozen.palm_template, f'default identify {key} palm')
        if dyn is not None:
            for digit in DIGITS:
                for name in ('surface_base', 'skeletal_base', 'surface_offsets',
                             'bone_lengths'):
                    _assert_close(getattr(cal.digits[digit], name),
                                  getattr(frozen.digits[digit], name),
                                  f'default identify {key} {digit}.{name}')
            assert set(cal.regression) == set(frozen.regression)
            continue
        expected = reanchor(copy.deepcopy(frozen), ref, _mean_reference(ref, side)[0])
        _assert_close(_digits_arrays(cal), _digits_arrays(expected), f'default identify {key}')
        assert set(cal.regression) == set(frozen.regression)


def test_default_process_batch_unchanged(reference):
    names = _default_case_names(reference)
    assert len(names) >= 38
    for name, cal, markers in _default_cases(reference):
        _check_result(HandPipeline(cal).process(markers), reference, name)


def test_default_process_chunked_unchanged(reference):
    """A long batch runs in chunks; chunking must not change any number."""
    for name, cal, markers in _default_cases(reference, 3):
        pipe = HandPipeline(cal)
        pipe.CHUNK = 3
        _check_result(pipe.process(markers), reference, name, what=' chunked')


def test_default_process_single_frames_unchanged(reference):
    for name, cal, markers in _default_cases(reference, 2):
        pipe = HandPipeline(cal)
        for i in range(len(markers)):
            _check_result(pipe.process(markers[i]), reference, name, slice(i, i + 1),
                          f' frame {i}')


def test_default_model_forward_unchanged(reference):
    keys = [k[len('default/model_'):-len('/q')] for k in reference
            if k.startswith('default/model_') and k.endswith('/q')]
    assert len(keys) == len(DEFAULT_CALIBRATIONS)
    for key in keys:
        out = model_forward(_default_calibration(reference, key),
                            reference[f'default/model_{key}/q'])
        for field, value in zip(MODEL_FIELDS, out):
            _assert_close(value, reference[f'default/model_{key}/{field}'],
                          f'default model_forward {key} {field}')


def _palm_damaged(markers):
    """``_damaged`` plus frames without the MCP2 or MCP3 marker (the palm fit drops them)."""
    m = _damaged(markers)
    m[[0, 4], landmark_index('MCP2')] = np.nan         # index invalid there, {BH} still fit
    m[3, landmark_index('MCP3')] = np.nan
    m[6, [landmark_index('MCP2'), landmark_index('MCP3')]] = np.nan   # cluster alone
    return m


def generate_default_reference(path=DATA):
    """Add the ``default/`` keys to the reference file with the CURRENT code (docstring)."""
    from hand_kinematics.simulator import simulate
    with np.load(path, allow_pickle=False) as data:
        out = {k: data[k] for k in data.files if not k.startswith('default/')}
    hand_length = float(out['hand_length'])
    offsets = json.loads(str(out['offsets']))
    cals = {}
    for key, side, kwargs, dyn_task in DEFAULT_CALIBRATIONS:
        ref = simulate('S1', side=side, duration=0.2, rate=50.0, noise=0.0002, seed=2)
        kwargs = dict(kwargs)
        out[f'default/cal_{key}_reference'] = ref.markers
        if dyn_task is not None:
            dyn = simulate(dyn_task, side=side, duration=6.0, rate=6.0, seed=4).markers
            out[f'default/cal_{key}_dynamic'] = dyn
            kwargs['dynamic'] = [dyn]
        cal = identify(ref.markers, hand_length, side=side, offsets=offsets, **kwargs)
        data = calibration_to_dict(cal)
        data['info'] = {}
        out[f'default/cal_{key}_dict'] = np.array(json.dumps(data))
        cals[key] = calibration_from_dict(json.loads(json.dumps(data)))
    cases = []
    for side in ('right', 'left'):
        for task in ('S1', 'S2', 'D1', 'D3'):
            for noise in (0.0, 0.0005):
                m = simulate(task, side=side, rate=20.0, noise=noise, seed=11).markers
                cases.append((f'{side}_{task}_{noise * 1e3:g}mm', side, _subsample(m)))
        m = simulate('D3', side=side, rate=20.0, noise=0.0005, seed=12).markers
        cases.append((f'{side}_damaged', side, _palm_damaged(_subsample(m, 10))))
    for key, side, _, _ in DEFAULT_CALIBRATIONS:
        for task in ('S2', 'D1', 'D3'):
            m = simulate(task, side=side, rate=20.0, noise=0.0005, seed=13).markers
            cases.append((f'{key}_{task}', key, _subsample(m, 4)))
        cases.append((f'{key}_damaged', key, _palm_damaged(_subsample(m, 10))))
    for i, (label, key, markers) in enumerate(cases):
        name = f'default/case_{i:03d}_{label}'
        out[f'{name}/calibration'] = np.array(key)
        out[f'{name}/markers'] = markers
        result = HandPipeline(cals[key]).process(markers)
        for field in RESULT_FIELDS:
            out[f'{name}/{field}'] = getattr(result, field)
        if label.endswith('_D3') and key in cals:
            q = np.nan_to_num(result.q)
            out[f'default/model_{key}/q'] = q
            for field, value in zip(MODEL_FIELDS, model_forward(cals[key], q)):
                out[f'default/model_{key}/{field}'] = value
    np.savez_compressed(path, **out)
    return path


if __name__ == '__main__':
    import sys
    print(generate_default_reference() if sys.argv[1:] == ['default'] else generate_reference())
