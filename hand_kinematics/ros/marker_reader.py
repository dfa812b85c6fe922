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
Read marker labels and positions from a ``visualization_msgs/MarkerArray``.

Two readers return the same :class:`ParsedMarkers` record:

* :func:`parsed_from_msg` takes a message that rclpy has already deserialised;
* :func:`parse_marker_array` reads the CDR bytes that a raw subscription
  (``create_subscription(..., raw=True)``) delivers and extracts only what the kinematics
  needs (stamp, frame ids, ``ns``, ``text``, ``pose.position``). It is several times faster
  than ``rclpy.serialization.deserialize_message``, which builds a Python object for every
  field of every marker (about 1.9 ms for 25 markers);
* :class:`MarkerArrayReader` does the same with a layout cache: a mocap stream repeats the
  same markers (labels, frame ids, sequence lengths) every frame, so a buffer whose bytes
  equal the last fully parsed one everywhere except in the stamps, positions and
  orientations is read at the cached offsets (a few µs instead of a full walk).

The CDR layout follows ``visualization_msgs/msg/Marker.msg`` of ROS 2 Kilted (with
``texture``, ``uv_coordinates`` and ``mesh_file``), serialised as XCDR1 (plain CDR, the
encoding rmw_fastrtps uses): a 4-byte encapsulation header (``00 00`` big endian,
``00 01`` little endian, then two option bytes), then the body, in which every primitive is
aligned to its own size (at most 8) relative to the start of the body. Strings are a
``uint32`` length that counts a terminating NUL, then the bytes and the NUL; sequences are a
``uint32`` element count, then the elements.

Every marker is returned, whatever its ``action``; the record carries each marker's ``id``,
``action`` and stamp so that the conversions can honour DELETE and DELETEALL
(``conversions.markers_from_parsed``).

Limits (:data:`MAX_MESSAGE_BYTES`, :data:`MAX_MARKERS`, :data:`MAX_FRAME_ID_BYTES`): the
node refuses larger messages before parsing them, and :class:`MarkerArrayReader` caches the
layout of a buffer only up to ``max_cached_bytes``, so what the reader keeps between
messages is bounded (three arrays of the buffer's size) whatever a publisher sends.
"""

import struct
from typing import List, NamedTuple, Optional, Tuple, TYPE_CHECKING, Union

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from visualization_msgs.msg import MarkerArray

__all__ = ['declared_marker_count', 'MarkerArrayReader', 'MAX_FRAME_ID_BYTES', 'MAX_MARKERS',
           'MAX_MESSAGE_BYTES', 'ParsedMarkers', 'marker_field_offsets', 'parsed_from_msg',
           'parse_marker_array']

#: Largest serialised MarkerArray the node accepts (bytes, 1 MiB; 25 markers take ~6 KB).
MAX_MESSAGE_BYTES = 1 << 20
#: Most markers in one MarkerArray the node accepts.
MAX_MARKERS = 1024
#: Longest ``header.frame_id`` the node accepts (UTF-8 bytes; it names TF frames).
MAX_FRAME_ID_BYTES = 256

#: Encapsulation identifiers (first two bytes) of plain XCDR1, mapped to struct byte order.
_ENCAPSULATIONS = {b'\x00\x00': '>', b'\x00\x01': '<'}
_HEADER_SIZE = 4


class ParsedMarkers(NamedTuple):
    """
    Marker labels and positions of one MarkerArray.

    Attributes
    ----------
    stamp_sec : int
        ``header.stamp.sec`` of the first marker (0 for an empty array).
    stamp_nanosec : int
        ``header.stamp.nanosec`` of the first marker (0 for an empty array).
    frame_id : str
        ``header.frame_id`` of the first marker ('' for an empty array).
    ns : list of str
        ``ns`` of every marker, in message order.
    text : list of str
        ``text`` of every marker, in message order.
    positions : numpy.ndarray
        (K, 3) float64 ``pose.position`` of every marker, in the marker's own frame (in the
        message's unit, normally metres).
    frame_ids : list of str
        ``header.frame_id`` of every marker, so that a consumer can drop markers given in
        another frame than ``frame_id``.
    ids : tuple of int
        ``id`` of every marker (empty when the record was built without them).
    actions : tuple of int
        ``action`` of every marker: 0 ADD/MODIFY, 2 DELETE, 3 DELETEALL (empty: all ADD).
    stamps : numpy.ndarray or None
        (K, 2) int64 ``header.stamp`` (sec, nanosec) of every marker (None: unknown).

    """

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    ns: List[str]
    text: List[str]
    positions: np.ndarray
    frame_ids: List[str]
    ids: Tuple[int, ...] = ()
    actions: Tuple[int, ...] = ()
    stamps: Optional[np.ndarray] = None


def _record(stamps, frame_ids, ns, text, positions, ids, actions):
    """Assemble a ParsedMarkers from per-marker lists (stamp and frame from marker 0)."""
    if stamps:
        sec, nanosec = stamps[0]
        frame_id = frame_ids[0]
    else:
        sec, nanosec, frame_id = 0, 0, ''
    pos = np.array(positions, dtype=np.float64).reshape(len(ns), 3)
    stamp_array = np.array(stamps, dtype=np.int64).reshape(len(ns), 2)
    return ParsedMarkers(int(sec), int(nanosec), frame_id, ns, text, pos, frame_ids,
                         tuple(ids), tuple(actions), stamp_array)


def parsed_from_msg(msg: 'MarkerArray') -> ParsedMarkers:
    """
    Return the ParsedMarkers of a deserialised MarkerArray.

    Parameters
    ----------
    msg : visualization_msgs.msg.MarkerArray
        The message (any object with ``markers``, each with ``header``, ``ns``, ``text`` and
        ``pose.position``).

    Returns
    -------
    ParsedMarkers
        Stamp and frame id of the first marker, then per-marker labels, positions and
        frame ids.

    """
    markers = msg.markers
    stamps = []
    frame_ids = []
    ns = []
    text = []
    positions = []
    ids = []
    actions = []
    for marker in markers:
        header = marker.header
        stamps.append((header.stamp.sec, header.stamp.nanosec))
        frame_ids.append(header.frame_id)
        ns.append(marker.ns)
        text.append(marker.text)
        ids.append(marker.id)
        actions.append(marker.action)
        p = marker.pose.position
        positions.append((p.x, p.y, p.z))
    return _record(stamps, frame_ids, ns, text, positions, ids, actions)


class _Malformed(Exception):
    """Internal: raised by the cursor helpers, turned into ValueError at the API boundary."""


def parse_marker_array(buf: Union[bytes, bytearray, memoryview]) -> ParsedMarkers:
    """
    Parse the CDR serialisation of a MarkerArray (as a raw subscription delivers it).

    Only the header stamp and frame id, ``ns``, ``text`` and ``pose.position`` of every marker
    are extracted; every other field (including the variable-length ``points``, ``colors``,
    ``texture_resource``, ``texture``, ``uv_coordinates``, ``mesh_resource`` and
    ``mesh_file``) is skipped after its length has been checked. Nothing past the end of
    ``buf`` is ever read. Trailing bytes after the last marker (payload padding) are ignored.

    Parameters
    ----------
    buf : bytes or bytearray or memoryview
        The serialised message including its 4-byte encapsulation header (XCDR1, little or
        big endian).

    Returns
    -------
    ParsedMarkers
        The same record as :func:`parsed_from_msg` returns for the deserialised message.

    Raises
    ------
    ValueError
        If the buffer is truncated or malformed ('truncated or malformed MarkerArray: ...'),
        or uses an encapsulation other than plain XCDR1.

    """
    return _checked_parse(_as_bytes(buf))


class _CachedLayout:
    """
    The layout of one fully parsed MarkerArray buffer, to read others like it.

    Parameters
    ----------
    data : bytes
        The buffer (valid: :func:`_parse` accepted it).
    parsed : ParsedMarkers
        Its parse.
    offsets : list of (int, int)
        (stamp offset, position offset) of every marker, from :func:`_parse`.
    padding : list of (int, int)
        Byte ranges the parse skipped, from :func:`_parse` (serialisers may leave padding
        uninitialised: it need not repeat).

    """

    def __init__(self, data, parsed, offsets, padding):
        n = len(data)
        self.size = n
        table = np.array(offsets, dtype=np.int64).reshape(-1, 2)
        # Variable bytes: header.stamp (8) and pose (position + orientation, 7 float64) of
        # every marker. Every other byte must be equal for the cached parse to hold.
        keep = np.full(n, 0xFF, dtype=np.uint8)
        for stamp_off, pose_off in table:
            keep[stamp_off:stamp_off + 8] = 0
            keep[pose_off:pose_off + 56] = 0
        for start, end in padding:
            keep[start:end] = 0
        self._keep = keep
        self._fixed = (np.frombuffer(data, dtype=np.uint8) & keep).tobytes()
        self._scratch = np.empty(n, dtype=np.uint8)
        order = _ENCAPSULATIONS[data[:2]]
        self._f8 = np.dtype(order + 'f8')
        self._i4 = np.dtype(order + 'i4')
        self._u4 = np.dtype(order + 'u4')
        self._stamp = struct.Struct(order + 'iI').unpack_from
        self._stamp_off = int(table[0, 0]) if len(table) else None
        # Stamps are 4-aligned and poses 8-aligned relative to the end of the header.
        self._stamp_index = (table[:, 0] - _HEADER_SIZE) // 4
        self._pos_index = ((table[:, 1] - _HEADER_SIZE) // 8)[:, None] + np.arange(3)
        self._frame_id = parsed.frame_id
        self._ns = parsed.ns
        self._text = parsed.text
        self._frame_ids = parsed.frame_ids
        self._ids = parsed.ids
        self._actions = parsed.actions

    def matches(self, data):
        """Return True if ``data`` differs from the cached buffer only in variable bytes."""
        if len(data) != self.size:
            return False
        np.bitwise_and(np.frombuffer(data, dtype=np.uint8), self._keep, out=self._scratch)
        return self._scratch.tobytes() == self._fixed      # one memcmp

    def read(self, data):
        """Return the ParsedMarkers of a matching buffer."""
        if self._stamp_off is None:
            sec, nanosec = 0, 0
        else:
            sec, nanosec = self._stamp(data, self._stamp_off)
        doubles = np.frombuffer(data, dtype=self._f8, count=(self.size - _HEADER_SIZE) // 8,
                                offset=_HEADER_SIZE)
        positions = doubles[self._pos_index].astype(np.float64, copy=False)
        words = (self.size - _HEADER_SIZE) // 4
        stamps = np.empty((len(self._stamp_index), 2), dtype=np.int64)
        stamps[:, 0] = np.frombuffer(data, dtype=self._i4, count=words,
                                     offset=_HEADER_SIZE)[self._stamp_index]
        stamps[:, 1] = np.frombuffer(data, dtype=self._u4, count=words,
                                     offset=_HEADER_SIZE)[self._stamp_index + 1]
        return ParsedMarkers(int(sec), int(nanosec), self._frame_id, list(self._ns),
                             list(self._text), positions, list(self._frame_ids), self._ids,
                             self._actions, stamps)


class MarkerArrayReader:
    """
    :func:`parse_marker_array` with a layout cache, for a stream of similar MarkerArrays.

    A buffer of the same length whose bytes equal the last fully parsed one everywhere
    except in the markers' ``header.stamp`` and ``pose`` (position and orientation) and in
    the bytes the parse skips (alignment padding, trailing bytes) has the same labels, ids,
    actions, frame ids and layout, and is as valid as that one was; its stamps and positions
    are read at the cached offsets. Any other buffer is fully parsed (and becomes
    the cached layout if it is valid and at most ``max_cached_bytes`` long). The result is
    always the one :func:`parse_marker_array` returns, including the ValueError of a
    malformed buffer.

    Parameters
    ----------
    max_cached_bytes : int
        Largest buffer whose layout is cached (the cache holds three arrays of its size);
        larger ones are parsed every time. Default :data:`MAX_MESSAGE_BYTES`.

    """

    def __init__(self, max_cached_bytes: int = MAX_MESSAGE_BYTES) -> None:
        self._layout = None
        self.max_cached_bytes = int(max_cached_bytes)
        #: Buffers read at cached offsets / fully parsed so far.
        self.cached_reads = 0
        self.full_parses = 0

    def __call__(self, buf: Union[bytes, bytearray, memoryview]) -> ParsedMarkers:
        """Return the ParsedMarkers of ``buf`` (as :func:`parse_marker_array`)."""
        data = _as_bytes(buf)
        layout = self._layout
        if layout is not None and layout.matches(data):
            self.cached_reads += 1
            return layout.read(data)
        offsets, padding = [], []
        parsed = _checked_parse(data, offsets, padding)
        self.full_parses += 1
        if len(data) <= self.max_cached_bytes:
            self._layout = _CachedLayout(data, parsed, offsets, padding)
        else:
            self._layout = None  # nothing of a large buffer is kept
        return parsed


def declared_marker_count(buf: Union[bytes, bytearray, memoryview]) -> Optional[int]:
    """
    Return the marker count a serialised MarkerArray declares, without parsing it.

    Lets a consumer refuse a message with too many markers before any work on it.

    Returns
    -------
    int or None
        The ``markers`` sequence count; None if the buffer is too short or its
        encapsulation is not plain XCDR1 (the full parse then says why).

    """
    head = bytes(memoryview(buf)[:_HEADER_SIZE + 4])
    order = _ENCAPSULATIONS.get(head[:2])
    if order is None or len(head) < _HEADER_SIZE + 4:
        return None
    return struct.unpack_from(order + 'I', head, _HEADER_SIZE)[0]


def _as_bytes(buf):
    try:
        return buf if isinstance(buf, bytes) else bytes(memoryview(buf))
    except TypeError as exc:
        raise ValueError(f'truncated or malformed MarkerArray: not a byte buffer ({exc})')


def _checked_parse(data, offsets=None, padding=None):
    try:
        return _parse(data, offsets, padding)
    except _Malformed as exc:
        raise ValueError(f'truncated or malformed MarkerArray: {exc}') from None
    except struct.error as exc:  # a fixed-size read past the end (should be caught above)
        raise ValueError(f'truncated or malformed MarkerArray: {exc}') from None


def marker_field_offsets(
        buf: Union[bytes, bytearray, memoryview]) -> Tuple[str, np.ndarray, np.ndarray]:
    """
    Return where each marker's stamp and position sit in a serialised MarkerArray.

    A publisher that sends the same markers (same strings and sequence lengths) every frame
    can serialise one template and then overwrite only the stamps and positions in place.

    Parameters
    ----------
    buf : bytes
        A serialised MarkerArray (XCDR1).

    Returns
    -------
    byte_order : str
        ``'<'`` (little endian) or ``'>'`` (big endian), from the encapsulation header.
    stamp_offsets : numpy.ndarray
        (K,) int64 byte offsets of every marker's ``header.stamp.sec`` (int32, followed by
        ``nanosec``, uint32).
    position_offsets : numpy.ndarray
        (K,) int64 byte offsets of every marker's ``pose.position.x`` (three float64).

    Raises
    ------
    ValueError
        As :func:`parse_marker_array`.

    """
    data = bytes(buf)
    offsets = []
    try:
        _parse(data, offsets)
    except (_Malformed, struct.error) as exc:
        raise ValueError(f'truncated or malformed MarkerArray: {exc}') from None
    table = np.array(offsets, dtype=np.int64).reshape(-1, 2)
    return _ENCAPSULATIONS[data[:2]], table[:, 0].copy(), table[:, 1].copy()


def _parse(data, offsets=None, padding=None):
    """
    Parse ``data`` (bytes); raise _Malformed on any inconsistency.

    If ``offsets`` is a list, (stamp offset, position offset) of every marker is appended.
    If ``padding`` is a list, the (start, end) byte ranges that the parse skips without
    reading (alignment padding, trailing bytes) are appended.
    """
    n = len(data)
    if n < _HEADER_SIZE + 4:
        raise _Malformed(f'{n} bytes, shorter than the encapsulation header and a count')
    order = _ENCAPSULATIONS.get(data[:2])
    if order is None:
        raise _Malformed(f'unsupported encapsulation {data[:2].hex()} (plain XCDR1 expected)')

    u32 = struct.Struct(order + 'I').unpack_from
    stamp_s = struct.Struct(order + 'iI').unpack_from
    id_type_action_s = struct.Struct(order + 'iii').unpack_from
    # pose.position (3 d) after the 3 int32 id/type/action at an 8-aligned offset.
    xyz_s = struct.Struct(order + '3d').unpack_from
    base = _HEADER_SIZE  # alignment origin: end of the encapsulation header

    def align(off, size):
        """Return ``off`` advanced to a multiple of ``size`` relative to ``base``."""
        return off + (-(off - base) % size)

    if padding is not None:
        plain_align = align

        def align(off, size):  # noqa: F811 - the same, recording the bytes skipped
            """Return ``off`` aligned as above; record the padding bytes skipped."""
            new = plain_align(off, size)
            if new != off:
                padding.append((off, new))
            return new

    def read_u32(off, what):
        """Return (value, new offset) of the 4-aligned uint32 at ``off``."""
        off = align(off, 4)
        if off + 4 > n:
            raise _Malformed(f'{what} at byte {off} past the end ({n} bytes)')
        return u32(data, off)[0], off + 4

    def skip_string(off, what):
        """Return the offset after the string at ``off`` (length checked, bytes not decoded)."""
        length, off = read_u32(off, what + ' length')
        end = off + length
        if end > n:
            raise _Malformed(f'{what} of {length} bytes at byte {off} runs past the end '
                             f'({n} bytes)')
        if length and data[end - 1] != 0:
            raise _Malformed(f'{what} at byte {off} is not NUL-terminated')
        return end

    def read_string(off, what):
        """Return (decoded string, new offset) of the string at ``off``."""
        start = align(off, 4) + 4
        end = skip_string(off, what)
        if end <= start:
            return '', end
        try:
            return data[start:end - 1].decode('utf-8'), end
        except UnicodeDecodeError as exc:
            raise _Malformed(f'{what} at byte {start} is not UTF-8 ({exc.reason})') from None

    def skip_sequence(off, element_size, element_align, what):
        """Return the offset after a sequence of fixed-size elements at ``off``."""
        count, off = read_u32(off, what + ' count')
        if count:
            off = align(off, element_align)
            end = off + count * element_size
            if end > n:
                raise _Malformed(f'{what} of {count} elements at byte {off} runs past the end '
                                 f'({n} bytes)')
            off = end
        return off

    count, off = read_u32(base, 'marker count')
    # Each marker needs at least ~200 bytes: reject absurd counts before allocating.
    if count > (n - off) // 100 + 1:
        raise _Malformed(f'{count} markers cannot fit in {n} bytes')
    stamps = []
    frame_ids = []
    ns_list = []
    text_list = []
    positions = []
    ids = []
    actions = []
    for i in range(count):
        what = f'marker {i}'
        # header.stamp (int32 sec, uint32 nanosec), header.frame_id
        off = align(off, 4)
        if off + 8 > n:
            raise _Malformed(f'{what} header.stamp at byte {off} past the end ({n} bytes)')
        stamps.append(stamp_s(data, off))
        stamp_off = off
        frame_id, off = read_string(off + 8, what + ' header.frame_id')
        ns, off = read_string(off, what + ' ns')
        # id, type, action (int32), then pose, scale (10 float64), color (4 float32),
        # lifetime (int32, uint32), frame_locked (bool): one contiguous block from the
        # 8-aligned pose (all members are naturally aligned inside it).
        id_off = align(off, 4)
        off = align(id_off + 12, 8)
        if off + 105 > n:
            raise _Malformed(f'{what} pose..frame_locked at byte {off} past the end '
                             f'({n} bytes)')
        marker_id, _, action = id_type_action_s(data, id_off)
        ids.append(marker_id)
        actions.append(action)
        positions.append(xyz_s(data, off))
        if offsets is not None:
            offsets.append((stamp_off, off))
        off += 105
        off = skip_sequence(off, 24, 8, what + ' points')
        off = skip_sequence(off, 16, 4, what + ' colors')
        off = skip_string(off, what + ' texture_resource')
        # texture: sensor_msgs/CompressedImage (header, format, uint8[] data)
        off = align(off, 4) + 8
        if off > n:
            raise _Malformed(f'{what} texture.header.stamp past the end ({n} bytes)')
        off = skip_string(off, what + ' texture.header.frame_id')
        off = skip_string(off, what + ' texture.format')
        off = skip_sequence(off, 1, 1, what + ' texture.data')
        off = skip_sequence(off, 8, 4, what + ' uv_coordinates')
        text, off = read_string(off, what + ' text')
        off = skip_string(off, what + ' mesh_resource')
        off = skip_string(off, what + ' mesh_file.filename')
        off = skip_sequence(off, 1, 1, what + ' mesh_file.data')
        # mesh_use_embedded_materials (bool)
        if off + 1 > n:
            raise _Malformed(f'{what} mesh_use_embedded_materials past the end ({n} bytes)')
        off += 1
        frame_ids.append(frame_id)
        ns_list.append(ns)
        text_list.append(text)
    if padding is not None and off < n:
        padding.append((off, n))  # trailing bytes (ignored)
    return _record(stamps, frame_ids, ns_list, text_list, positions, ids, actions)
