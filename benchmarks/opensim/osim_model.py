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
An OpenSim model equivalent to a ``Calibration``: the same joints, bones, frames and markers.

Runs only in the OpenSim benchmark's venv (``benchmarks/opensim/setup_venv.sh``); the package
never imports this module.

The kinematic tree is the generated URDF's (``hand_kinematics.urdf``, docs/urdf.md), built
from the same ``urdf.digit_geometry`` transforms:

- a body ``bh`` (the hand base {BH}), on a six-DoF ``CustomJoint`` to ground
  (``base='free'``: body-fixed X-Y-Z rotations and translations, coordinates ``bh_rx ...
  bh_tz``, as OpenSim's gait models' pelvis) or welded to it (``base='fixed'``, markers given in
  {BH});
- one body per revolute URDF joint, on a ``PinJoint`` whose coordinate carries the joint's
  name (``JOINTS``): 26 coordinates in the URDF order. The pin's parent frame is the URDF
  joint origin (the constant part of the previous D-H row times the row's angle offset,
  ``Rz(theta0)``) turned so that its z axis is the URDF ``<axis>`` (tilted axes included), and
  the child frame is that turn alone, so the child body is exactly the URDF child link (the
  bone links are the model's joint frames ``cor2bh``). The fixed digit base links and tip
  links carry no body: their constant transforms are folded into the next frame or marker;
- the bone lengths and the offsets d are the calibration's (d at q = 0, as in the URDF);
- the markers of ``pipeline.model_forward`` (the 20 ``RECONSTRUCTED``), each on the body of
  the segment it rides, at the chain point plus the identified h vector in that segment's
  frame; with ``base='free'`` also the BH cluster (BH0, BHx, BHy) on ``bh`` at its identified
  S1 position (``Calibration.palm_template``), so that the base pose is observed as by our
  palm fit. BTx/BTy are identification-only markers that our model does not place: they are
  left out.

``check_equivalence`` compares OpenSim's forward kinematics with ``model_forward``.
"""

import math

from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import DigitStructure
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS, landmark_index, LANDMARKS
from hand_kinematics.pipeline import model_forward, RECONSTRUCTED
from hand_kinematics.urdf import digit_geometry
import numpy as np
import opensim as osim
from scipy.spatial.transform import Rotation

#: The BH cluster markers, rigid with {BH} (the first three rows of ``palm_template``).
BH_CLUSTER = ('BH0', 'BHx', 'BHy')
#: The six coordinates of the free base (body-fixed X-Y-Z rotations, then translations).
BASE_COORDINATES = ('bh_rx', 'bh_ry', 'bh_rz', 'bh_tx', 'bh_ty', 'bh_tz')
#: Mass (kg) and inertia (kg m^2) of every body: inverse kinematics does not use them, but
#: Simbody wants bodies with mass.
_MASS = 0.01
_INERTIA = 1e-6


def _vec3(v):
    return osim.Vec3(float(v[0]), float(v[1]), float(v[2]))


def _euler_xyz(R):
    """Return OpenSim's orientation (body-fixed X-Y-Z angles, rad) of a rotation matrix."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler('XYZ')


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


def _free_joint(parent, child):
    """
    Return a six-DoF CustomJoint: body-fixed X-Y-Z rotations, then X-Y-Z translations.

    OpenSim's FreeJoint is parameterised by a quaternion (33 q for 32 u); this is the Euler
    angle form OpenSim's own whole-body models use for their root (the pelvis joint).
    """
    transform = osim.SpatialTransform()
    axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)) * 2
    for k, name in enumerate(BASE_COORDINATES):
        axis = transform.updTransformAxis(k)
        names = osim.ArrayStr()
        names.append(name)
        axis.setCoordinateNames(names)
        axis.setAxis(osim.Vec3(*axes[k]))
        function = osim.LinearFunction(1.0, 0.0)
        function.thisown = False   # the transform axis owns (and deletes) its function
        axis.setFunction(function)
    return osim.CustomJoint('bh_free', parent, child, transform)


class HandModel:
    """
    An OpenSim model of a calibrated hand (see the module docstring).

    Parameters
    ----------
    cal : Calibration
        The identified subject (``identification.identify_reference`` or a loaded file).
    base : {'free', 'fixed'}
        ``'free'``: {BH} on a FreeJoint to ground, markers in {W} (32 coordinates, 23
        markers); ``'fixed'``: {BH} welded to ground, markers in {BH} (26 coordinates, 20
        markers).

    Attributes
    ----------
    model : opensim.Model
        The finalised model (``initSystem`` already called).
    state : opensim.State
        The model's working state.
    coordinates : tuple of str
        The 26 joint coordinate names (``JOINTS``), then ``BASE_COORDINATES`` if free.
    markers : tuple of str
        The model's marker names (``LANDMARKS`` order).

    """

    def __init__(self, cal, base='free'):
        if base not in ('free', 'fixed'):
            raise ValueError(f"base must be 'free' or 'fixed', got {base!r}")
        self.cal = cal
        self.base = base
        model = osim.Model()
        model.setName(f'hand_kinematics_{cal.side}_hand_{base}_base')
        model.set_length_units('meters')
        model.set_force_units('N')
        model.setGravity(osim.Vec3(0.0, 0.0, 0.0))
        self._bodies = {}
        bh = self._body(model, 'bh')
        if base == 'free':
            joint = _free_joint(model.getGround(), bh)
        else:
            joint = osim.WeldJoint('bh_weld', model.getGround(), bh)
        model.addJoint(joint)
        placements = {}
        if base == 'free':
            template = np.asarray(cal.palm_template, dtype=float)
            for k, label in enumerate(BH_CLUSTER):
                placements[label] = ('bh', template[k])
        for digit in DIGITS:
            placements.update(self._add_digit(model, digit))
        self.markers = tuple(m for m in LANDMARKS if m in placements)
        for label in self.markers:
            body, location = placements[label]
            model.addMarker(osim.Marker(label, self._bodies[body], _vec3(location)))
        model.finalizeConnections()
        coords = model.updCoordinateSet()
        for k, name in enumerate(BASE_COORDINATES if base == 'free' else ()):
            coord = coords.get(name)
            coord.setDefaultClamped(False)
            coord.setRangeMin(-math.pi if k < 3 else -10.0)
            coord.setRangeMax(math.pi if k < 3 else 10.0)
        self.model = model
        self.state = model.initSystem()
        coords = model.getCoordinateSet()
        names = list(JOINTS) + (list(BASE_COORDINATES) if base == 'free' else [])
        self.coordinates = tuple(names)
        self._coords = [coords.get(n) for n in names]
        marker_set = model.getMarkerSet()
        self._markers = [marker_set.get(m) for m in self.markers]

    def _body(self, model, name):
        body = osim.Body(name, _MASS, osim.Vec3(0.0), osim.Inertia(_INERTIA, _INERTIA,
                                                                   _INERTIA))
        model.addBody(body)
        self._bodies[name] = body
        return body

    def _add_digit(self, model, digit):
        """Add one digit's bodies and pin joints; return ``{label: (body, location)}``."""
        cal = self.cal
        dc = cal.digits[digit]
        g = digit_geometry(cal, digit)
        chain = DIGIT_CHAINS[digit]
        layout = LAYOUTS[digit]
        structure = DigitStructure.of(layout)
        s = 1.0 if cal.side == 'right' else -1.0
        locked = {layout.names[i] for i in cal.locked_rows(digit)}
        parent = 'bh'
        pending = np.asarray(g['base'], dtype=float)   # parent body -> next joint origin
        group_body = []                                 # bone body of each joint group
        group_next = []                                 # next chain point in that body
        row = 0
        for k, dof in enumerate(chain.dofs):
            for j in range(dof):
                name, _, after, _, zero, axis = g['rows'][row + j]
                Ra = _axis_frame(axis)
                origin = pending.copy()
                origin[:3, :3] = pending[:3, :3] @ zero
                child_name = (f'{digit}_{chain.bones[k]}' if j == dof - 1
                              else f'{name}_link')
                child = self._body(model, child_name)
                in_parent = origin[:3, :3] @ Ra
                joint = osim.PinJoint(name, self._bodies[parent], _vec3(origin[:3, 3]),
                                      _vec3(_euler_xyz(in_parent)), child, osim.Vec3(0.0),
                                      _vec3(_euler_xyz(Ra)))
                coord = joint.updCoordinate()
                coord.setName(name)
                coord.setDefaultClamped(False)
                coord.setRangeMin(-math.pi)
                coord.setRangeMax(math.pi)
                if name in locked:
                    coord.setDefaultLocked(True)
                model.addJoint(joint)
                parent = child_name
                pending = np.asarray(after, dtype=float)
            group_body.append(parent)
            group_next.append(pending[:3, 3].copy())
            row += dof
        # Markers: chain point p rides the segment of joint group seg_group[p] (-1: the base).
        out = {}
        h = np.zeros((len(chain.markers), 3))
        h[:-1] = np.nan_to_num(np.asarray(dc.marker_offsets, dtype=float))
        h[:, 2] *= s   # right-hand-normalised -> real {BH}
        for p, label in enumerate(chain.markers):
            if label is None:
                continue
            seg = int(structure.seg_group[p])
            if seg < 0:
                base = np.asarray(g['base'], dtype=float)
                out[label] = ('bh', base[:3, 3] + base[:3, :3] @ h[p])
            elif p == seg:
                out[label] = (group_body[seg], h[p])
            else:   # p == seg + 1: the distal end of that group's bone
                out[label] = (group_body[seg], group_next[seg] + h[p])
        return out

    # ------------------------------------------------------------------------- evaluation

    def set_q(self, q, base_pose=None):
        """
        Set the coordinates of ``self.state``.

        Parameters
        ----------
        q : ndarray, shape (26,)
            Joint angles (rad), ``JOINTS`` order.
        base_pose : ndarray, shape (6,), optional
            ``BASE_COORDINATES`` of a free base (default zero: ground = {BH}).

        """
        values = list(np.asarray(q, dtype=float))
        if self.base == 'free':
            values += list(np.zeros(6) if base_pose is None else base_pose)
        for coord, v in zip(self._coords, values):
            coord.setValue(self.state, float(v), False)
        self.model.realizePosition(self.state)

    def get_q(self, state=None):
        """Return the 26 joint angles (rad, ``JOINTS`` order) of ``state`` (default ours)."""
        state = self.state if state is None else state
        return np.array([c.getValue(state) for c in self._coords[:len(JOINTS)]])

    def marker_positions(self, state=None):
        """Return the model markers (m) in ground, shape (len(markers), 3)."""
        state = self.state if state is None else state
        out = np.empty((len(self._markers), 3))
        for k, m in enumerate(self._markers):
            v = m.getLocationInGround(state)
            out[k] = (v.get(0), v.get(1), v.get(2))
        return out


def check_equivalence(hand, q):
    """
    Compare OpenSim's forward kinematics with ``pipeline.model_forward`` at joint angles q.

    The base is at ground (zero base coordinates), so ground is {BH}.

    Parameters
    ----------
    hand : HandModel
        The OpenSim model.
    q : ndarray, shape (N, 26)
        Joint angles (rad), ``JOINTS`` order.

    Returns
    -------
    float
        Largest distance (m) between OpenSim's and our model markers over the 20
        ``RECONSTRUCTED`` markers, all N postures; and, with a free base, the BH cluster
        against ``palm_template``.

    """
    q = np.atleast_2d(q)
    ours = model_forward(hand.cal, q)[3]
    template = np.asarray(hand.cal.palm_template, dtype=float)
    worst = 0.0
    for n in range(len(q)):
        hand.set_q(q[n])
        theirs = hand.marker_positions()
        for k, label in enumerate(hand.markers):
            if label in RECONSTRUCTED:
                ref = ours[n, landmark_index(label)]
            else:
                ref = template[BH_CLUSTER.index(label)]
            worst = max(worst, float(np.linalg.norm(theirs[k] - ref)))
    return worst


__all__ = ['BASE_COORDINATES', 'BH_CLUSTER', 'check_equivalence', 'HandModel']
