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

Two implementations: the compiled kernel (``kinematics.refine_kernel``, numba, the default
where ``compiled.kernel_available()``), and the numpy code here (``fit_frames`` on
``kinematics.hand_model``), the readable reference and the fallback. They agree to 1e-9
(``test/test_refine_kernel.py``). ``Refiner(calibration, kernel=...)`` chooses.
"""

from dataclasses import dataclass
from typing import Dict, NamedTuple

from hand_kinematics.compiled import choose_kernel
from hand_kinematics.kinematics import refine_kernel
from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.frames import SIDE_REFLECTION
from hand_kinematics.kinematics.hand_model import (
    DigitGeometry, FrameNormal, HandEvaluation, HandModel)
from hand_kinematics.model.names import DIGITS
import numpy as np

#: Most Gauss-Newton steps per frame (frames stop earlier once converged; docs/method.md).
DEFAULT_ITERATIONS = 10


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
        out[digit] = DigitGeometry(
            np.asarray(dc.skeletal_base, dtype=float), np.asarray(dc.bone_lengths, dtype=float),
            offsets, np.asarray(dc.marker_offsets, dtype=float),
            None if not dc.tilted else np.asarray(dc.axis_tilts, dtype=float),
            dc.tilt_reference())
    return out


def cluster_template(calibration) -> np.ndarray:
    """Return BH0, BHx, BHy of the calibration's palm template in normalised {BH}, (3, 3)."""
    real = np.asarray(calibration.palm_template, dtype=float)[:3]
    return real @ SIDE_REFLECTION[calibration.side]


class Refined(NamedTuple):
    """
    What :meth:`Refiner.refine` returns: refined frames, relative to the corrected {BH}.

    Attributes
    ----------
    q : ndarray, shape (N, 26)
        Joint angles (rad), ``JOINTS`` order; NaN for the digits left out.
    cors : ndarray, shape (N, 15, 3)
        CoRs (m) in the normalised corrected {BH}.
    cor2bh : ndarray, shape (N, 15, 4, 4)
        Joint frames in the real corrected {BH}.
    markers_hat : ndarray, shape (N, 25, 3)
        Model markers (m) in the normalised corrected {BH}.
    skeletal_d : ndarray, shape (N, 26)
        Skeletal D-H offsets d (m) of the one-DoF joints (0 elsewhere).
    bh2w : ndarray, shape (N, 4, 4)
        The corrected {BH} in {W}.
    X : ndarray, shape (N, 25, 3)
        The measured markers (m) in the normalised corrected {BH}.

    """

    q: np.ndarray
    cors: np.ndarray
    cor2bh: np.ndarray
    markers_hat: np.ndarray
    skeletal_d: np.ndarray
    bh2w: np.ndarray
    X: np.ndarray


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
               iterations: int = DEFAULT_ITERATIONS, damping: float = 1e-3,
               tolerance: float = 1e-6) -> FrameFit:
    """
    Refine frames: damped Gauss-Newton steps per frame, from the given start, to convergence.

    Each frame iterates until its step no longer lowers its cost by more than ``tolerance``
    (relative) or ``iterations`` steps were taken; the frames still iterating are the only
    ones computed. A step that does not lower a frame's cost is not taken, and that frame's
    damping grows tenfold (Levenberg-Marquardt). Most frames converge in one or two steps;
    a frame whose closed form landed far off (noise near a degenerate circle intersection in
    a deeply flexed finger) takes a few more.

    Parameters
    ----------
    model : HandModel
        The calibrated model.
    measured : ndarray, shape (T, 25, 3)
        Markers in the closed form's normalised {BH} (m); NaN where missing.
    theta0 : ndarray, shape (T, 26)
        Start (raw D-H angles, rad), finite.
    iterations : int
        Most steps per frame.
    damping : float
        Initial Levenberg-Marquardt damping (relative to the normal matrix diagonal).
    tolerance : float
        Relative cost decrease below which a frame has converged.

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
    w = observed.astype(float)

    def evaluate(rows, theta, E_R, E_t):
        ev = model.evaluate(theta, E_R, E_t, rows)
        r = np.where(observed[rows, :, None], ev.markers - Xz[rows], 0.0)
        return ev, r, (r * r).sum(axis=(1, 2))

    everything = np.arange(T)
    ev, r, cost = evaluate(everything, theta, E_R, E_t)
    lam = np.full(T, damping)
    active = everything
    # The active frames' current evaluation, and whether ``ev`` still is every frame's.
    ev_a, r_a, cost_a = ev, r, cost
    current = True
    for _ in range(iterations):
        if not len(active):
            break
        normal = FrameNormal(model, model.jacobian(ev_a), r_a, w[active])
        du = normal.step(lam[active])
        trial = HandModel.step(theta[active], E_R[active], E_t[active], du, model.slots)
        new_ev, new_r, new_cost = evaluate(active, *trial)
        better = new_cost <= cost_a
        # Converged when a step changes the cost by less than the tolerance either way (at
        # the optimum a step may come out a rounding error worse; that is converged too).
        converged = np.abs(cost_a - new_cost) <= tolerance * cost_a + 1e-30
        take = active[better]
        theta[take], E_R[take], E_t[take] = (trial[0][better], trial[1][better],
                                             trial[2][better])
        cost[take] = new_cost[better]
        lam[active] = np.where(better, np.maximum(lam[active] * 0.1, 1e-9),
                               lam[active] * 10.0)
        keep = ~converged & (lam[active] < 1e6)
        if len(active) == T and better.all():
            ev, current = new_ev, True          # every frame moved: its evaluation is current
        elif better.any():
            current = False
        if keep.all() and better.all():
            active_next = active
            ev_a, r_a, cost_a = new_ev, new_r, new_cost
        else:
            active_next = active[keep]
            if len(active_next):
                ev_a, r_a, cost_a = evaluate(active_next, theta[active_next],
                                             E_R[active_next], E_t[active_next])
        active = active_next
    if not current:
        ev = model.evaluate(theta, E_R, E_t)
    return FrameFit(theta, ev, cost)


class Refiner:
    """
    The refinement step of ``pipeline.HandPipeline``: closed-form results in, fitted out.

    The calibration's constants are computed once here; with the compiled kernel it is also
    compiled (or loaded from numba's cache) here (``warm_up``), not on the first frame.

    Parameters
    ----------
    calibration : Calibration
        The identified model.
    kernel : {'auto', 'numba', 'numpy'}
        ``'numba'``: the compiled kernel (``kinematics.refine_kernel``); ``'numpy'``: the
        numpy reference (``fit_frames``); ``'auto'`` (default): the kernel where
        ``compiled.kernel_available()``, else numpy. Both give the same results (1e-9).

    Attributes
    ----------
    kernel : str
        The implementation in use: ``'numba'`` or ``'numpy'``.

    Raises
    ------
    ValueError
        If ``kernel`` is not one of ``compiled.KERNELS``.
    RuntimeError
        If ``kernel='numba'`` and the compiled kernel cannot be used (the reason is named).

    """

    def __init__(self, calibration, kernel: str = 'auto'):
        from hand_kinematics.pipeline import DIGIT_INDEX
        self.kernel = choose_kernel(kernel)
        self.calibration = calibration
        self.side = calibration.side
        self.refl = SIDE_REFLECTION[calibration.side]
        self.theta_offset = np.concatenate(
            [np.asarray(calibration.digits[d].skeletal_theta_offset, dtype=float)
             for d in DIGITS])
        self.locked = {d: calibration.locked_rows(d) for d in DIGITS}
        self.cluster = cluster_template(calibration)
        self.constant_d = all(len(c) == 1 or not np.any(c[:-1])
                              for d in DIGITS for c in calibration.digits[d].d_poly)
        self.model = HandModel(geometries_from_calibration(calibration), self.cluster,
                               self.locked)
        # Per digit: (digit column in DIGITS, joint slice, [(chain point, CoR slot)], rows).
        self.index = [(c, DIGIT_INDEX[d]) for c, d in enumerate(DIGITS)]
        self._constants = None
        if self.kernel == 'numba':
            self._constants = refine_kernel.kernel_constants(
                self.model, self.theta_offset, self.refl,
                {d: DIGIT_INDEX[d].cor_slots for d in DIGITS},
                None if self.constant_d else
                {d: [np.asarray(c, dtype=float) for c in calibration.digits[d].d_poly]
                 for d in DIGITS})
            self.warm_up()

    def warm_up(self) -> None:
        """
        Compile the kernel (or load it from numba's cache) before the first frame.

        Called by the constructor; a no-op with the numpy reference. The first call in a
        process compiles or loads (seconds or tens of milliseconds); later ones are
        microseconds.
        """
        if self._constants is not None:
            refine_kernel.warm_up(self._constants)

    def model_markers(self, theta):
        """
        Return the model markers X-hat (N, 25, 3) in normalised {BH} of raw angles theta.

        The validation path of a calibration with tilted joint axes. NaN angles give NaN.
        By the compiled kernel when this refiner uses it (same values to 1e-12).
        """
        if self._constants is not None:
            return refine_kernel.model_markers(self._constants, theta)
        n = len(theta)
        eye = np.broadcast_to(np.eye(3), (n, 3, 3))
        return self.model.evaluate(theta, eye, np.zeros((n, 3))).local

    def refine(self, X, q, digit_valid, bh2w, steps) -> Refined:
        """
        Refine closed-form frames.

        Parameters
        ----------
        X : ndarray, shape (N, 25, 3)
            Markers in the closed form's normalised {BH} (m).
        q : ndarray, shape (N, 26)
            Closed-form joint angles (rad); NaN for invalid digits.
        digit_valid : ndarray of bool, shape (N, 5)
            Digits the closed form found valid (all their markers present).
        bh2w : ndarray, shape (N, 4, 4)
            The closed form's {BH} in {W}.
        steps : int
            Gauss-Newton steps.

        Returns
        -------
        Refined
            Every output relative to the corrected {BH} (markers and CoRs in normalised
            {BH}, cor2bh in the real corrected {BH}).

        """
        if self._constants is not None:
            out = refine_kernel.refine_frames(self._constants, X, q, digit_valid, bh2w, steps)
            return Refined(*out[:7])
        return self.refine_reference(X, q, digit_valid, bh2w, steps)

    def refine_reference(self, X, q, digit_valid, bh2w, steps) -> Refined:
        """``refine`` by the numpy reference (``fit_frames``), whatever ``kernel`` is."""
        from hand_kinematics.model.names import CORS, JOINTS, LANDMARKS
        n = len(q)
        theta0 = q + self.theta_offset
        theta0 = np.where(np.isfinite(theta0), theta0, self.theta_offset)
        model = self.model
        if not self.constant_d:
            model = HandModel(geometries_from_calibration(self.calibration, q),
                              self.cluster, self.locked)
        measured = X.copy()
        for c, idx in self.index:
            rows = ~digit_valid[:, c]
            if rows.any():
                for i in idx.marker_idx:
                    if i >= 0:
                        measured[rows, i] = np.nan
        fit = fit_frames(model, measured, theta0, steps)
        ev = fit.evaluation
        q_out = fit.theta - self.theta_offset
        cors = np.full((n, len(CORS), 3), np.nan)
        cor_frames = np.full((n, len(CORS), 4, 4), np.nan)
        skel_d = np.zeros((n, len(JOINTS)))
        hat = np.full((n, len(LANDMARKS), 3), np.nan)
        # Everything in the corrected {BH}: the local model (before E).
        for c, idx in self.index:
            pose = ev.poses[DIGITS[c]]
            bad = ~digit_valid[:, c]
            q_out[bad, idx.joint_slice] = np.nan
            for point, slot in enumerate(idx.cor_slots):
                if slot < 0:
                    continue
                cors[:, slot] = pose.points[:, point]
                R = self.refl @ pose.joint_R[:, point] @ self.refl
                cor_frames[:, slot, :3, :3] = R
                cor_frames[:, slot, :3, 3] = pose.points[:, point] @ self.refl
                cor_frames[:, slot, 3] = (0.0, 0.0, 0.0, 1.0)
                cors[bad, slot] = np.nan
                cor_frames[bad, slot] = np.nan
            for point, i in enumerate(idx.marker_idx):
                if i >= 0:
                    hat[:, i] = pose.markers[:, point]
                    hat[bad, i] = np.nan
            geometry = model.geometries[DIGITS[c]]
            d = np.broadcast_to(geometry.offsets, (n, len(geometry.lengths)))
            row = idx.joint_slice.start
            for g, dof in enumerate(LAYOUTS[DIGITS[c]].dofs):
                row += dof
                if dof == 1:
                    skel_d[:, row - 1] = np.where(bad, 0.0, d[:, g])
        # The corrected {BH}: bh2w . E (E mapped to real {BH} coordinates).
        E = np.zeros((n, 4, 4))
        E[:, :3, :3] = self.refl @ ev.E_R @ self.refl
        E[:, :3, 3] = ev.E_t @ self.refl
        E[:, 3, 3] = 1.0
        bh2w_new = bh2w @ E
        # The measured markers in the corrected {BH}: E^-1 (X).
        X_new = (X - ev.E_t[:, None]) @ ev.E_R
        return Refined(q_out, cors, cor_frames, hat, skel_d, bh2w_new, X_new)
