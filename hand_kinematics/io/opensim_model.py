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
An identified subject as an OpenSim 4 model (``.osim`` XML), written with the standard library.

The package never imports ``opensim``: the document is built with ``xml.etree``. It has the
generated URDF's kinematic tree (``hand_kinematics.urdf``, docs/urdf.md, docs/opensim.md),
built from the same ``urdf.digit_geometry`` transforms, so OpenSim's forward kinematics is
``pipeline.model_forward`` (checked with OpenSim by ``benchmarks/opensim/verify_export.py``):

- a body ``{p}bh`` (the hand base {BH}) on a six-DoF ``CustomJoint`` to ground
  (``base='free'``: body-fixed X-Y-Z rotations ``{p}bh_rx, {p}bh_ry, {p}bh_rz``, then
  translations ``{p}bh_tx ... {p}bh_tz`` along the ground axes), or welded to it
  (``base='fixed'``);
- one body per revolute URDF joint (the bone links ``{p}<digit>_<bone>`` and the 1 g
  intermediate links of the two-DoF joints), on a ``PinJoint`` whose coordinate carries the
  URDF joint name (26 coordinates, ``urdf.joint_limits`` as their ranges, not clamped). The
  pin's parent frame is the URDF joint origin turned so that its z axis is the URDF
  ``<axis>``; each child body frame is the URDF child link;
- the URDF's fixed links (palm, digit bases, tips, {BT}) folded into their moving ancestor:
  their visuals become offset frames with OpenSim geometry, their inertials are merged;
- the 25 skin markers: the 20 chain markers of ``pipeline.model_forward`` on the body of the
  segment each rides (the chain point plus its identified h vector), the BH cluster
  (BH0, BHx, BHy) on ``{p}bh`` at ``Calibration.palm_template``, and BTx, BTy on the thumb
  metacarpal along the x and y axes of {BT} (``Calibration.bt2bh``) at a *nominal* distance
  from BT0 (``NOMINAL_BT_CLUSTER``): a calibration stores the {BT} frame, not those two
  markers' distances, and our model does not use them after identification. Give them
  weight 0 in OpenSim's IK (``NOMINAL_MARKERS``; ``opensim_files.write_ik_setup`` does).

Bone lengths and the offsets d are the calibration's (d at q = 0, as in the URDF: exact for
every calibration whose d is constant, as the table and motion identifications write it).
Units: m, kg, rad (OpenSim's).
"""

from dataclasses import dataclass
import math
import os
from typing import Tuple
import xml.etree.ElementTree as ET

from hand_kinematics.calibration import (
    calibration_from_dict, CalibrationError, SCHEMA_VERSION)
from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import DigitStructure
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS
from hand_kinematics.urdf import (
    _check_prefix, DEFAULT_PREFIXES, digit_geometry, joint_limits, MATERIALS,
    urdf_from_calibration)
import numpy as np

#: ``OpenSimDocument`` version written (the OpenSim 4.0 format; every 4.x reads it).
DOCUMENT_VERSION = 40000
#: Calibration schema versions the export accepts: the current one only. An older file has
#: no ``identification`` record (how the bones were found), which the model's credits state.
EXPORT_SCHEMA_VERSIONS = (SCHEMA_VERSION,)
#: Base models: {BH} on a six-DoF joint to ground, or welded to it.
BASES = ('free', 'fixed')
#: The free base's coordinates (without the prefix): body-fixed X-Y-Z rotations, then
#: translations along the ground axes.
BASE_COORDINATES = ('bh_rx', 'bh_ry', 'bh_rz', 'bh_tx', 'bh_ty', 'bh_tz')
#: Range of the free base's coordinates (rad; m).
BASE_RANGES = ((-math.pi, math.pi),) * 3 + ((-10.0, 10.0),) * 3
#: The BH cluster, rigid with {BH} (the first three rows of ``palm_template``).
BH_CLUSTER = ('BH0', 'BHx', 'BHy')
#: BTx and BTy in {BT} relative to BT0 (m): nominal positions (directions exact, distances
#: typical of a cluster on the thumb metacarpal base), see the module docstring.
NOMINAL_BT_CLUSTER = {'BTx': (0.025, 0.0, 0.0), 'BTy': (0.0, 0.020, 0.0)}
#: Markers placed nominally, to be weighted 0 in IK.
NOMINAL_MARKERS = tuple(NOMINAL_BT_CLUSTER)
#: Mass (kg) and radius of gyration (m) of a body the URDF gives no inertial (Simbody needs a
#: positive mass on every moving body; inverse kinematics does not use it).
FALLBACK_MASS = 0.001
FALLBACK_GYRATION = 0.005

_FMT = '.17g'


def _num(x):
    v = float(x)
    return format(0.0 if v == 0.0 else v, _FMT)


def _vec(values):
    return ' '.join(_num(v) for v in values)


def _sub(parent, tag, text=None, **attrs):
    el = ET.SubElement(parent, tag, **attrs)
    if text is not None:
        el.text = text
    return el


def euler_xyz(R):
    """
    Return OpenSim's orientation of a rotation: body-fixed X-Y-Z angles (rad).

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Proper rotation matrices, ``R = Rx(a) Ry(b) Rz(c)``.

    Returns
    -------
    ndarray, shape (..., 3)
        ``(a, b, c)``; b in [-pi/2, pi/2].

    """
    R = np.asarray(R, dtype=float)
    b = np.arcsin(np.clip(R[..., 0, 2], -1.0, 1.0))
    a = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    c = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


def _axis_frame(axis):
    """Return a rotation (3, 3) whose z column is the unit vector ``axis``."""
    z = np.asarray(axis, dtype=float)
    z = z / np.linalg.norm(z)
    if abs(z[2] - 1.0) < 1e-15:
        return np.eye(3)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _inverse(T):
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def coordinate_names(side='right', prefix=None, base='free'):
    """
    Return the model's coordinate names: the 26 joints (``JOINTS`` order), then the base's.

    Parameters
    ----------
    side : {'right', 'left'}
        Hand side (gives the default prefix).
    prefix : str, optional
        Name prefix; default the URDF's (``'rh_'`` right, ``'lh_'`` left).
    base : {'free', 'fixed'}
        With ``'free'`` the six ``BASE_COORDINATES`` follow.

    Returns
    -------
    tuple of str

    """
    prefix = DEFAULT_PREFIXES[side] if prefix is None else _check_prefix(prefix)
    if base not in BASES:
        raise ValueError(f'base must be one of {BASES}, got {base!r}')
    return tuple(prefix + n for n in JOINTS) + (
        tuple(prefix + n for n in BASE_COORDINATES) if base == 'free' else ())


def base_coordinates(bh2w):
    """
    Return the free base's coordinates of {BH} poses.

    Parameters
    ----------
    bh2w : ndarray, shape (N, 4, 4)
        {BH} in {W} (``HandResult.bh2w``; NaN where unknown).

    Returns
    -------
    ndarray, shape (N, 6)
        ``BASE_COORDINATES``: body-fixed X-Y-Z angles (rad), then the origin (m); NaN rows
        where the pose is unknown.

    """
    bh2w = np.asarray(bh2w, dtype=float)
    if bh2w.ndim != 3 or bh2w.shape[1:] != (4, 4):
        raise ValueError(f'bh2w must have shape (N, 4, 4), got {bh2w.shape}')
    out = np.full((len(bh2w), 6), np.nan)
    ok = np.isfinite(bh2w).all(axis=(1, 2))
    out[ok, :3] = euler_xyz(bh2w[ok, :3, :3])
    out[ok, 3:] = bh2w[ok, :3, 3]
    return out


@dataclass(frozen=True)
class OsimModel:
    """
    An OpenSim model document of a calibrated hand.

    Attributes
    ----------
    text : str
        The ``.osim`` document (XML).
    name : str
        The model's name.
    coordinates : tuple of str
        All coordinate names: the 26 joints (``JOINTS`` order, prefixed), then the free
        base's six (none with a fixed base).
    bodies : tuple of str
        Body names (``{p}bh`` first).
    markers : tuple of str
        Marker names (``LANDMARKS`` order, all 25).
    nominal_markers : tuple of str
        Markers placed nominally (``NOMINAL_MARKERS``), to be weighted 0 in IK.
    bone_lengths : dict
        ``{body name: bone length (m)}`` of every bone body (the calibration's).

    """

    text: str
    name: str
    coordinates: Tuple[str, ...]
    bodies: Tuple[str, ...]
    markers: Tuple[str, ...]
    nominal_markers: Tuple[str, ...]
    bone_lengths: dict


class _Doc:
    """Collects the bodies, joints and markers of one model."""

    def __init__(self, model, prefix):
        self.prefix = prefix
        self.bodyset = _sub(_sub(model, 'BodySet', name='bodyset'), 'objects')
        self.jointset = _sub(_sub(model, 'JointSet', name='jointset'), 'objects')
        self.markerset = _sub(_sub(model, 'MarkerSet', name='markerset'), 'objects')
        self.bodies = {}      # name -> Body element
        self.pose0 = {}       # name -> pose (4, 4) in {BH} at q = 0

    def body(self, name, pose0):
        el = _sub(self.bodyset, 'Body', name=name)
        self.bodies[name] = el
        self.pose0[name] = pose0
        return el

    @staticmethod
    def coordinate(parent, name, value_range, locked=False, clamped=False):
        el = _sub(parent, 'Coordinate', name=name)
        _sub(el, 'default_value', '0')
        _sub(el, 'default_speed_value', '0')
        _sub(el, 'range', _vec(value_range))
        _sub(el, 'clamped', 'true' if clamped else 'false')
        _sub(el, 'locked', 'true' if locked else 'false')
        return el

    @staticmethod
    def offset_frame(parent, name, socket_parent, T):
        el = _sub(parent, 'PhysicalOffsetFrame', name=name)
        _sub(el, 'socket_parent', socket_parent)
        _sub(el, 'translation', _vec(T[:3, 3]))
        _sub(el, 'orientation', _vec(euler_xyz(T[:3, :3])))
        return el

    def pin(self, name, parent, in_parent, child, in_child, value_range, locked):
        """Add a PinJoint between two bodies (frames given as (4, 4) in each body)."""
        joint = _sub(self.jointset, 'PinJoint', name=name)
        _sub(joint, 'socket_parent_frame', f'{parent}_offset')
        _sub(joint, 'socket_child_frame', f'{child}_offset')
        self.coordinate(_sub(joint, 'coordinates'), name, value_range, locked=locked)
        frames = _sub(joint, 'frames')
        self.offset_frame(frames, f'{parent}_offset', f'/bodyset/{parent}', in_parent)
        self.offset_frame(frames, f'{child}_offset', f'/bodyset/{child}', in_child)
        return joint

    def marker(self, label, body, location):
        el = _sub(self.markerset, 'Marker', name=label)
        _sub(el, 'socket_parent_frame', f'/bodyset/{body}')
        _sub(el, 'location', _vec(location))
        _sub(el, 'fixed', 'false')


def _free_joint(doc, name, child):
    joint = _sub(doc.jointset, 'CustomJoint', name=name)
    _sub(joint, 'socket_parent_frame', '/ground')
    _sub(joint, 'socket_child_frame', f'/bodyset/{child}')
    coords = _sub(joint, 'coordinates')
    names = [doc.prefix + n for n in BASE_COORDINATES]
    for n, r in zip(names, BASE_RANGES):
        doc.coordinate(coords, n, r)
    transform = _sub(joint, 'SpatialTransform')
    axes = ('1 0 0', '0 1 0', '0 0 1') * 2
    labels = ('rotation1', 'rotation2', 'rotation3', 'translation1', 'translation2',
              'translation3')
    for label, axis, n in zip(labels, axes, names):
        ta = _sub(transform, 'TransformAxis', name=label)
        _sub(ta, 'coordinates', n)
        _sub(ta, 'axis', axis)
        fn = _sub(ta, 'LinearFunction', name='function')
        _sub(fn, 'coefficients', '1 0')


def _weld_joint(doc, name, child):
    joint = _sub(doc.jointset, 'WeldJoint', name=name)
    _sub(joint, 'socket_parent_frame', '/ground')
    _sub(joint, 'socket_child_frame', f'/bodyset/{child}')


def _add_digit(doc, cal, digit, limits):
    """Add one digit's bodies and pin joints; return ``{label: (body, location)}``."""
    p = doc.prefix
    dc = cal.digits[digit]
    g = digit_geometry(cal, digit)
    chain = DIGIT_CHAINS[digit]
    layout = LAYOUTS[digit]
    structure = DigitStructure.of(layout)
    s = 1.0 if cal.side == 'right' else -1.0
    locked = {layout.names[i] for i in cal.locked_rows(digit)}
    parent = p + 'bh'
    pending = np.asarray(g['base'], dtype=float)   # parent body -> next joint origin
    group_body, group_next = [], []
    bone_lengths = {}
    row = 0
    for k, dof in enumerate(chain.dofs):
        for j in range(dof):
            name, _, after, _, zero, axis = g['rows'][row + j]
            Ra = np.eye(4)
            Ra[:3, :3] = _axis_frame(axis)
            origin = pending.copy()
            origin[:3, :3] = pending[:3, :3] @ zero
            child = p + (f'{digit}_{chain.bones[k]}' if j == dof - 1 else f'{name}_link')
            doc.body(child, doc.pose0[parent] @ origin)
            doc.pin(p + name, parent, origin @ Ra, child, Ra, limits[name], name in locked)
            parent = child
            pending = np.asarray(after, dtype=float)
        group_body.append(parent)
        group_next.append(pending[:3, 3].copy())
        bone_lengths[parent] = float(dc.bone_lengths[k])
        row += dof
    out = {}
    h = np.zeros((len(chain.markers), 3))
    h[:-1] = np.nan_to_num(np.asarray(dc.marker_offsets, dtype=float))
    h[:, 2] *= s   # right-hand-normalised -> real {BH}
    for point, label in enumerate(chain.markers):
        if label is None:
            continue
        seg = int(structure.seg_group[point])
        if seg < 0:
            base = np.asarray(g['base'], dtype=float)
            out[label] = (p + 'bh', base[:3, 3] + base[:3, :3] @ h[point])
        elif point == seg:
            out[label] = (group_body[seg], h[point])
        else:   # point == seg + 1: the distal end of that group's bone
            out[label] = (group_body[seg], group_next[seg] + h[point])
    return out, bone_lengths


# ------------------------------------------------------------ visuals and inertials (URDF)

def _urdf_transform(el):
    """Return the (4, 4) transform of a URDF ``<origin>`` element (identity if absent)."""
    T = np.eye(4)
    if el is None:
        return T
    xyz = [float(v) for v in el.get('xyz', '0 0 0').split()]
    r, pt, y = (float(v) for v in el.get('rpy', '0 0 0').split())
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(pt), math.sin(pt),
                              math.cos(y), math.sin(y))
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    T[:3, :3] = Rz @ Ry @ Rx
    T[:3, 3] = xyz
    return T


def _urdf_links_in_bodies(robot, bodies):
    """Return ``{urdf link: (body, (4, 4) link in body)}`` following the fixed joints."""
    joints = {j.find('child').get('link'): j for j in robot.findall('joint')}
    placed = {}

    def place(link):
        if link in placed:
            return placed[link]
        if link in bodies:
            placed[link] = (link, np.eye(4))
        else:
            joint = joints[link]
            if joint.get('type') != 'fixed':
                raise ValueError(f'URDF link {link} is not a model body')  # pragma: no cover
            body, T = place(joint.find('parent').get('link'))
            placed[link] = (body, T @ _urdf_transform(joint.find('origin')))
        return placed[link]

    for link in robot.findall('link'):
        place(link.get('name'))
    return placed


def _add_urdf_content(doc, cal):
    """Give every body the URDF's inertia and visuals of its links (fixed children merged)."""
    robot = ET.fromstring(urdf_from_calibration(cal, prefix=doc.prefix))
    placed = _urdf_links_in_bodies(robot, doc.bodies)
    mass = {b: [] for b in doc.bodies}
    visuals = {b: [] for b in doc.bodies}
    for link in robot.findall('link'):
        body, T_link = placed[link.get('name')]
        inertial = link.find('inertial')
        if inertial is not None:
            T = T_link @ _urdf_transform(inertial.find('origin'))
            m = float(inertial.find('mass').get('value'))
            i = inertial.find('inertia')
            tensor = np.array([[float(i.get('i' + min(a, b) + max(a, b))) for b in 'xyz']
                               for a in 'xyz'])
            mass[body].append((m, T[:3, 3], T[:3, :3] @ tensor @ T[:3, :3].T))
        for k, vis in enumerate(link.findall('visual')):
            T = T_link @ _urdf_transform(vis.find('origin'))
            geo = list(vis.find('geometry'))[0]
            material = vis.find('material')
            visuals[body].append((f'{link.get("name")}_visual{k}', T, geo,
                                  None if material is None else material.get('name')))
    for body, el in doc.bodies.items():
        parts = mass[body]
        if parts:
            m = sum(pt[0] for pt in parts)
            com = sum(pt[0] * pt[1] for pt in parts) / m
            tensor = np.zeros((3, 3))
            for mi, ci, Ii in parts:
                r = ci - com
                tensor += Ii + mi * (float(r @ r) * np.eye(3) - np.outer(r, r))
        else:
            m, com = FALLBACK_MASS, np.zeros(3)
            tensor = FALLBACK_MASS * FALLBACK_GYRATION ** 2 * np.eye(3)
        _sub(el, 'mass', _num(m))
        _sub(el, 'mass_center', _vec(com))
        _sub(el, 'inertia', _vec([tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1],
                                  tensor[0, 2], tensor[1, 2]]))
        if visuals[body]:
            components = _sub(el, 'components')
            for name, T, geo, material in visuals[body]:
                _visual_frame(components, name, T, geo, material)


def _visual_frame(components, name, T, geo, material):
    """Add a PhysicalOffsetFrame carrying one URDF visual as OpenSim geometry."""
    T = np.array(T)
    if geo.tag == 'cylinder':   # URDF cylinders run along z, OpenSim's along y
        T[:3, :3] = T[:3, :3] @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    frame = _Doc.offset_frame(components, name, '..', T)
    attached = _sub(frame, 'attached_geometry')
    if geo.tag == 'cylinder':
        shape = _sub(attached, 'Cylinder', name=f'{name}_geometry')
        _sub(shape, 'radius', _num(float(geo.get('radius'))))
        _sub(shape, 'half_height', _num(0.5 * float(geo.get('length'))))
    elif geo.tag == 'sphere':
        shape = _sub(attached, 'Sphere', name=f'{name}_geometry')
        _sub(shape, 'radius', _num(float(geo.get('radius'))))
    else:   # box
        shape = _sub(attached, 'Brick', name=f'{name}_geometry')
        _sub(shape, 'half_lengths', _vec(0.5 * float(v) for v in geo.get('size').split()))
    rgba = MATERIALS.get(material, (0.8, 0.8, 0.8, 1.0))
    appearance = _sub(shape, 'Appearance')
    _sub(appearance, 'opacity', _num(rgba[3]))
    _sub(appearance, 'color', _vec(rgba[:3]))
    ET.SubElement(shape, 'socket_frame').text = '..'


# --------------------------------------------------------------------------------- model

def osim_model(cal, prefix=None, base='free', source=None):
    """
    Return the OpenSim model of a calibrated hand (see the module docstring).

    Parameters
    ----------
    cal : Calibration
        The identified subject (``identification.identify``, ``subject``, or a loaded
        file).
    prefix : str, optional
        Body, joint and coordinate name prefix; default the URDF's (``'rh_'`` right,
        ``'lh_'`` left). Marker names are the canonical ``LANDMARKS``.
    base : {'free', 'fixed'}
        ``'free'``: {BH} on a six-DoF joint to ground (markers in the lab frame {W});
        ``'fixed'``: {BH} welded to ground (markers given in {BH}).
    source : str, optional
        Where the calibration came from (a file name), stated in the model's credits.

    Returns
    -------
    OsimModel

    Raises
    ------
    ValueError
        If ``base`` or ``prefix`` is invalid.

    """
    if base not in BASES:
        raise ValueError(f'base must be one of {BASES}, got {base!r}')
    prefix = DEFAULT_PREFIXES[cal.side] if prefix is None else _check_prefix(prefix)
    name = f'hand_kinematics_{cal.side}_hand'
    root = ET.Element('OpenSimDocument', Version=str(DOCUMENT_VERSION))
    model = _sub(root, 'Model', name=name)
    _sub(model, 'credits', _credits(cal, source))
    _sub(model, 'publications', "Ma'touq J, Hu T, Haddadin S (2018). Sub-millimetre accurate "
         'human hand kinematics: from surface to skeleton. Computer Methods in Biomechanics '
         'and Biomedical Engineering 21(2):113-128.')
    _sub(model, 'length_units', 'meters')
    _sub(model, 'force_units', 'N')
    _sub(model, 'gravity', '0 0 0')
    _sub(model, 'Ground', name='ground')
    doc = _Doc(model, prefix)
    bh = prefix + 'bh'
    doc.body(bh, np.eye(4))
    if base == 'free':
        _free_joint(doc, prefix + 'bh_free', bh)
    else:
        _weld_joint(doc, prefix + 'bh_weld', bh)
    placements = {}
    template = np.asarray(cal.palm_template, dtype=float)
    for k, label in enumerate(BH_CLUSTER):
        placements[label] = (bh, template[k])
    limits = joint_limits()
    bone_lengths = {}
    for digit in DIGITS:
        out, lengths = _add_digit(doc, cal, digit, limits)
        placements.update(out)
        bone_lengths.update(lengths)
    # BTx, BTy: nominal, on the thumb metacarpal (see NOMINAL_BT_CLUSTER).
    mc_body, bt0 = placements['BT0']
    to_mc = _inverse(doc.pose0[mc_body])
    bt2bh = np.asarray(cal.bt2bh, dtype=float)
    bt0_bh = doc.pose0[mc_body][:3, :3] @ bt0 + doc.pose0[mc_body][:3, 3]
    for label, offset in NOMINAL_BT_CLUSTER.items():
        point = bt0_bh + bt2bh[:3, :3] @ np.asarray(offset)
        placements[label] = (mc_body, to_mc[:3, :3] @ point + to_mc[:3, 3])
    _add_urdf_content(doc, cal)
    for label in LANDMARKS:
        body, location = placements[label]
        doc.marker(label, body, location)
    ET.indent(root, space='\t')
    text = ('<?xml version="1.0" encoding="UTF-8" ?>\n'
            + ET.tostring(root, encoding='unicode') + '\n')
    return OsimModel(text=text, name=name,
                     coordinates=coordinate_names(cal.side, prefix, base),
                     bodies=tuple(doc.bodies), markers=LANDMARKS,
                     nominal_markers=NOMINAL_MARKERS, bone_lengths=bone_lengths)


def _credits(cal, source):
    where = f' from {os.path.basename(source)}' if source else ''
    return (f'Generated by hand_kinematics (hand_kinematics_tool opensim){where}; do not edit, '
            f'regenerate. {cal.side.capitalize()} hand, hand length '
            f'{cal.hand_length * 1000:.1f} mm, identified by the {cal.method} method; thumb '
            f'{cal.thumb_dof} DoF, palm arc {cal.palm_arc}. Zero of every joint = reference '
            'posture S1; flexion positive. Coordinates and bodies as in the generated URDF '
            '(docs/urdf.md). BTx and BTy are placed nominally: weight them 0 in IK.')


def write_osim(path, model):
    """
    Write an ``OsimModel`` to ``path`` atomically (temporary file in its folder + rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``*.osim``).
    model : OsimModel
        From ``osim_model``.

    Raises
    ------
    FileNotFoundError
        If the folder of ``path`` does not exist (nothing is written).

    """
    atomic_write_text(path, model.text)


def load_export_calibration(path):
    """
    Read a calibration file for the OpenSim export: only the current schema is accepted.

    Parameters
    ----------
    path : str or os.PathLike
        A calibration file (``identify``).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError
        One line naming the file: not YAML, a schema older (or newer) than
        ``EXPORT_SCHEMA_VERSIONS``, or an invalid field.
    FileNotFoundError
        If there is no file at ``path``.

    """
    import yaml
    with open(path, encoding='utf-8') as stream:
        try:
            data = yaml.safe_load(stream)
        except yaml.YAMLError as exc:
            raise CalibrationError(f'{path}: not valid YAML ({exc})'.replace('\n', ' ')) from None
    version = data.get('schema_version') if isinstance(data, dict) else None
    if version not in EXPORT_SCHEMA_VERSIONS:
        if isinstance(version, int) and version < SCHEMA_VERSION:
            raise CalibrationError(
                f'{path}: calibration schema {version} is older than schema {SCHEMA_VERSION}, '
                'which the OpenSim export needs (it states how the subject was identified); '
                're-run "hand_kinematics_tool identify" to write a current calibration')
        raise CalibrationError(f'{path}.schema_version: {version!r} is not supported by the '
                               f'OpenSim export (it reads {EXPORT_SCHEMA_VERSIONS})')
    return calibration_from_dict(data, source=str(path))


__all__ = ['BASE_COORDINATES', 'BASES', 'BH_CLUSTER', 'DOCUMENT_VERSION',
           'EXPORT_SCHEMA_VERSIONS', 'NOMINAL_BT_CLUSTER', 'NOMINAL_MARKERS', 'OsimModel',
           'base_coordinates', 'coordinate_names', 'euler_xyz', 'load_export_calibration',
           'osim_model', 'write_osim']
