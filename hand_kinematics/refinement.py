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
An optimal estimate under noise: per-frame Gauss-Newton on the marker residual.

Units: metres and radians; coordinates are right-hand-normalised {BH}.

The closed form (the paper's method) uses every marker once, in a fixed order: {BH} from the
palm markers, each CoR from two circles. Under noise it is not the best estimate the model
allows. This refinement starts from the closed form and takes a few damped Gauss-Newton
(Levenberg-Marquardt) steps per frame on ``sum ||E . X-hat(theta) - X||^2`` over every
modelled marker (``kinematics.hand_model``): the raw joint angles theta of the free rows and a
small rigid correction E of the frame's {BH}. With i.i.d. Gaussian marker noise its converged
value is the maximum-likelihood estimate of the calibrated model.

When refinement is on, ``||X - X-hat||`` is a *fitted* residual, not the paper's independent
validation: it is small by construction. The closed form and its validation X-hat stay
available (``HandPipeline(..., refine=0)``).

A calibration whose ``d_k(q_k)`` is a polynomial (older files, ``identify_dynamic``) has d
evaluated at the closed-form q and held there during the steps.
"""

from dataclasses import dataclass
from typing import Dict

from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.frames import SIDE_REFLECTION
from hand_kinematics.kinematics.hand_model import DigitGeometry, HandEvaluation, HandModel
from hand_kinematics.model.names import DIGITS
import numpy as np

#: Default number of Gauss-Newton steps per frame (see docs/method.md for the measurement).
DEFAULT_ITERATIONS = 3


def _poly(coeffs, x):
    out = np.zeros_like(x)
    for c in coeffs:
        out = out * x + c
    return out


def geometries_from_calibration(calibration, q=None) -> Dict[str, DigitGeometry]:
    """
    Return ``{digit: DigitGeometry}`` of a calibration.

    Parameters
    ----------
    calibration : Calibration
        The identified model.
    q : ndarray, shape (N, 26), optional
        Joint angles (rad) at which a non-constant ``d_k(q_k)`` is evaluated (per frame);
        without it, such a polynomial is evaluated at q = 0.

    """
    out = {}
    for digit in DIGITS:
        dc = calibration.digits[digit]
        layout = LAYOUTS[digit]
        n = len(layout.dofs)
        constant = all(len(c) == 1 or not np.any(c[:-1]) for c in dc.d_poly)
        if constant or q is None:
            offsets = np.array([c[-1] for c in dc.d_poly], dtype=float)
        else:
            start = sum(len(LAYOUTS[d].names) for d in DIGITS[:DIGITS.index(digit)])
            offsets = np.zeros((len(q), n))
            row = 0
            for g, dof in enumerate(layout.dofs):
                row += dof
                if dof == 1:
                    offsets[:, g] = _poly(dc.d_poly[g], np.nan_to_num(q[:, start + row - 1]))
        offsets = np.where(np.asarray(layout.dofs) == 1, offsets, 0.0)
        out[digit] = DigitGeometry(np.asarray(dc.skeletal_base, dtype=float),
                                   np.asarray(dc.bone_lengths, dtype=float), offsets,
                                   np.asarray(dc.marker_offsets, dtype=float))
    return out


def cluster_template(calibration) -> np.ndarray:
    """Return BH0, BHx, BHy of the calibration's palm template in normalised {BH}, (3, 3)."""
    real = np.asarray(calibration.palm_template, dtype=float)[:3]
    return real @ SIDE_REFLECTION[calibration.side]


@dataclass
class FrameFit:
    """
    Refined frames.

    Attributes
    ----------
    theta : ndarray, shape (T, 26)
        Raw D-H angles (rad).
    evaluation : HandEvaluation
        The model at the solution (corrected {BH}).
    cost : ndarray, shape (T,)
        Final sum of squared marker residuals per frame (m^2).

    """

    theta: np.ndarray
    evaluation: HandEvaluation
    cost: np.ndarray


def fit_frames(model: HandModel, measured: np.ndarray, theta0: np.ndarray,
               iterations: int = DEFAULT_ITERATIONS, damping: float = 1e-3) -> FrameFit:
    """
    Refine frames: damped Gauss-Newton steps per frame, from the given start.

    Parameters
    ----------
    model : HandModel
        The calibrated model.
    measured : ndarray, shape (T, 25, 3)
        Markers in the closed form's normalised {BH} (m); NaN where missing.
    theta0 : ndarray, shape (T, 26)
        Start (raw D-H angles, rad), finite.
    iterations : int
        Steps per frame. A step that does not lower a frame's cost is not taken, and that
        frame's damping grows tenfold (Levenberg-Marquardt).
    damping : float
        Initial Levenberg-Marquardt damping (relative to the normal matrix diagonal).

    Returns
    -------
    FrameFit

    """
    X = np.asarray(measured, dtype=float)
    T = X.shape[0]
    observed = np.isfinite(X).all(axis=-1) & model.modelled[None]
    Xz = np.where(observed[..., None], X, 0.0)
    theta = np.array(theta0, dtype=float)
    E_R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    E_t = np.zeros((T, 3))

    def evaluate(theta, E_R, E_t):
        ev = model.evaluate(theta, E_R, E_t)
        r = np.where(observed[..., None], ev.markers - Xz, 0.0)
        return ev, r, (r * r).sum(axis=(1, 2))

    ev, r, cost = evaluate(theta, E_R, E_t)
    lam = np.full(T, damping)
    U = model.size
    w = np.repeat(observed, 3, axis=1).astype(float)
    for _ in range(iterations):
        J = model.jacobian(ev).reshape(T, -1, U)
        Jw = J * w[..., None]
        A = Jw.swapaxes(1, 2) @ J
        g = (Jw.swapaxes(1, 2) @ r.reshape(T, -1, 1))[..., 0]
        diag = np.einsum('tuu->tu', A)
        A = A + (lam[:, None] * diag + 1e-12)[..., None] * np.eye(U)
        du = -np.linalg.solve(A, g[..., None])[..., 0]
        trial = HandModel.step(theta, E_R, E_t, du, model.slots)
        new_ev, new_r, new_cost = evaluate(*trial)
        better = new_cost <= cost
        theta = np.where(better[:, None], trial[0], theta)
        E_R = np.where(better[:, None, None], trial[1], E_R)
        E_t = np.where(better[:, None], trial[2], E_t)
        lam = np.where(better, np.maximum(lam * 0.1, 1e-9), lam * 10.0)
        if better.all():
            ev, r, cost = new_ev, new_r, new_cost
        else:
            ev, r, cost = evaluate(theta, E_R, E_t)
    return FrameFit(theta, ev, cost)
