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
An OpenSim model equivalent to a ``Calibration``, loaded from the package's ``.osim`` export.

Runs only in the OpenSim benchmark's venv (``benchmarks/opensim/setup_venv.sh``); the package
never imports this module, nor ``opensim``.

The model is ``hand_kinematics.io.opensim_model.osim_model(cal, base=base)`` (the document
``hand_kinematics_tool opensim`` writes; docs/opensim.md), written to a temporary file and
loaded by ``opensim.Model``: one definition of the model for the tool and the benchmarks.
Its tree is the generated URDF's: {BH} on a six-DoF ``CustomJoint`` to ground
(``base='free'``) or welded to it (``base='fixed'``), one body and one ``PinJoint`` per
revolute URDF joint (26 coordinates, the URDF names), the 25 skin markers.

``HandModel.markers`` are the markers the benchmarks fit: the 20 chain markers of
``pipeline.model_forward`` (the ``RECONSTRUCTED``), and with a free base also the BH cluster
(BH0, BHx, BHy) at its identified S1 position (``Calibration.palm_template``), so that the base
pose is observed as by our palm fit. BTx/BTy are placed nominally in the export (our model
does not place them): they are left out.

``check_equivalence`` compares OpenSim's forward kinematics with ``model_forward``.
"""

import os
import tempfile

from hand_kinematics.io.opensim_model import BH_CLUSTER, NOMINAL_MARKERS, osim_model, write_osim
from hand_kinematics.model.names import JOINTS, landmark_index, LANDMARKS
from hand_kinematics.pipeline import model_forward, RECONSTRUCTED
import numpy as np
import opensim as osim

osim.Logger.setLevelString('warn')   # not the "updating the model file" note per load

#: The six coordinates of the free base, without the side prefix.
BASE_COORDINATES = ('bh_rx', 'bh_ry', 'bh_rz', 'bh_tx', 'bh_ty', 'bh_tz')


class HandModel:
    """
    An OpenSim model of a calibrated hand (see the module docstring).

    Parameters
    ----------
    cal : Calibration
        The identified subject (``identification.identify_reference`` or a loaded file).
    base : {'free', 'fixed'}
        ``'free'``: {BH} on a six-DoF joint to ground, markers in {W} (32 coordinates, 23
        fitted markers); ``'fixed'``: {BH} welded to ground, markers in {BH} (26
        coordinates, 20 fitted markers).

    Attributes
    ----------
    model : opensim.Model
        The loaded model (``initSystem`` already called).
    state : opensim.State
        The model's working state.
    coordinates : tuple of str
        The 26 joint coordinate names (``JOINTS`` order, prefixed as in the URDF), then the
        base's six if free.
    markers : tuple of str
        The fitted markers (``LANDMARKS`` order), see the module docstring.
    export : OsimModel
        The exported document.

    """

    def __init__(self, cal, base='free'):
        if base not in ('free', 'fixed'):
            raise ValueError(f"base must be 'free' or 'fixed', got {base!r}")
        self.cal = cal
        self.base = base
        self.export = osim_model(cal, base=base)
        with tempfile.TemporaryDirectory(prefix='hk_osim_') as folder:
            path = os.path.join(folder, 'hand.osim')
            write_osim(path, self.export)
            model = osim.Model(path)
        self.model = model
        self.state = model.initSystem()
        left_out = set(NOMINAL_MARKERS) | (set() if base == 'free' else set(BH_CLUSTER))
        self.markers = tuple(m for m in LANDMARKS if m not in left_out)
        self.coordinates = self.export.coordinates
        coords = model.getCoordinateSet()
        self._coords = [coords.get(n) for n in self.coordinates]
        marker_set = model.getMarkerSet()
        self._markers = [marker_set.get(m) for m in self.markers]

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
