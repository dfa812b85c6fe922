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
Smoothing of the human input for teleoperation: a One-Euro filter on the joint angles.

The One-Euro filter (Casiez, Roussel, Vogel, CHI 2012) is a first-order low-pass filter
whose cut-off frequency rises with the signal's speed: slow motion (a held hand, whose noise
would make the robot jitter) is smoothed hard, fast motion follows with little lag. Per
signal component, with the sample interval ``dt`` (s)::

    dx     = lowpass((x - x_prev) / dt, cutoff = d_cutoff)
    cutoff = min_cutoff + beta |dx|
    x_hat  = lowpass(x, cutoff),          lowpass: y += a (x - y), a = 1 / (1 + 1 / (2 pi f dt))

It filters the 26 human joint angles (rad, ``JOINTS`` order); the keypoints the task-space
retargeter follows are rebuilt from the filtered angles through the subject's calibrated
model (:func:`keypoints.human_from_q`), so tips, CoRs and angles stay consistent. A joint
that becomes unknown (NaN) passes NaN and restarts unfiltered when it is known again.

**Decision: off for analysis, on for teleoperation.** ``hand_kinematics_node`` never filters
(its joint angles are measurements, and a filter's lag would bias every analysis); the
retargeting configurations carry a ``smoothing`` entry, on by default (``SMOOTHING_DEFAULTS``),
because a robot following mocap noise at 100 Hz chatters. ``smoothing: null`` turns it off.
The lag it adds is measured by ``benchmarks/bench_retargeting.py`` (ms at a 100 Hz input):
with the defaults (min_cutoff 1 Hz, beta 5 Hz/(rad/s)) 13 ms on the simulated D2 + D3
grasps, while a held hand's 0.5 deg jitter drops to 0.12 deg (of the settings tried, 2 Hz and
0.5 lagged 36 ms, 1 Hz and 2 lagged 22 ms, at about the same jitter).
"""

from dataclasses import dataclass
import math
from typing import Optional

from hand_kinematics.model.names import JOINTS
from hand_kinematics.retargeting.keypoints import human_from_q, HumanHand
import numpy as np

__all__ = ['HumanSmoother', 'OneEuroFilter', 'OneEuroSettings', 'SMOOTHING_DEFAULTS']


@dataclass(frozen=True)
class OneEuroSettings:
    """
    Parameters of a One-Euro filter (see the module docstring).

    Attributes
    ----------
    min_cutoff : float
        Cut-off frequency (Hz) of a still signal, > 0: lower = smoother and more lag.
    beta : float
        Cut-off increase per unit of speed (Hz per rad/s), >= 0: higher = less lag in fast
        motion.
    d_cutoff : float
        Cut-off frequency (Hz) of the speed estimate, > 0.

    """

    min_cutoff: float = 1.0
    beta: float = 5.0
    d_cutoff: float = 1.0

    def __post_init__(self) -> None:
        """Validate the parameters (ValueError naming the bad one)."""
        for name in ('min_cutoff', 'beta', 'd_cutoff'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'smoothing.{name} must be a finite number, got {value!r}')
        if self.min_cutoff <= 0:
            raise ValueError(f'smoothing.min_cutoff must be > 0 Hz, got {self.min_cutoff!r}')
        if self.d_cutoff <= 0:
            raise ValueError(f'smoothing.d_cutoff must be > 0 Hz, got {self.d_cutoff!r}')
        if self.beta < 0:
            raise ValueError(f'smoothing.beta must be >= 0 Hz/(rad/s), got {self.beta!r}')


#: The default of the retargeting configurations (on, for teleoperation).
SMOOTHING_DEFAULTS = OneEuroSettings()


def _alpha(cutoff: np.ndarray, dt: float) -> np.ndarray:
    """Return the smoothing factor of a first-order low-pass at ``cutoff`` (Hz), step dt (s)."""
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * cutoff * dt))


class OneEuroFilter:
    """
    A One-Euro filter of a fixed-size signal, each component on its own.

    Parameters
    ----------
    settings : OneEuroSettings
    size : int
        Components of the signal.

    """

    def __init__(self, settings: OneEuroSettings, size: int) -> None:
        self.settings = settings
        self._x = np.full(size, np.nan)    # filtered value (NaN: not started)
        self._dx = np.zeros(size)          # filtered speed
        self._t: Optional[float] = None

    def reset(self) -> None:
        """Forget the state: the next sample passes unfiltered."""
        self._x[:] = np.nan
        self._dx[:] = 0.0
        self._t = None

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        """
        Filter one sample.

        Parameters
        ----------
        x : ndarray, shape (size,)
            The sample; NaN components pass NaN and restart later.
        t : float
            Its time (s). A time not after the previous one restarts the filter.

        Returns
        -------
        ndarray, shape (size,)

        """
        x = np.asarray(x, dtype=float)
        s = self.settings
        if self._t is None or not t > self._t:
            self.reset()
            dt = None
        else:
            dt = t - self._t
        self._t = t
        known = np.isfinite(x)
        started = known & np.isfinite(self._x)
        out = np.where(known, x, np.nan)
        if dt is not None and started.any():
            prev = self._x[started]
            speed = (x[started] - prev) / dt
            dx = self._dx[started] + _alpha(s.d_cutoff, dt) * (speed - self._dx[started])
            cutoff = s.min_cutoff + s.beta * np.abs(dx)
            out[started] = prev + _alpha(cutoff, dt) * (x[started] - prev)
            self._dx[started] = dx
        fresh = known & ~started
        self._dx[fresh | ~known] = 0.0
        self._x = out.copy()
        return out


class HumanSmoother:
    """
    Smooth a stream of human joint angles and rebuild the keypoints from them.

    Parameters
    ----------
    calibration : hand_kinematics.calibration.Calibration
        The subject (its model rebuilds tips and CoRs from the filtered angles).
    settings : OneEuroSettings or None
        None: no filtering (the keypoints are still built from the angles).

    """

    def __init__(self, calibration, settings: Optional[OneEuroSettings]) -> None:
        self.calibration = calibration
        self.settings = settings
        self._filter = None if settings is None else OneEuroFilter(settings, len(JOINTS))

    def reset(self) -> None:
        """Forget the filter state."""
        if self._filter is not None:
            self._filter.reset()

    def __call__(self, q: np.ndarray, t: float) -> HumanHand:
        """
        Return the one-frame HumanHand of joint angles ``q`` (26,) (rad) at time ``t`` (s).

        NaN joints stay unknown (their digit is invalid).
        """
        q = np.asarray(q, dtype=float).reshape(len(JOINTS))
        if self._filter is not None:
            q = self._filter(q, float(t))
        return human_from_q(self.calibration, q)

    def smooth(self, q: np.ndarray, times: np.ndarray) -> HumanHand:
        """
        Return the HumanHand of N frames, filtered in turn.

        Parameters
        ----------
        q : ndarray, shape (N, 26)
            Joint angles (rad).
        times : ndarray, shape (N,)
            Their times (s), increasing.

        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        times = np.asarray(times, dtype=float).reshape(-1)
        if len(times) != len(q):
            raise ValueError(f'times: {len(times)} values for {len(q)} frames of q')
        if self._filter is None:
            return human_from_q(self.calibration, q)
        out = np.array([self._filter(row, t) for row, t in zip(q, times)])
        return human_from_q(self.calibration, out)
