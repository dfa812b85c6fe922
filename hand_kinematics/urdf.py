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
URDF of a subject's skeletal hand, generated from a ``Calibration`` (see docs/urdf.md).

The tree, in the real hand base {BH} (metres, radians)::

    {p}bh (root) -- fixed --> {p}bt                      (cal.bt2bh)
                 -- fixed --> {p}palm                    (visual/inertial only)
                 -- fixed --> {p}<digit>_base            (skeletal base frame of the digit)
                                -- revolute ... revolute --> {p}<digit>_<bone> ...
                                -- fixed --> {p}<digit>_tip

One revolute joint per DoF, named ``{p}<JOINTS name>``, so the movable joints are exactly the
JointState names. A two-DoF joint is two revolute joints with a light (1 g) intermediate link
``{p}<digit>_<joint>_<first>_link``; the link after each joint's last rotation is the joint
frame ``cor2bh`` of ``pipeline.model_forward`` (x along the distal bone, z the flexion axis),
named after the bone it carries, ``{p}<digit>_<bone>`` (``rh_index_mp`` is the PIP joint
frame; ``bone_link_name``). The CoR TF frames ``{p}cor_<cor>`` are the node's (measured
CoRs); the URDF does not use those names, so that no TF frame gets two parents.
Every joint axis is +z of its joint frame; the D-H angle offset (which makes q = 0 the
reference posture S1) is the rotation of the joint origin.

A left hand's calibration is stored right-hand-normalised (z of {BH} flipped). With
``M = diag(1, 1, -1)`` the real chain is ``M B M`` for the base frame and, per D-H row,
``Rz(theta) Tz(-d) Tx(a) Rx(-alpha)`` (conjugating by M keeps Rz and Tx, negates d and the
twist), so every frame stays a proper rotation and every axis stays (0, 0, 1).

URDF cannot express the fitted ``d_k(q_k)``: the offset is the constant ``d_k(0)`` (exact at
S1); each such joint's comment states the largest deviation over its limits.
"""

import math
import textwrap
import xml.etree.ElementTree as ET

from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.kinematics.dh import chain_links, LAYOUTS
from hand_kinematics.kinematics.digit_model import tilt_matrices
from hand_kinematics.model.anthropometry import (
    ANTHROPOMETRIC_CITATION, bone_lengths_from_hand_length)
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS, PASSIVE_JOINTS
import numpy as np

DEFAULT_PREFIXES = {'right': 'rh_', 'left': 'lh_'}

_DEG = math.pi / 180.0

#: Sources of the range-of-motion values below.
AAOS_CITATION = ('American Academy of Orthopaedic Surgeons (1965). Joint Motion: Method of '
                 'Measuring and Recording. AAOS, Chicago (reprinted 1988, Churchill '
                 'Livingstone).')
HUME_CITATION = ('Hume MC, Gellman H, McKellop H, Brumfield RH (1990). Functional range of '
                 'motion of the joints of the hand. J Hand Surg Am 15(2):240-243.')

#: Joint limits (deg; flexion and the model's +ab/ad sign) per DoF kind, with the reason.
#: Zero is the reference posture S1 (hand flat and relaxed). Flexion upper bounds take the
#: larger of the AAOS (1965) and Hume et al. (1990, active ROM) values, so that no
#: physiological posture is clipped; extension lower bounds are the AAOS hyperextension,
#: with at least 10 deg so that a subject's S1 that is not fully extended stays inside.
LIMIT_TABLE = {
    'finger_mcp_abd': (-30.0, 30.0, 'MCP ab/adduction: not tabulated by AAOS or Hume; a '
                       'generous bound on the usual 20-30 deg each way'),
    'finger_mcp_flex': (-45.0, 100.0, 'MCP: AAOS hyperextension 45, flexion AAOS 90 / '
                        'Hume active 100'),
    'finger_pip_flex': (-10.0, 105.0, 'PIP: AAOS extension 0 (10 deg margin), flexion '
                        'AAOS 100 / Hume active 105'),
    'finger_dip_flex': (-10.0, 90.0, 'DIP: AAOS hyperextension 10, flexion AAOS 90 / '
                        'Hume active 85'),
    'palm_cmc_abd': (-15.0, 15.0, 'ring/little CMC (palm arc) ab/adduction: no AAOS/Hume '
                     'value; a small generous bound'),
    'palm_cmc_flex': (-10.0, 30.0, 'ring/little CMC (palm arc) flexion: no AAOS/Hume '
                      'value; a generous bound on the few-to-20 deg palm-arc flexion'),
    'thumb_cmc_abd': (-45.0, 45.0, 'thumb CMC (model D-H axis, not a clinical plane): '
                      'scale of the AAOS CMC arcs (abduction 70, flexion 15, extension 20)'),
    'thumb_cmc_flex': (-30.0, 70.0, 'thumb CMC toward the pad ~ palmar abduction: AAOS 70; '
                       'extension 20 (+10 margin)'),
    'thumb_mcp_abd': (-20.0, 20.0, 'thumb MCP radial/ulnar deviation: no AAOS/Hume value; '
                      'a small generous bound'),
    'thumb_mcp_flex': (-10.0, 60.0, 'thumb MCP: AAOS extension 0 (10 deg margin), flexion '
                       'AAOS 50 / Hume active 56 (rounded up)'),
    'thumb_ip_pron': (-20.0, 20.0, 'thumb IP pronation (passive, axial twist): no '
                      'AAOS/Hume value; a small generous bound'),
    'thumb_ip_flex': (-20.0, 80.0, 'thumb IP: AAOS hyperextension 20, flexion AAOS 80 / '
                      'Hume active 73'),
}

#: Nominal effort (N m) and velocity (rad/s) limits; URDF requires them, nothing uses them.
EFFORT_LIMIT = 5.0
VELOCITY_LIMIT = 10.0

#: Visual/inertial model (project choices, see docs/urdf.md): bone diameter =
#: DIGIT_BREADTH[digit] x BONE_TAPER[bone] x hand length; about 19 mm for the middle
#: proximal phalanx of a 184 mm hand.
DIGIT_BREADTH = {'thumb': 0.115, 'index': 0.105, 'middle': 0.105, 'ring': 0.100,
                 'little': 0.090}
BONE_TAPER = {'mc': 0.90, 'pp': 1.00, 'mp': 0.92, 'dp': 0.85}
#: Joint sphere radius as a fraction of the diameter of the bone distal to the joint.
JOINT_SPHERE = 0.56
#: Palm box thickness as a fraction of hand length (about 28 mm at HL = 184 mm).
PALM_THICKNESS = 0.15
#: Density (kg/m^3) of every segment (soft tissue and bone together, ~1.1 g/cm^3).
DENSITY = 1100.0
#: Mass (kg) and radius of gyration (m) of the intermediate link of a 2-DoF joint (no bone
#: of its own): small, but not zero, because simulators (MuJoCo, Gazebo, Isaac) refuse a
#: moving body without mass and inertia. 1 g, 5 mm: under 1 % of the lightest phalanx.
INTERMEDIATE_MASS = 0.001
INTERMEDIATE_GYRATION = 0.005

MATERIALS = {
    'hk_skin': (0.87, 0.70, 0.58, 1.0),
    'hk_joint': (0.70, 0.32, 0.28, 1.0),
    'hk_palm': (0.80, 0.64, 0.53, 0.85),
}


def limit_key(name):
    """Return the ``LIMIT_TABLE`` key of a joint name of ``JOINTS``."""
    digit, joint, dof = name.split('_')
    if digit == 'thumb':
        return name
    if joint == 'cmc':
        return f'palm_cmc_{dof}'
    return f'finger_{joint}_{dof}'


def bone_link_name(cor, prefix=''):
    """
    Return the URDF link whose frame is the joint frame at a CoR (e.g. ``rh_index_mp``).

    Parameters
    ----------
    cor : str
        A name of ``CORS`` (``'index_pip'``) or a ring/little CMC (``'ring_cmc'``).
    prefix : str
        Side prefix (``'rh_'``).

    """
    digit, joint = cor.split('_')
    chain = DIGIT_CHAINS[digit]
    return f'{prefix}{digit}_{chain.bones[chain.joints.index(joint)]}'


def joint_limits():
    """Return ``{joint name: (lower, upper)}`` (rad) for every name of ``JOINTS``."""
    return {n: (LIMIT_TABLE[limit_key(n)][0] * _DEG, LIMIT_TABLE[limit_key(n)][1] * _DEG)
            for n in JOINTS}


# ----------------------------------------------------------------------------- geometry

def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _transform(R=None, p=None):
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def rpy_from_matrix(R):
    """
    Return URDF roll, pitch, yaw (rad) of a rotation, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        A proper rotation matrix.

    Returns
    -------
    rpy : tuple of float

    """
    R = np.asarray(R, dtype=float)
    cp = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cp)
    if cp > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in roll
        yaw = 0.0
        roll = math.atan2(-R[1, 2], R[1, 1])
    return roll, pitch, yaw


def _rotation_z_to(u):
    """Rotation (3, 3) whose z axis is the unit vector ``u`` (for cylinders)."""
    z = np.asarray(u, dtype=float) / np.linalg.norm(u)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _num(x):
    v = float(x)
    if v == 0.0:
        v = 0.0  # no '-0'
    return format(v, '.12g')


def _vec(values):
    return ' '.join(_num(v) for v in values)


def _origin(parent, T):
    return ET.SubElement(parent, 'origin', xyz=_vec(T[:3, 3]),
                         rpy=_vec(rpy_from_matrix(T[:3, :3])))


def _poly(coeffs, x):
    out = 0.0
    for c in coeffs:
        out = out * x + c
    return out


# ----------------------------------------------------------------------------- elements

class _Builder:
    """Collects the link and joint elements of one robot."""

    def __init__(self, robot, prefix):
        self.robot = robot
        self.prefix = prefix
        self.links = []
        self.joints = []

    def comment(self, text):
        text = text.replace('--', '- -')  # '--' may not appear in an XML comment
        self.robot.append(ET.Comment(text if '\n' in text else ' ' + text + ' '))

    def link(self, name):
        el = ET.SubElement(self.robot, 'link', name=self.prefix + name)
        self.links.append(el)
        return el

    def joint(self, name, kind, parent, child, T, limits=None, axis=None):
        el = ET.SubElement(self.robot, 'joint', name=self.prefix + name, type=kind)
        _origin(el, T)
        ET.SubElement(el, 'parent', link=self.prefix + parent)
        ET.SubElement(el, 'child', link=self.prefix + child)
        if kind == 'revolute':
            ET.SubElement(el, 'axis', xyz='0 0 1' if axis is None else _vec(axis))
            ET.SubElement(el, 'limit', lower=_num(limits[0]), upper=_num(limits[1]),
                          effort=_num(EFFORT_LIMIT), velocity=_num(VELOCITY_LIMIT))
        self.joints.append(el)
        return el


def _visual(link, T, geometry, material, **attrs):
    vis = ET.SubElement(link, 'visual')
    _origin(vis, T)
    geo = ET.SubElement(vis, 'geometry')
    ET.SubElement(geo, geometry, **{k: _num(v) if not isinstance(v, str) else v
                                    for k, v in attrs.items()})
    ET.SubElement(vis, 'material', name=material)


def _inertial(link, T, mass, diag):
    el = ET.SubElement(link, 'inertial')
    _origin(el, T)
    ET.SubElement(el, 'mass', value=_num(mass))
    ET.SubElement(el, 'inertia', ixx=_num(diag[0]), ixy='0', ixz='0', iyy=_num(diag[1]),
                  iyz='0', izz=_num(diag[2]))


def _capsule(link, start, end, radius, with_inertia=True):
    """Add a bone from ``start`` to ``end`` (link frame, m): cylinder, inertia of a capsule."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    v = end - start
    length = float(np.linalg.norm(v))
    if length < 1e-6:
        return
    T = _transform(_rotation_z_to(v), 0.5 * (start + end))
    _visual(link, T, 'cylinder', 'hk_skin', radius=radius, length=length)
    if with_inertia:
        mass = DENSITY * math.pi * radius ** 2 * (length + 4.0 * radius / 3.0)
        i_perp = mass * (3.0 * radius ** 2 + length ** 2) / 12.0
        _inertial(link, T, mass, (i_perp, i_perp, 0.5 * mass * radius ** 2))


def _sphere(link, centre, radius, material='hk_joint'):
    _visual(link, _transform(p=centre), 'sphere', material, radius=radius)


# ----------------------------------------------------------------------------- generator

def _real(T, side):
    """Map a right-hand-normalised {BH} transform to the real {BH} (``M T M``)."""
    if side == 'right':
        return np.array(T, dtype=float)
    M = np.diag([1.0, 1.0, -1.0, 1.0])
    return M @ np.asarray(T, dtype=float) @ M


def _check_prefix(prefix):
    if not isinstance(prefix, str) or not all(c.isalnum() or c in '_/-' for c in prefix):
        raise ValueError(f'prefix must be letters, digits, "_", "-" or "/", got {prefix!r}')
    return prefix


def digit_geometry(cal, digit):
    """
    Return the chain of one digit as URDF-ready transforms in the real {BH}.

    Parameters
    ----------
    cal : Calibration
        The hand's calibration (right-hand-normalised geometry, ``cal.side``).
    digit : str
        One of ``DIGITS``.

    Returns
    -------
    dict
        ``base`` (4, 4) base frame in {BH}; ``rows`` list of ``(name, theta_offset, after,
        d_poly, zero, axis)`` with ``after`` (4, 4) the constant transform
        ``Tz(d) Tx(a) Rx(alpha)`` (real-{BH} signs) that follows the row's rotation,
        ``d_poly`` the row's d(q) coefficients (or None), ``zero`` (3, 3) the row's rotation
        at q = 0 (``Rz(theta_offset)``, or with a tilted axis ``Rz(o) A Rz(theta_offset - o)
        A^T``, real-{BH} signs) and ``axis`` (3,) its joint axis in the joint frame
        (``(0, 0, 1)``, or the tilted one); and ``radii`` per bone (m).

    """
    dc = cal.digits[digit]
    layout = LAYOUTS[digit]
    s = 1.0 if cal.side == 'right' else -1.0
    d0 = [float(p[-1]) for p in dc.d_poly]
    links = chain_links(layout, dc.bone_lengths, d0, dc.skeletal_theta_offset)
    M = np.diag([1.0, 1.0, s])
    if dc.tilted:
        A = tilt_matrices(np.asarray(dc.axis_tilts, dtype=float))
        ref = dc.tilt_reference()
    rows = []
    bone = 0
    row = 0
    for dof in layout.dofs:
        for j in range(dof):
            link = links[row + j]
            # Tz(d) Tx(a) Rx(alpha): translation (a, 0, d), rotation Rx(alpha).
            after = _transform(_rot_x(s * link.alpha), (link.a, 0.0, s * link.d))
            poly = dc.d_poly[bone] if (dof == 1 and len(dc.d_poly[bone]) > 1) else None
            zero, axis = _rot_z(link.theta_offset), np.array([0.0, 0.0, 1.0])
            if dc.tilted:
                # The row turns about A e_z from its tilt reference o (digit_model); mirrored
                # for a left hand: M Rot(u, q) M = Rot(-M u, q).
                k = row + j
                zero = M @ (_rot_z(ref[k]) @ A[k] @ _rot_z(link.theta_offset - ref[k])
                            @ A[k].T) @ M
                axis = A[k][:, 2] if s > 0 else -(M @ A[k][:, 2])
            rows.append((link.name, link.theta_offset, after, poly, zero, axis))
        row += dof
        bone += 1
    hl = cal.hand_length
    radii = [0.5 * DIGIT_BREADTH[digit] * BONE_TAPER[b] * hl for b in DIGIT_CHAINS[digit].bones]
    return {'base': _real(dc.skeletal_base, cal.side), 'rows': rows, 'radii': radii}


def _palm_frame(cal, heads, bases):
    """Palm box pose (4, 4) in {BH} and size (3,) (m) from metacarpal heads and bases."""
    heads, bases = np.asarray(heads), np.asarray(bases)
    x = heads.mean(axis=0) - bases.mean(axis=0)
    length = float(np.linalg.norm(x))
    x /= length
    y = heads[0] - heads[-1]  # little -> index head: toward the thumb on both sides
    y = y - (y @ x) * x
    width = float(np.linalg.norm(y))
    y /= width
    R = np.column_stack([x, y, np.cross(x, y)])
    centre = 0.5 * (heads.mean(axis=0) + bases.mean(axis=0))
    breadth = DIGIT_BREADTH['middle'] * cal.hand_length
    return _transform(R, centre), np.array([length, width + breadth,
                                            PALM_THICKNESS * cal.hand_length])


def urdf_from_calibration(cal, prefix=None):
    """
    Return the URDF (XML text) of a calibrated hand.

    Parameters
    ----------
    cal : Calibration
        A subject calibration (``identification.identify``) or
        ``identification.default_calibration``.
    prefix : str, optional
        Name prefix of every link and joint; default ``'rh_'`` (right) or ``'lh_'`` (left).

    Returns
    -------
    str
        The URDF document. Lengths in m, angles in rad; root link ``{prefix}bh``.

    Raises
    ------
    ValueError
        If the prefix contains characters that are not valid in a TF frame name.

    """
    side = cal.side
    prefix = DEFAULT_PREFIXES[side] if prefix is None else _check_prefix(prefix)
    limits = joint_limits()
    anthro = bone_lengths_from_hand_length(cal.hand_length)
    hl = cal.hand_length
    robot = ET.Element('robot', name=f'hand_kinematics_{side}_hand')
    b = _Builder(robot, prefix)
    source = cal.info.get('source', 'subject calibration') if cal.info else 'calibration'
    b.comment('\n'.join(['', *textwrap.wrap(
        f'Skeletal {side} hand generated by hand_kinematics (hand_kinematics_tool urdf) '
        f'from a {source}; do not edit, regenerate. Hand length {hl * 1000:.1f} mm; model: '
        f'thumb {cal.thumb_dof} DoF, palm arc {cal.palm_arc}. Units m, rad. Root '
        f'{prefix}bh = the hand base {{BH}} (marker cluster BH0/BHx/BHy). Zero of every '
        'joint = reference posture S1; flexion positive. Joint frames '
        f'{prefix}<digit>_<bone> = the model joint frames cor2bh (x along the distal '
        'bone, z the flexion axis). The D-H offsets d are constant, d(0). '
        f'Bone lengths: {ANTHROPOMETRIC_CITATION} Joint limits: {AAOS_CITATION} '
        f'{HUME_CITATION} (see docs/urdf.md). Visuals: capsules, diameter proportional to '
        f'hand length; inertia: density {DENSITY:.0f} kg/m^3 x volume.', 92), '']))
    for name, rgba in MATERIALS.items():
        mat = ET.SubElement(robot, 'material', name=name)
        ET.SubElement(mat, 'color', rgba=_vec(rgba))

    b.link('bh')
    b.link('bt')
    b.joint('bt_joint', 'fixed', 'bh', 'bt', np.asarray(cal.bt2bh, float))

    geo = {d: digit_geometry(cal, d) for d in DIGITS}
    # Metacarpal heads and bases (index, middle, ring, little) for the palm box. Index and
    # middle metacarpals (rigid CMC) are drawn collinear with the S1 finger, like the
    # identification places the ring/little CMC joints.
    heads, bases = [], []
    for digit in ('index', 'middle', 'ring', 'little'):
        g = geo[digit]
        if digit in ('index', 'middle'):
            head = g['base'][:3, 3]
            bases.append(head - anthro[digit]['mc'] * g['base'][:3, 0])
        else:
            T = g['base'] @ _transform(g['rows'][0][4])
            T = T @ g['rows'][0][2] @ _transform(g['rows'][1][4]) @ g['rows'][1][2]
            head = T[:3, 3]
            bases.append(g['base'][:3, 3])
        heads.append(head)
    palm_T, palm_size = _palm_frame(cal, heads, bases)
    palm = b.link('palm')
    _visual(palm, np.eye(4), 'box', 'hk_palm', size=_vec(palm_size))
    mass = DENSITY * float(np.prod(palm_size))
    sx, sy, sz = palm_size ** 2
    _inertial(palm, np.eye(4), mass, (mass * (sy + sz) / 12, mass * (sx + sz) / 12,
                                      mass * (sx + sy) / 12))
    b.joint('palm_joint', 'fixed', 'bh', 'palm', palm_T)

    for digit in DIGITS:
        _add_digit(b, cal, digit, geo[digit], limits, anthro)
    ET.indent(robot, space='  ')
    text = ET.tostring(robot, encoding='unicode')
    return '<?xml version="1.0" encoding="utf-8"?>\n' + text + '\n'


def _add_digit(b, cal, digit, g, limits, anthro):
    chain = DIGIT_CHAINS[digit]
    layout = LAYOUTS[digit]
    radii = g['radii']
    b.comment(f'{digit}: skeletal base frame (fixed in {{BH}}, identified in S1)')
    base = b.link(f'{digit}_base')
    b.joint(f'{digit}_base_joint', 'fixed', 'bh', f'{digit}_base', g['base'])
    if digit in ('index', 'middle'):
        # The rigid metacarpal (CMC2/3 static), drawn on the base link.
        r = 0.5 * DIGIT_BREADTH[digit] * BONE_TAPER['mc'] * cal.hand_length
        _capsule(base, (-anthro[digit]['mc'], 0.0, 0.0), (0.0, 0.0, 0.0), r)
        _sphere(base, (-anthro[digit]['mc'], 0.0, 0.0), r, 'hk_skin')
    parent = f'{digit}_base'
    pending = np.eye(4)  # constant transform from the parent link to the next joint
    row = 0
    locked = {layout.names[i] for i in cal.locked_rows(digit)}
    for k, (joint, dof) in enumerate(zip(chain.joints, chain.dofs)):
        bone_link = f'{digit}_{chain.bones[k]}'
        for j in range(dof):
            name, theta_off, after, poly, zero, axis = g['rows'][row + j]
            last = j == dof - 1
            child = bone_link if last else f'{name}_link'
            T = pending @ _transform(zero)
            lo, hi = limits[name]
            if name in PASSIVE_JOINTS:
                b.comment(f'PASSIVE joint {b.prefix}{name}: no muscle drives it (the '
                          'thumb IP pronation of the 6-DoF thumb model); it follows the '
                          'measured markers only. Zero = S1.')
            if name in locked:
                b.comment(f'{b.prefix}{name} is locked at 0 by the model variant of this '
                          'calibration (the node always publishes 0 for it)')
            src = LIMIT_TABLE[limit_key(name)][2]
            b.comment(f'{b.prefix}{name}: limits [{lo / _DEG:.0f}, {hi / _DEG:.0f}] deg '
                      f'({src})')
            if poly is not None:
                qs = np.linspace(lo, hi, 201)
                dev = max(abs(_poly(poly, q) - poly[-1]) for q in qs)
                b.comment(f'{b.prefix}{name}: fitted d(q) = polynomial {list(poly)} (m); the '
                          f'URDF uses d(0); largest |d(q) - d(0)| within the limits '
                          f'{dev * 1000:.3f} mm')
            b.joint(name, 'revolute', parent, child, T, limits=(lo, hi), axis=axis)
            link = b.link(child)
            if not last:
                inertia = INTERMEDIATE_MASS * INTERMEDIATE_GYRATION ** 2
                _inertial(link, np.eye(4), INTERMEDIATE_MASS, (inertia, inertia, inertia))
            if last:
                end = after[:3, 3]
                radius = radii[k]
                _sphere(link, (0.0, 0.0, 0.0), JOINT_SPHERE * 2.0 * radius)
                _capsule(link, (0.0, 0.0, 0.0), end, radius)
            parent = child
            pending = after
        row += dof
    tip = f'{digit}_tip'
    b.link(tip)
    _sphere(b.links[-1], (0.0, 0.0, 0.0), radii[-1], 'hk_skin')
    b.joint(f'{digit}_tip_joint', 'fixed', parent, tip, pending)


def write_urdf(path, text):
    """
    Write URDF ``text`` to ``path`` atomically (temporary file in its folder + rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``*.urdf``).
    text : str
        The URDF document (``urdf_from_calibration``).

    Raises
    ------
    FileNotFoundError
        If the folder of ``path`` does not exist.

    """
    atomic_write_text(path, text)
