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
The calibration record of one subject, and its versioned YAML file (atomic writes).

Everything identification produces, plus the inputs it was produced from (side, hand length,
marker offsets ||h||, model variant), so that a file alone reproduces the model. Geometry is
stored in the *right-hand-normalised* {BH} coordinates (a left hand's {BH} coordinates with z
flipped, see ``kinematics/frames.py``), except ``bt2bh``, which is the real {BT} pose in the
real {BH} (what TF publishes). Units: metres, radians.
"""

from dataclasses import dataclass, field
import datetime

from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS
from hand_kinematics.model.offsets import validate_offsets
import numpy as np
import yaml

#: Version written. 2 added ``identification`` (the method and the identified parameters with
#: their uncertainties); version 1 files still load (``identification`` empty: table-based).
SCHEMA_VERSION = 2
#: Versions read.
READABLE_VERSIONS = (1, 2)
#: Largest joint axis tilt a calibration may hold (rad): beyond it the axis is not the
#: table's joint any more.
MAX_AXIS_TILT = 0.5
#: How a calibration's bones and skin offsets were found: the anthropometric table and the
#: given offsets (the paper), or a bundle adjustment over the recorded motion
#: (``hand_kinematics.subject``).
IDENTIFICATION_METHODS = ('table', 'motion')
SIDES = ('right', 'left')
THUMB_DOFS = (4, 5, 6)
PALM_ARC_MODELS = ('2dof', 'static')
#: Order of the CoR passes after the paper's first pass (see ``pipeline.HandPipeline``).
COR_ORDERS = ('proximal', 'distal')
#: How {BH} is found each frame: the three-marker cluster construction, or a rigid fit of the
#: palm markers to their S1 template (``kinematics.frames.bh_from_palm``).
BH_FITS = ('palm', 'cluster')


class CalibrationError(ValueError):
    """A calibration file or record is invalid; the message names the offending field."""


@dataclass
class DigitCalibration:
    """
    Identified model of one digit (all in right-hand-normalised {BH}, m and rad).

    Attributes
    ----------
    surface_base : ndarray, shape (4, 4)
        Surface chain base frame {0} in {BH}. Its rotation is constant; its origin is used as
        is for ring/little (the CMC point) and replaced each frame by the base marker for the
        others (MCP marker; BT0 for the thumb).
    skeletal_base : ndarray, shape (4, 4)
        Skeletal chain base frame in {BH}: origin at the first joint (S1 mean), constant in
        the forward (validation) path.
    surface_theta_offset, skeletal_theta_offset : ndarray, shape (ndof,)
        D-H angle offsets (rad) that make Q = 0 and q = 0 in the reference posture S1.
    surface_offsets : ndarray, shape (n,)
        Out-of-plane offsets D (m) measured in S1 (zero for two-DoF groups).
    d_poly : list of list of float, length n
        Per bone, coefficients (highest power first, m/rad^k) of the skeletal offset
        ``d_k(q_k)`` of its one-DoF row; ``[0.0]`` for two-DoF groups.
    marker_offsets : ndarray, shape (n, 3)
        Constant marker offset vectors h (m) in the frame of the segment the marker rides
        (NaN rows where a point carries no marker).
    bone_lengths : ndarray, shape (n,)
        Bone lengths l (m).
    axis_tilts : ndarray, shape (ndof, 2), optional
        Tilt of each D-H row's joint axis (rad) about the x and y axes of the row's frame in
        the reference posture (``kinematics.digit_model.digit_forward``); None (or zeros)
        for the ideal axes of Table A2. Identified from motion (schema 2).
    axis_tilt_reference : ndarray, shape (ndof,), optional
        Raw D-H angle of each row (rad) at which its tilt is defined: the row turns as
        ``Rz(o) A Rz(theta - o) A^T`` about its tilted axis from there. Default (None) the
        skeletal theta offsets.

    """

    surface_base: np.ndarray
    skeletal_base: np.ndarray
    surface_theta_offset: np.ndarray
    skeletal_theta_offset: np.ndarray
    surface_offsets: np.ndarray
    d_poly: list
    marker_offsets: np.ndarray
    bone_lengths: np.ndarray
    axis_tilts: np.ndarray = None
    axis_tilt_reference: np.ndarray = None

    def tilt_reference(self):
        """Return the raw angles (ndof,) where the axis tilts are defined (rad)."""
        if self.axis_tilt_reference is None:
            return np.asarray(self.skeletal_theta_offset, dtype=float)
        return np.asarray(self.axis_tilt_reference, dtype=float)

    @property
    def tilted(self):
        """Whether any joint axis is tilted from Table A2's direction."""
        return self.axis_tilts is not None and bool(np.any(self.axis_tilts))


@dataclass
class Calibration:
    """
    Everything identified for one subject, and the inputs.

    Attributes
    ----------
    side : str
        ``'right'`` or ``'left'``.
    hand_length : float
        Hand length HL (m).
    offsets : dict
        ``{cor_name: ||h|| (m)}``.
    thumb_dof : int
        Thumb model: 6 (paper, with the passive IP pronation), 5 or 4.
    palm_arc : str
        ``'2dof'`` (paper) or ``'static'`` (ring/little CMC locked at S1).
    cor_order : str
        ``'proximal'`` (default, better conditioned) or ``'distal'`` (the paper's order) for
        the CoR passes after the first; identification and processing use the same.
    bh_fit : str
        ``'palm'`` (default) or ``'cluster'``: how {BH} is found in each frame.
    palm_template : ndarray, shape (5, 3)
        ``PALM_LANDMARKS`` in the real {BH} in S1 (m), for ``bh_fit='palm'``.
    bt2bh : ndarray, shape (4, 4)
        {BT} in the real {BH}: rotation BH_R_BT (Algorithm 1) and the S1 origin of BT0.
    digits : dict
        ``{digit: DigitCalibration}``.
    regression : dict
        ``{joint: {'slope', 'intercept', 'r2', 'n'}}`` of q against Q from dynamic trials.
    info : dict
        Free-form provenance (creation time, frame counts, tool version, ...).
    identification : dict
        How the subject was identified: ``method`` (``IDENTIFICATION_METHODS``), and for
        ``'motion'`` the measured ``marker_noise`` (m), ``residual_rms`` (m), ``frames`` and
        ``parameters``: ``{name: {'value', 'sd', 'prior_sd', 'unit'}}`` (SI units), and
        ``undetermined``: the parameter names the motion did not determine. Empty for files
        of schema 1 (table-based).

    """

    side: str
    hand_length: float
    offsets: dict
    thumb_dof: int
    palm_arc: str
    bt2bh: np.ndarray
    digits: dict
    regression: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    cor_order: str = 'proximal'
    bh_fit: str = 'palm'
    palm_template: np.ndarray = None
    identification: dict = field(default_factory=dict)

    @property
    def tilted(self):
        """Whether any digit has tilted joint axes (identified from motion)."""
        return any(dc.tilted for dc in self.digits.values())

    @property
    def method(self):
        """Return how bones and offsets were found: ``'table'`` or ``'motion'``."""
        return self.identification.get('method', 'table')

    def locked_rows(self, digit):
        """Return the row indices of ``digit`` held at q = 0 by the model variant."""
        names = LAYOUTS[digit].names
        locked = []
        if digit == 'thumb':
            if self.thumb_dof <= 5:
                locked.append('thumb_ip_pron')
            if self.thumb_dof <= 4:
                locked.append('thumb_mcp_abd')
        if digit in ('ring', 'little') and self.palm_arc == 'static':
            locked += [f'{digit}_cmc_abd', f'{digit}_cmc_flex']
        return tuple(names.index(n) for n in locked)

    def cmc_positions(self):
        """Return the identified ring and little CMC joints in the real {BH} (m), shape (3,)."""
        refl = 1.0 if self.side == 'right' else -1.0
        out = {}
        for digit in ('ring', 'little'):
            p = np.array(self.digits[digit].skeletal_base[:3, 3], dtype=float)
            p[2] *= refl
            out[digit] = p
        return out


# --------------------------------------------------------------------------------- checks

def validate_choice(value, choices, name):
    """Return ``value`` if it is one of ``choices``, else raise ``ValueError`` naming it."""
    if value not in choices:
        raise ValueError(f'{name} must be one of {choices}, got {value!r}')
    return value


def _array(raw, shape, name):
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f'{name}: not a numeric array') from None
    if arr.shape != shape:
        raise CalibrationError(f'{name}: expected shape {shape}, got {arr.shape}')
    return arr


def _finite(arr, name, allow_nan_rows=False):
    bad = ~np.isfinite(arr)
    if allow_nan_rows:
        bad = bad & ~np.isnan(arr).all(axis=-1, keepdims=True)
    if bad.any():
        raise CalibrationError(f'{name}: contains non-finite values')
    return arr


def _transform(raw, name):
    T = _finite(_array(raw, (4, 4), name), name)
    R = T[:3, :3]
    if (np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or abs(np.linalg.det(R) - 1) > 1e-6
            or np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-12):
        raise CalibrationError(f'{name}: not a rigid transform (rotation not orthonormal)')
    return T


def _require(mapping, key, where):
    if not isinstance(mapping, dict):
        raise CalibrationError(f'{where}: expected a mapping')
    if key not in mapping:
        raise CalibrationError(f'{where}.{key}: missing')
    return mapping[key]


# ------------------------------------------------------------------------------- to/from

def calibration_to_dict(cal):
    """Return the YAML-ready dict of a ``Calibration`` (plain lists and numbers)."""
    digits = {}
    for digit in DIGITS:
        dc = cal.digits[digit]
        digits[digit] = {
            'surface_base': np.asarray(dc.surface_base).tolist(),
            'skeletal_base': np.asarray(dc.skeletal_base).tolist(),
            'surface_theta_offset': np.asarray(dc.surface_theta_offset).tolist(),
            'skeletal_theta_offset': np.asarray(dc.skeletal_theta_offset).tolist(),
            'surface_offsets': np.asarray(dc.surface_offsets).tolist(),
            'd_poly': [[float(c) for c in p] for p in dc.d_poly],
            'marker_offsets': [None if np.isnan(r).all() else [float(v) for v in r]
                               for r in np.asarray(dc.marker_offsets)],
            'bone_lengths': np.asarray(dc.bone_lengths).tolist(),
        }
        if dc.tilted:
            digits[digit]['axis_tilts'] = np.asarray(dc.axis_tilts, dtype=float).tolist()
            digits[digit]['axis_tilt_reference'] = dc.tilt_reference().tolist()
    return {
        'schema_version': SCHEMA_VERSION,
        'side': cal.side,
        'hand_length': float(cal.hand_length),
        'offsets': {k: float(v) for k, v in cal.offsets.items()},
        'model': {'thumb_dof': int(cal.thumb_dof), 'palm_arc': cal.palm_arc,
                  'cor_order': cal.cor_order, 'bh_fit': cal.bh_fit},
        'palm_template': np.asarray(cal.palm_template).tolist(),
        'bt2bh': np.asarray(cal.bt2bh).tolist(),
        'digits': digits,
        'regression': {j: {k: float(v) for k, v in r.items()} for j, r in cal.regression.items()},
        'identification': _plain(cal.identification),
        'info': dict(cal.info),
    }


def _plain(value):
    """Return ``value`` with numpy scalars and arrays turned into YAML-safe Python values."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _identification_from(raw, where):
    """Check the ``identification`` mapping of a schema-2 file."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise CalibrationError(f'{where}: expected a mapping')
    method = raw.get('method', 'table')
    if method not in IDENTIFICATION_METHODS:
        raise CalibrationError(f'{where}.method: must be one of {IDENTIFICATION_METHODS}, '
                               f'got {method!r}')
    params = raw.get('parameters', {}) or {}
    if not isinstance(params, dict):
        raise CalibrationError(f'{where}.parameters: expected a mapping')
    for name, entry in params.items():
        if not isinstance(entry, dict):
            raise CalibrationError(f'{where}.parameters.{name}: expected a mapping')
        for key in ('value', 'sd', 'prior_sd'):
            try:
                v = float(entry.get(key))
            except (TypeError, ValueError):
                raise CalibrationError(f'{where}.parameters.{name}.{key}: not a number') from None
            if not np.isfinite(v) or (key != 'value' and v < 0):
                raise CalibrationError(f'{where}.parameters.{name}.{key}: invalid ({v!r})')
    undetermined = raw.get('undetermined', []) or []
    if not isinstance(undetermined, list) or not all(isinstance(n, str) for n in undetermined):
        raise CalibrationError(f'{where}.undetermined: expected a list of parameter names')
    return dict(raw)


def calibration_from_dict(data, source='calibration'):
    """
    Build and check a ``Calibration`` from its dict form.

    Raises
    ------
    CalibrationError
        Naming the first missing or invalid field (e.g. ``digits.index.skeletal_base``).

    """
    if not isinstance(data, dict):
        raise CalibrationError(f'{source}: expected a YAML mapping at the top level')
    version = _require(data, 'schema_version', source)
    if version not in READABLE_VERSIONS:
        raise CalibrationError(f'{source}.schema_version: {version!r} is not supported '
                               f'(this version reads {READABLE_VERSIONS})')
    side = _require(data, 'side', source)
    if side not in SIDES:
        raise CalibrationError(f'{source}.side: must be one of {SIDES}, got {side!r}')
    try:
        hand_length = float(_require(data, 'hand_length', source))
    except (TypeError, ValueError):
        raise CalibrationError(f'{source}.hand_length: not a number') from None
    if not 0.05 <= hand_length <= 0.40:
        raise CalibrationError(f'{source}.hand_length: {hand_length} m outside [0.05, 0.40]')
    try:
        offsets = validate_offsets(_require(data, 'offsets', source), f'{source}.offsets')
    except ValueError as exc:
        raise CalibrationError(str(exc)) from None
    model = _require(data, 'model', source)
    thumb_dof = _require(model, 'thumb_dof', f'{source}.model')
    if thumb_dof not in THUMB_DOFS:
        raise CalibrationError(f'{source}.model.thumb_dof: must be one of {THUMB_DOFS}')
    palm_arc = _require(model, 'palm_arc', f'{source}.model')
    if palm_arc not in PALM_ARC_MODELS:
        raise CalibrationError(f'{source}.model.palm_arc: must be one of {PALM_ARC_MODELS}')
    cor_order = model.get('cor_order', 'proximal')
    if cor_order not in COR_ORDERS:
        raise CalibrationError(f'{source}.model.cor_order: must be one of {COR_ORDERS}')
    bh_fit = model.get('bh_fit', 'palm')
    if bh_fit not in BH_FITS:
        raise CalibrationError(f'{source}.model.bh_fit: must be one of {BH_FITS}')
    palm_template = _finite(_array(_require(data, 'palm_template', source), (5, 3),
                                   f'{source}.palm_template'), f'{source}.palm_template')
    bt2bh = _transform(_require(data, 'bt2bh', source), f'{source}.bt2bh')
    raw_digits = _require(data, 'digits', source)
    digits = {}
    for digit in DIGITS:
        where = f'{source}.digits.{digit}'
        raw = _require(raw_digits, digit, f'{source}.digits')
        n = len(DIGIT_CHAINS[digit].bones)
        ndof = len(LAYOUTS[digit].names)
        d_poly = _require(raw, 'd_poly', where)
        if not isinstance(d_poly, list) or len(d_poly) != n:
            raise CalibrationError(f'{where}.d_poly: expected a list of {n} coefficient lists')
        polys = []
        for i, p in enumerate(d_poly):
            arr = np.asarray(p, dtype=float) if isinstance(p, list) and p else None
            if arr is None or arr.ndim != 1 or not np.isfinite(arr).all():
                raise CalibrationError(f'{where}.d_poly[{i}]: expected finite coefficients')
            polys.append(arr.tolist())
        rows = _require(raw, 'marker_offsets', where)
        if not isinstance(rows, list) or len(rows) != n:
            raise CalibrationError(f'{where}.marker_offsets: expected a list of {n} rows')
        h = np.array([[np.nan] * 3 if r is None else r for r in rows], dtype=float)
        _finite(_array(h, (n, 3), f'{where}.marker_offsets'), f'{where}.marker_offsets',
                allow_nan_rows=True)
        lengths = _finite(_array(_require(raw, 'bone_lengths', where), (n,),
                                 f'{where}.bone_lengths'), f'{where}.bone_lengths')
        if (lengths <= 0).any():
            raise CalibrationError(f'{where}.bone_lengths: must be positive')
        tilts = raw.get('axis_tilts')
        if tilts is not None:
            tilts = _finite(_array(tilts, (ndof, 2), f'{where}.axis_tilts'),
                            f'{where}.axis_tilts')
            if (np.abs(tilts) > MAX_AXIS_TILT).any():
                raise CalibrationError(f'{where}.axis_tilts: a tilt exceeds {MAX_AXIS_TILT} rad')
        tilt_reference = raw.get('axis_tilt_reference')
        if tilt_reference is not None:
            tilt_reference = _finite(_array(tilt_reference, (ndof,),
                                            f'{where}.axis_tilt_reference'),
                                     f'{where}.axis_tilt_reference')
        digits[digit] = DigitCalibration(
            surface_base=_transform(_require(raw, 'surface_base', where),
                                    f'{where}.surface_base'),
            skeletal_base=_transform(_require(raw, 'skeletal_base', where),
                                     f'{where}.skeletal_base'),
            surface_theta_offset=_finite(_array(_require(raw, 'surface_theta_offset', where),
                                                (ndof,), f'{where}.surface_theta_offset'),
                                         f'{where}.surface_theta_offset'),
            skeletal_theta_offset=_finite(_array(_require(raw, 'skeletal_theta_offset', where),
                                                 (ndof,), f'{where}.skeletal_theta_offset'),
                                          f'{where}.skeletal_theta_offset'),
            surface_offsets=_finite(_array(_require(raw, 'surface_offsets', where), (n,),
                                           f'{where}.surface_offsets'),
                                    f'{where}.surface_offsets'),
            d_poly=polys, marker_offsets=h, bone_lengths=lengths, axis_tilts=tilts,
            axis_tilt_reference=tilt_reference)
    regression = data.get('regression') or {}
    if not isinstance(regression, dict) or not set(regression) <= set(JOINTS):
        raise CalibrationError(f'{source}.regression: expected a mapping of joint names')
    info = data.get('info') or {}
    if not isinstance(info, dict):
        raise CalibrationError(f'{source}.info: expected a mapping')
    identification = (_identification_from(data.get('identification'),
                                           f'{source}.identification')
                      if version >= 2 else {})
    return Calibration(side, hand_length, offsets, int(thumb_dof), palm_arc, bt2bh, digits,
                       regression, info, cor_order, bh_fit, palm_template, identification)


def save_calibration(cal, path):
    """
    Write ``cal`` to ``path`` atomically (temporary file in the same folder, then rename).

    A crash while writing leaves any previous file at ``path`` intact.
    """
    data = calibration_to_dict(cal)
    data['info'].setdefault('written', datetime.datetime.now(datetime.timezone.utc)
                            .isoformat(timespec='seconds'))
    text = ('# hand_kinematics calibration (schema %d). Units: m, rad.\n' % SCHEMA_VERSION
            + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100))
    atomic_write_text(path, text, make_dirs=True)


def load_calibration(path):
    """
    Read and check a calibration file.

    Raises
    ------
    CalibrationError
        If the file is not YAML or a field is missing or invalid (the message names it).
    FileNotFoundError
        If there is no file at ``path``.

    """
    with open(path, encoding='utf-8') as stream:
        try:
            data = yaml.safe_load(stream)
        except yaml.YAMLError as exc:
            raise CalibrationError(f'{path}: not valid YAML ({exc})') from None
    return calibration_from_dict(data, source=str(path))
