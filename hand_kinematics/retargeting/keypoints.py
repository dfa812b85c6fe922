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
Human keypoints for retargeting, from the core hand model.

The retargeting input is a :class:`HumanHand`: fingertips, centres of rotation and a wrist
point in the real {BH} (m), the joint angles q (rad) and which digits are known. It is made
from joint angles by :func:`human_from_q` through ``pipeline.model_forward`` with the
subject's calibration -- the same model the hand node publishes, so a ``joint_states``
message and the calibration file are all the retargeting node needs (no TF, no markers).

The wrist point
---------------
The model has no wrist joint. The retargeting uses as the human *wrist* the base of the third
metacarpal: the middle MCP CoR moved proximally along {BH} x (which runs along the third
metacarpal, ``docs/conventions.md``) by the metacarpal's anthropometric length
(``BONE_FRACTIONS['middle']['mc']`` x HL). It is the origin of the MANO-style 21-keypoint
layout (:func:`mano21`) given to the peer dex-retargeting.

"""

from dataclasses import dataclass

from hand_kinematics.model.anthropometry import BONE_FRACTIONS
from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS
from hand_kinematics.pipeline import model_forward
import numpy as np

#: Joint indices (``JOINTS`` order) of each digit.
DIGIT_JOINTS = {d: np.array([JOINTS.index(j) for j in DIGIT_CHAINS[d].joint_names])
                for d in DIGITS}
#: CoR indices (``CORS`` order) of each digit, proximal to distal.
DIGIT_CORS = {d: np.array([CORS.index(c) for c in DIGIT_CHAINS[d].cor_names if c])
              for d in DIGITS}


@dataclass
class HumanHand:
    """
    Human keypoints of N frames, in the real {BH} (m).

    Attributes
    ----------
    tips : ndarray, shape (N, 5, 3)
        Fingertips, ``DIGITS`` order; NaN for unknown digits.
    cors : ndarray, shape (N, 15, 3)
        Centres of rotation, ``CORS`` order; NaN for unknown digits.
    wrist : ndarray, shape (N, 3)
        Wrist point (base of the third metacarpal, see the module docstring).
    q : ndarray, shape (N, 26)
        Joint angles (rad), ``JOINTS`` order; NaN for unknown joints.
    valid : ndarray of bool, shape (N, 5)
        Digit known (all its joints finite).

    """

    tips: np.ndarray
    cors: np.ndarray
    wrist: np.ndarray
    q: np.ndarray
    valid: np.ndarray

    def __len__(self):
        """Return the number of frames."""
        return len(self.q)

    def frame(self, i):
        """Return frame ``i`` as a one-frame HumanHand."""
        return HumanHand(self.tips[i:i + 1], self.cors[i:i + 1], self.wrist[i:i + 1],
                         self.q[i:i + 1], self.valid[i:i + 1])


def digit_validity(q):
    """Return (N, 5) bool: every joint of the digit finite, from q (N, 26)."""
    q = np.atleast_2d(q)
    return np.stack([np.isfinite(q[:, DIGIT_JOINTS[d]]).all(axis=1) for d in DIGITS], axis=1)


def wrist_point(calibration, cors):
    """Return the wrist point (N, 3) (m, {BH}) from the middle MCP CoRs ``cors`` (N, 15, 3)."""
    length = BONE_FRACTIONS['middle']['mc'] * calibration.hand_length
    mcp = cors[:, CORS.index('middle_mcp')]
    return mcp - np.array([length, 0.0, 0.0])


def human_from_q(calibration, q):
    """
    Human keypoints from joint angles through the calibrated model.

    Parameters
    ----------
    calibration : hand_kinematics.calibration.Calibration
        The subject.
    q : array_like, shape (N, 26) or (26,)
        Joint angles (rad), ``JOINTS`` order. A digit with any NaN joint is unknown: its
        keypoints are NaN and ``valid`` is False for it.

    Returns
    -------
    HumanHand

    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    valid = digit_validity(q)
    cors, tips, _, _ = model_forward(calibration, np.nan_to_num(q))
    for j, d in enumerate(DIGITS):
        bad = ~valid[:, j]
        tips[bad, j] = np.nan
        cors[np.ix_(bad, DIGIT_CORS[d])] = np.nan
    # The wrist does not depend on q: middle_mcp is the chain base (fixed in {BH}).
    _, _, frames, _ = model_forward(calibration, np.zeros((1, len(JOINTS))))
    base_cors = frames[:, :, :3, 3]
    wrist = np.repeat(wrist_point(calibration, base_cors), len(q), axis=0)
    return HumanHand(tips, cors, wrist, q, valid)


def mano21(hand):
    """
    Return the MANO 21-keypoint layout: wrist, then per finger (thumb ... little) 4 points.

    Per finger the 4 points are its three CoRs and its tip (thumb: CMC, MCP, IP, tip; fingers
    MCP, PIP, DIP, tip), in {BH} (m).

    Parameters
    ----------
    hand : HumanHand
        N frames.

    Returns
    -------
    ndarray, shape (N, 21, 3)

    """
    out = np.empty((len(hand), 21, 3))
    out[:, 0] = hand.wrist
    for j, d in enumerate(DIGITS):
        out[:, 1 + 4 * j:4 + 4 * j] = hand.cors[:, DIGIT_CORS[d]]
        out[:, 4 + 4 * j] = hand.tips[:, j]
    return out


#: Joints moved by :func:`synthetic_pinch` (the rest stay at S1).
PINCH_JOINTS = ('thumb_cmc_abd', 'thumb_cmc_flex', 'thumb_mcp_abd', 'thumb_mcp_flex',
                'thumb_ip_flex', 'index_mcp_flex', 'index_pip_flex', 'index_dip_flex')
#: A natural half-closed pose the pinch solution is pulled toward (rad, PINCH_JOINTS order).
_PINCH_PRIOR = np.array([0.3, 0.6, 0.0, 0.4, 0.3, 0.6, 0.6, 0.3])


def pinch_posture(calibration, gap=0.0, finger='index'):
    """
    Return human joint angles of a thumb-to-``finger`` pinch (a *synthetic* posture).

    The simulator has no pinch task, so the posture is synthesised by optimising the human
    model itself (``pipeline.model_forward``, scipy least squares): the thumb and finger tips
    ``gap`` apart along the line joining them, near a natural half-closed pose, within
    +-1.5 rad. It is a test and demo motion, not measured human data.

    Returns
    -------
    ndarray, shape (26,)
        rad, ``JOINTS`` order.

    """
    from scipy.optimize import least_squares
    names = [n.replace('index', finger) for n in PINCH_JOINTS]
    idx = np.array([JOINTS.index(n) for n in names])
    fi = DIGITS.index(finger)

    def residual(x):
        q = np.zeros(len(JOINTS))
        q[idx] = x
        _, tips, _, _ = model_forward(calibration, q)
        d = tips[0, fi] - tips[0, 0]
        n = np.linalg.norm(d)
        return np.concatenate([d - gap * d / max(n, 1e-9), 0.01 * (x - _PINCH_PRIOR)])

    sol = least_squares(residual, _PINCH_PRIOR, bounds=(-1.5, 1.5))
    q = np.zeros(len(JOINTS))
    q[idx] = sol.x
    return q


def synthetic_pinch(calibration, rate=100.0, cycles=2, period=2.0, finger='index'):
    """
    Return a synthetic pinch motion: open (S1) -> pinch -> hold -> open, ``cycles`` times.

    Each cycle (``period`` s) is 40 % closing (smooth), 20 % holding the pinch (tips
    touching), 40 % opening, interpolating the joint angles between S1 and
    :func:`pinch_posture`.

    Returns
    -------
    ndarray, shape (N, 26)
        rad, ``JOINTS`` order.

    """
    q_pinch = pinch_posture(calibration, 0.0, finger)
    t = np.arange(int(round(cycles * period * rate)) + 1) / rate
    phase = (t % period) / period
    closing = np.clip(phase / 0.4, 0.0, 1.0)
    opening = np.clip((phase - 0.6) / 0.4, 0.0, 1.0)
    a = closing - opening
    a = a * a * (3.0 - 2.0 * a)
    return a[:, None] * q_pinch[None, :]


__all__ = ['DIGIT_CORS', 'DIGIT_JOINTS', 'digit_validity', 'human_from_q', 'HumanHand',
           'mano21', 'pinch_posture', 'PINCH_JOINTS', 'synthetic_pinch', 'wrist_point']
