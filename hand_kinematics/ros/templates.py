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
Pre-serialised CDR templates of the messages the node publishes for every marker frame.

Every frame the node publishes a ``tf2_msgs/TFMessage`` and a ``sensor_msgs/JointState``
whose shape (frame names, joint names, element counts) repeats from frame to frame. Building
16 ``TransformStamped`` objects and letting rclpy serialise them costs about 0.5 ms; patching
the stamps and numbers of a byte template costs a few µs. rclpy's ``Publisher.publish``
accepts ``bytes`` (a serialised message) and hands them to the rmw layer unchanged, so the
subscribers receive exactly the same message.

A template is made from ONE prototype message serialised by rclpy itself (so the
encapsulation header and every string and padding byte are what the rmw layer produces); the
offsets of the variable fields are then computed from the XCDR1 layout (every primitive
aligned to its size relative to the end of the 4-byte encapsulation header) and checked
against sentinel values of the prototype, so a layout mismatch fails loudly when the template
is made, never silently at publish time.
"""

from typing import Any, Callable, Dict, Hashable, Sequence, Tuple

from geometry_msgs.msg import TransformStamped
import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

__all__ = ['JointStateTemplate', 'TemplateCache', 'TFMessageTemplate']

#: Byte order of the second encapsulation byte (XCDR1: 0 big endian, 1 little endian).
_BYTE_ORDERS = {0: '>', 1: '<'}
_HEADER_SIZE = 4
#: Prototype stamp: distinctive values that the layout check reads back.
_SENTINEL_SEC = 0x1357_9BDF
_SENTINEL_NANOSEC = 0x2468_ACE0


class _Layout:
    """
    Walk of an XCDR1 body: offsets of the fields written, and every padding byte skipped.

    Alignment is relative to the end of the 4-byte encapsulation header; an empty sequence
    is not aligned after its count.
    """

    def __init__(self):
        self.off = _HEADER_SIZE
        self.padding = []

    def align(self, size):
        new = self.off + (-(self.off - _HEADER_SIZE) % size)
        self.padding.extend(range(self.off, new))
        self.off = new

    def u32(self):
        """Return the offset of a uint32/int32 field and step over it."""
        self.align(4)
        at = self.off
        self.off += 4
        return at

    def string(self, text):
        """Step over a CDR string: uint32 length (NUL included), the bytes, the NUL."""
        self.u32()
        self.off += len(text.encode('utf-8')) + 1

    def doubles(self, n, counted=True):
        """Return the offsets of ``n`` float64 (a sequence if ``counted``) and step over them."""
        if counted:
            self.u32()
        if n:
            self.align(8)
        at = self.off + 8 * np.arange(n, dtype=np.int64)
        self.off += 8 * n
        return at


class _Template:
    """
    A serialised prototype with int32/uint32/float64 views for patching it in place.

    Parameters
    ----------
    data : bytes
        The serialised prototype.
    layout : _Layout
        Its walk: the padding bytes, and the end of the body. rclpy's serialiser leaves
        padding uninitialised and may return a few bytes more than it wrote (its size
        estimate aligns empty float64 sequences); both are zeroed here.
    stamp_offsets : sequence of int
        Byte offsets of every ``header.stamp.sec`` (int32, then ``nanosec``, uint32).
    double_offsets : ndarray of int
        Byte offsets of the float64 fields that ``fill`` writes, in its order.
    sentinels : ndarray of float
        The prototype's values of those fields (checked).

    """

    def __init__(self, data, layout, stamp_offsets, double_offsets, sentinels):
        if not layout.off <= len(data) < layout.off + 16:
            raise ValueError(f'{layout.off} bytes computed, {len(data)} serialised')
        self._data = bytearray(data)
        order = _BYTE_ORDERS.get(self._data[1]) if self._data[0] == 0 else None
        if order is None:
            raise ValueError(f'unsupported encapsulation {bytes(self._data[:2]).hex()}')
        slack = layout.padding + list(range(layout.off, len(data)))
        for i in slack:
            self._data[i] = 0
        #: Byte offsets of the padding and trailing bytes (zero in every message made here).
        self.padding = np.array(slack, dtype=np.int64)
        body = len(self._data) - _HEADER_SIZE
        self._sec = np.ndarray((body // 4,), dtype=order + 'i4', buffer=self._data,
                               offset=_HEADER_SIZE)
        self._nanosec = np.ndarray((body // 4,), dtype=order + 'u4', buffer=self._data,
                                   offset=_HEADER_SIZE)
        self._doubles = np.ndarray((body // 8,), dtype=order + 'f8', buffer=self._data,
                                   offset=_HEADER_SIZE)
        stamps = np.asarray(stamp_offsets, dtype=np.int64) - _HEADER_SIZE
        offsets = np.asarray(double_offsets, dtype=np.int64).ravel() - _HEADER_SIZE
        if (stamps % 4).any() or (offsets % 8).any():
            raise ValueError('misaligned template offsets')
        self._stamps = stamps // 4
        self._nanosecs = self._stamps + 1
        self._index = offsets // 8
        if not ((self._sec[self._stamps] == _SENTINEL_SEC).all()
                and (self._nanosec[self._stamps + 1] == _SENTINEL_NANOSEC).all()
                and np.array_equal(self._doubles[self._index],
                                   np.asarray(sentinels, dtype=float).ravel())):
            raise ValueError('the serialised prototype does not have the expected CDR layout')

    def _fill(self, sec, nanosec, values):
        self._sec[self._stamps] = sec
        self._nanosec[self._nanosecs] = nanosec
        self._doubles[self._index] = np.asarray(values, dtype=float).ravel()
        return bytes(self._data)


class TFMessageTemplate(_Template):
    """
    ``tf2_msgs/TFMessage`` of fixed (parent, child) frame pairs, all with one stamp.

    Parameters
    ----------
    frames : sequence of (str, str)
        ``(header.frame_id, child_frame_id)`` of every transform, in message order (at
        least one).

    Raises
    ------
    ValueError
        If ``frames`` is empty, or the serialised prototype does not have the expected
        layout.

    """

    def __init__(self, frames: Sequence[Tuple[str, str]]) -> None:
        frames = tuple((str(parent), str(child)) for parent, child in frames)
        n = len(frames)
        if not n:
            raise ValueError('a TFMessage template needs at least one transform')
        sentinels = (np.arange(n * 7, dtype=float).reshape(n, 7) + 1.0) * 0.1234567
        msg = TFMessage()
        for (parent, child), values in zip(frames, sentinels):
            t = TransformStamped()
            t.header.stamp.sec = _SENTINEL_SEC
            t.header.stamp.nanosec = _SENTINEL_NANOSEC
            t.header.frame_id = parent
            t.child_frame_id = child
            tr, rot = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w = (float(v) for v in values)
            msg.transforms.append(t)
        layout = _Layout()
        layout.u32()  # transforms count
        stamps, poses = [], []
        for parent, child in frames:
            stamps.append(layout.u32())
            layout.u32()
            layout.string(parent)
            layout.string(child)
            poses.append(layout.doubles(7, counted=False))
        #: The (parent, child) frame pairs.
        self.frames = frames
        super().__init__(serialize_message(msg), layout, stamps, poses, sentinels)

    def fill(self, sec: int, nanosec: int, poses: np.ndarray) -> bytes:
        """
        Return the serialised message with the given stamp and poses.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp`` of every transform.
        poses : ndarray, shape (N, 7)
            Translation x, y, z then rotation x, y, z, w of every transform.

        Returns
        -------
        bytes

        """
        return self._fill(sec, nanosec, poses)


class JointStateTemplate(_Template):
    """
    ``sensor_msgs/JointState`` of fixed joint names: empty frame id, velocities and efforts.

    Parameters
    ----------
    names : sequence of str
        ``name`` (the positions follow it, one per name).

    """

    def __init__(self, names: Sequence[str]) -> None:
        names = tuple(str(name) for name in names)
        n = len(names)
        sentinels = (np.arange(n, dtype=float) + 1.0) * 0.7654321
        msg = JointState()
        msg.header.stamp.sec = _SENTINEL_SEC
        msg.header.stamp.nanosec = _SENTINEL_NANOSEC
        msg.name = list(names)
        msg.position = sentinels.tolist()
        layout = _Layout()
        stamp = layout.u32()
        layout.u32()
        layout.string('')  # header.frame_id
        layout.u32()  # name count
        for name in names:
            layout.string(name)
        positions = layout.doubles(n)
        layout.doubles(0)  # velocity
        layout.doubles(0)  # effort
        #: The joint names.
        self.names = names
        super().__init__(serialize_message(msg), layout, [stamp], positions, sentinels)

    def fill(self, sec: int, nanosec: int, positions: np.ndarray) -> bytes:
        """
        Return the serialised message with the given stamp and positions.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp``.
        positions : ndarray, shape (N,)
            One position per name.

        Returns
        -------
        bytes

        """
        return self._fill(sec, nanosec, positions)


class TemplateCache:
    """
    Templates by key (e.g. the valid-digit mask), made on first use; bounded.

    Parameters
    ----------
    factory : callable
        ``factory(key)`` returns the template of ``key``.
    max_size : int
        When more keys than this have been seen, the cache is emptied (a source that keeps
        changing shape must not grow it forever).

    """

    def __init__(self, factory: Callable[[Hashable], Any], max_size: int = 256) -> None:
        self._factory = factory
        self._max_size = max_size
        self._templates: Dict[Hashable, Any] = {}

    def __call__(self, key: Hashable) -> Any:
        """Return the template of ``key``."""
        try:
            return self._templates[key]
        except KeyError:
            pass
        template = self._factory(key)
        if len(self._templates) >= self._max_size:
            self._templates.clear()
        self._templates[key] = template
        return template

    def __len__(self) -> int:
        """Return the number of cached templates."""
        return len(self._templates)
