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
The node's memory of marker frames: the recent ones (:class:`FrameBuffer`) and a recording.

Both are fixed-size or capped: the ring buffer is allocated once (:data:`BUFFER_FRAMES`
frames of 25 markers, 4.9 MB) and a :class:`Recording` stops growing after its
``max_seconds``. They are used by the executor thread only; what a worker thread needs is
copied out (:meth:`FrameBuffer.window`, :meth:`Recording.take`).
"""

import math
from typing import List, Optional

from hand_kinematics.model.names import LANDMARKS
import numpy as np

__all__ = ['BUFFER_FRAMES', 'FrameBuffer', 'Recording']

#: Frames of the ring buffer (10 s at 800 Hz).
BUFFER_FRAMES = 8192


class FrameBuffer:
    """
    Ring buffer of the most recent marker frames and their times.

    A frame is written in place into :meth:`next_slot` (the conversions fill it directly)
    and becomes part of the buffer only when :meth:`commit` is called; an uncommitted slot
    is simply overwritten by the next frame. The slot is a spare one (the array has
    ``capacity + 1`` slots), so a frame written and then refused never overwrites a kept one.

    Parameters
    ----------
    capacity : int
        Frames kept.
    n_markers : int
        Markers per frame.

    """

    def __init__(self, capacity: int = BUFFER_FRAMES, n_markers: int = len(LANDMARKS)) -> None:
        self._capacity = int(capacity)
        self._frames = np.full((self._capacity + 1, n_markers, 3), np.nan)
        self._times = np.full(self._capacity + 1, -np.inf)
        self._next = 0
        self._count = 0
        self._last_time = -math.inf

    def __len__(self) -> int:
        """Return the number of frames held."""
        return self._count

    @property
    def last_time(self) -> float:
        """Return the time (s) of the last committed frame (-inf if none)."""
        return self._last_time

    def next_slot(self) -> np.ndarray:
        """Return the (n_markers, 3) array the next frame is written into."""
        return self._frames[self._next]

    def commit(self, t: float) -> None:
        """Keep the frame written into :meth:`next_slot`, taken at time ``t`` (s)."""
        slot = self._next
        self._times[slot] = t
        self._last_time = t
        self._next = (slot + 1) % len(self._times)
        self._count = min(self._count + 1, self._capacity)

    def clear(self) -> None:
        """Forget every frame (the time of the last one too)."""
        self._count = 0
        self._last_time = -math.inf

    def window(self, seconds: float) -> np.ndarray:
        """
        Return a copy of the frames of the last ``seconds`` (s), oldest first.

        Returns
        -------
        ndarray, shape (M, n_markers, 3)
            The frames whose time is within ``seconds`` of the last one.

        """
        n = self._count
        if n == 0:
            return np.empty((0,) + self._frames.shape[1:])
        idx = (self._next - 1 - np.arange(n)) % len(self._times)
        times = self._times[idx]
        keep = idx[times >= times[0] - seconds]
        return self._frames[keep[::-1]].copy()


class Recording:
    """
    The frames of a dynamic trial, from ``~/start_recording`` to ``~/stop_recording``.

    Parameters
    ----------
    max_seconds : float
        Frames more than this (s) after the first one are not recorded (:attr:`truncated`).

    """

    def __init__(self, max_seconds: float) -> None:
        self.max_seconds = float(max_seconds)
        self.truncated = False
        self._frames: List[np.ndarray] = []
        self._start: Optional[float] = None

    def __len__(self) -> int:
        """Return the number of recorded frames."""
        return len(self._frames)

    def append(self, markers: np.ndarray, t: float) -> bool:
        """
        Record a copy of one frame taken at ``t`` (s).

        Returns
        -------
        bool
            True if this frame is the first one past ``max_seconds`` (not recorded: the
            caller says so once).

        """
        if self._start is None:
            self._start = t
        if t - self._start > self.max_seconds:
            first = not self.truncated
            self.truncated = True
            return first
        self._frames.append(markers.copy())
        return False

    def take(self) -> np.ndarray:
        """Return the recorded frames as one (N, n_markers, 3) array."""
        if not self._frames:
            return np.empty((0, len(LANDMARKS), 3))
        return np.stack(self._frames)
