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
Tests of hand_kinematics.ros.marker_reader against rclpy's own CDR serialisation.

Random MarkerArrays (seeded) with every Marker field populated, including the
variable-length ones, are serialised by ``rclpy.serialization.serialize_message``; the raw
reader must return exactly what the deserialised message holds. Big-endian buffers come from a
small reference writer in this file, which is itself checked against rclpy (rclpy must
deserialise its little-endian output into the same message).
"""

import random
import struct

from geometry_msgs.msg import Point
from hand_kinematics.ros.marker_reader import (
    MarkerArrayReader, parse_marker_array, parsed_from_msg, ParsedMarkers)
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

_ALPHABET = 'abcXYZ019_:/- .' + 'äöüßé' + 'λΩж' + '漢字' + '🖐'
_LABELS = ['BH0', 'BHx', 'BHy', 'BT0', 'Tip5', 'RHand:MCP2', '']


def _random_string(rng, max_len=40):
    """Return a random (possibly empty, possibly non-ASCII) string of odd or even length."""
    kind = rng.random()
    if kind < 0.15:
        return ''
    if kind < 0.3:
        return rng.choice(_LABELS)
    length = rng.randrange(1, max_len) if rng.random() < 0.9 else rng.randrange(200, 600)
    return ''.join(rng.choice(_ALPHABET) for _ in range(length))


def _random_float(rng):
    """Return a random float64, sometimes an edge value."""
    r = rng.random()
    if r < 0.05:
        return 0.0
    if r < 0.1:
        return -0.0
    if r < 0.15:
        return rng.choice([1e300, -1e-300, 5e-324, float('inf'), -float('inf')])
    return rng.uniform(-10.0, 10.0)


def _random_marker(rng, frame_id, stamp):
    """Return a Marker with every field random (variable-length fields sometimes filled)."""
    m = Marker()
    if rng.random() < 0.1:  # sometimes a marker in another frame / with another stamp
        m.header.frame_id = _random_string(rng)
        m.header.stamp.sec = rng.randrange(-2**31, 2**31)
        m.header.stamp.nanosec = rng.randrange(0, 2**32)
    else:
        m.header.frame_id = frame_id
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.ns = _random_string(rng)
    m.id = rng.randrange(-2**31, 2**31)
    m.type = rng.randrange(0, 13)
    m.action = rng.choice([0, 2, 3])
    p = m.pose.position
    p.x, p.y, p.z = (_random_float(rng) for _ in range(3))
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = (rng.uniform(-1, 1) for _ in range(4))
    m.scale.x, m.scale.y, m.scale.z = (rng.uniform(0, 1) for _ in range(3))
    m.color = ColorRGBA(r=rng.random(), g=rng.random(), b=rng.random(), a=rng.random())
    m.lifetime.sec = rng.randrange(-2**31, 2**31)
    m.lifetime.nanosec = rng.randrange(0, 2**32)
    m.frame_locked = rng.random() < 0.5
    if rng.random() < 0.3:
        m.points = [Point(x=rng.random(), y=rng.random(), z=rng.random())
                    for _ in range(rng.randrange(0, 7))]
    if rng.random() < 0.3:
        m.colors = [ColorRGBA(r=rng.random(), g=rng.random(), b=rng.random(), a=rng.random())
                    for _ in range(rng.randrange(0, 5))]
    if rng.random() < 0.3:
        m.texture_resource = _random_string(rng)
    if rng.random() < 0.3:
        m.texture.header.frame_id = _random_string(rng)
        m.texture.header.stamp.sec = rng.randrange(0, 2**31)
        m.texture.format = _random_string(rng, 10)
        m.texture.data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 33)))
    if rng.random() < 0.3:
        m.uv_coordinates = [UVCoordinate(u=rng.random(), v=rng.random())
                            for _ in range(rng.randrange(0, 6))]
    m.text = _random_string(rng)
    if rng.random() < 0.3:
        m.mesh_resource = _random_string(rng)
    if rng.random() < 0.3:
        m.mesh_file.filename = _random_string(rng)
        m.mesh_file.data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 19)))
    m.mesh_use_embedded_materials = rng.random() < 0.5
    return m


def _random_array(rng, count=None):
    """Return a random MarkerArray (count markers, or a random count)."""
    if count is None:
        count = rng.choice([0, 1, 1, 2, 3, 7, 25, 25, 25, 26, 100])
    frame_id = _random_string(rng, 12)
    stamp = (rng.randrange(-2**31, 2**31), rng.randrange(0, 2**32))
    return MarkerArray(markers=[_random_marker(rng, frame_id, stamp) for _ in range(count)])


# --- A small reference CDR (XCDR1) writer, for big-endian buffers --------------------------

class _Writer:
    """Plain XCDR1 writer of a MarkerArray (alignment relative to the body start)."""

    def __init__(self, order):
        self.order = order
        self.body = bytearray()

    def _align(self, size):
        self.body.extend(b'\0' * (-len(self.body) % size))

    def put(self, fmt, *values):
        size = struct.calcsize('<' + fmt[0])
        self._align(size)
        self.body.extend(struct.pack(self.order + fmt, *values))

    def string(self, s):
        raw = s.encode('utf-8') + b'\0'
        self.put('I', len(raw))
        self.body.extend(raw)

    def octets(self, data):
        self.put('I', len(data))
        self.body.extend(bytes(data))

    def header(self, h):
        self.put('i', h.stamp.sec)
        self.put('I', h.stamp.nanosec)
        self.string(h.frame_id)

    def marker(self, m):
        self.header(m.header)
        self.string(m.ns)
        self.put('i', m.id)
        self.put('i', m.type)
        self.put('i', m.action)
        p, o, s = m.pose.position, m.pose.orientation, m.scale
        for v in (p.x, p.y, p.z, o.x, o.y, o.z, o.w, s.x, s.y, s.z):
            self.put('d', v)
        for v in (m.color.r, m.color.g, m.color.b, m.color.a):
            self.put('f', v)
        self.put('i', m.lifetime.sec)
        self.put('I', m.lifetime.nanosec)
        self.put('B', int(m.frame_locked))
        self.put('I', len(m.points))
        for q in m.points:
            for v in (q.x, q.y, q.z):
                self.put('d', v)
        self.put('I', len(m.colors))
        for c in m.colors:
            for v in (c.r, c.g, c.b, c.a):
                self.put('f', v)
        self.string(m.texture_resource)
        self.header(m.texture.header)
        self.string(m.texture.format)
        self.octets(m.texture.data)
        self.put('I', len(m.uv_coordinates))
        for uv in m.uv_coordinates:
            self.put('f', uv.u)
            self.put('f', uv.v)
        self.string(m.text)
        self.string(m.mesh_resource)
        self.string(m.mesh_file.filename)
        self.octets(m.mesh_file.data)
        self.put('B', int(m.mesh_use_embedded_materials))


def _serialize_reference(msg, order):
    """Return the XCDR1 bytes of ``msg`` ('<' little or '>' big endian) from _Writer."""
    writer = _Writer(order)
    writer.put('I', len(msg.markers))
    for m in msg.markers:
        writer.marker(m)
    encapsulation = b'\x00\x01\x00\x00' if order == '<' else b'\x00\x00\x00\x00'
    return encapsulation + bytes(writer.body)


# --- Helpers -------------------------------------------------------------------------------

def _assert_same(parsed, expected):
    """Assert two ParsedMarkers are identical (positions bit for bit, NaN-free inputs)."""
    assert isinstance(parsed, ParsedMarkers)
    assert parsed.stamp_sec == expected.stamp_sec
    assert parsed.stamp_nanosec == expected.stamp_nanosec
    assert parsed.frame_id == expected.frame_id
    assert parsed.ns == expected.ns
    assert parsed.text == expected.text
    assert parsed.frame_ids == expected.frame_ids
    assert parsed.positions.dtype == np.float64
    assert parsed.positions.shape == (len(expected.ns), 3)
    np.testing.assert_array_equal(parsed.positions, expected.positions)
    assert np.array_equal(np.signbit(parsed.positions), np.signbit(expected.positions))


def _messages(seed, n):
    rng = random.Random(seed)
    return [_random_array(rng) for _ in range(n)]


# --- Tests ---------------------------------------------------------------------------------

def test_parsed_from_msg_fields():
    msg = MarkerArray()
    for i, label in enumerate(['BH0', 'BHx']):
        m = Marker(ns=label, text='RHand:' + label, id=i)
        m.header.frame_id = 'mocap' if i == 0 else 'other'
        m.header.stamp.sec, m.header.stamp.nanosec = 12 + i, 345 + i
        m.pose.position.x, m.pose.position.y, m.pose.position.z = 0.1 * i, 0.2, -0.3
        msg.markers.append(m)
    parsed = parsed_from_msg(msg)
    assert (parsed.stamp_sec, parsed.stamp_nanosec, parsed.frame_id) == (12, 345, 'mocap')
    assert parsed.ns == ['BH0', 'BHx']
    assert parsed.text == ['RHand:BH0', 'RHand:BHx']
    assert parsed.frame_ids == ['mocap', 'other']
    np.testing.assert_array_equal(parsed.positions, [[0.0, 0.2, -0.3], [0.1, 0.2, -0.3]])


def test_empty_array():
    for parsed in (parse_marker_array(serialize_message(MarkerArray())),
                   parsed_from_msg(MarkerArray())):
        assert (parsed.stamp_sec, parsed.stamp_nanosec, parsed.frame_id) == (0, 0, '')
        assert parsed.ns == [] and parsed.text == [] and parsed.frame_ids == []
        assert parsed.positions.shape == (0, 3)


def test_random_messages_match_rclpy():
    """Parse 240 random messages serialised by rclpy: identical to the deserialised ones."""
    counts = set()
    for msg in _messages(20260501, 240):
        buf = serialize_message(msg)
        expected = parsed_from_msg(deserialize_message(buf, MarkerArray))
        _assert_same(parse_marker_array(buf), expected)
        _assert_same(parse_marker_array(memoryview(buf)), expected)
        _assert_same(parsed_from_msg(msg), expected)
        counts.add(len(msg.markers))
    assert {0, 1, 25, 100} <= counts


def test_reference_writer_matches_rclpy():
    """Our little-endian writer's bytes deserialise in rclpy to the same message."""
    for msg in _messages(7, 30):
        buf = _serialize_reference(msg, '<')
        reference = serialize_message(msg)  # float32 fields rounded like ours
        assert deserialize_message(buf, MarkerArray) == deserialize_message(reference, MarkerArray)
        assert len(buf) == len(reference)


def test_big_endian():
    for msg in _messages(11, 60):
        expected = parsed_from_msg(msg)
        _assert_same(parse_marker_array(_serialize_reference(msg, '>')), expected)
        _assert_same(parse_marker_array(_serialize_reference(msg, '<')), expected)


def test_trailing_padding_is_ignored():
    msg = _messages(3, 1)[0]
    buf = serialize_message(msg)
    _assert_same(parse_marker_array(buf + b'\0\0\0'), parsed_from_msg(msg))


def test_every_truncation_raises_value_error():
    rng = random.Random(99)
    msgs = [_random_array(rng, count) for count in (1, 1, 2, 3, 25)]
    for msg in msgs:
        buf = serialize_message(msg)
        cuts = range(len(buf)) if len(buf) < 3000 else rng.sample(range(len(buf)), 600)
        for cut in cuts:
            with pytest.raises(ValueError, match='truncated or malformed MarkerArray'):
                parse_marker_array(buf[:cut])


def test_malformed_buffers_raise_value_error():
    msg = _messages(5, 1)[0]
    while len(msg.markers) == 0:
        msg = _random_array(random.Random(6), 3)
    buf = bytearray(serialize_message(msg))
    bad = [
        b'',
        b'\x00\x01',
        b'\x00\x01\x00\x00',
        b'\x00\x07\x00\x00' + bytes(buf[4:]),  # XCDR2: not supported
        b'\x01\x01\x00\x00' + bytes(buf[4:]),  # not CDR at all
        b'\x00\x01\x00\x00\xff\xff\xff\xff',  # absurd marker count
        b'\x00\x01\x00\x00\x05\x00\x00\x00' + b'\0' * 40,
    ]
    # first frame_id length: huge, then one past the buffer, then missing NUL terminator
    length_at = 4 + 4 + 8
    for value in (0xFFFFFFFF, len(buf)):
        corrupt = bytearray(buf)
        corrupt[length_at:length_at + 4] = struct.pack('<I', value)
        bad.append(bytes(corrupt))
    # invalid UTF-8 in the first frame_id (the reader decodes it)
    corrupt = bytearray(serialize_message(_one_marker_array(frame_id='ab')))
    corrupt[length_at + 4] = 0xFF
    bad.append(bytes(corrupt))
    corrupt = bytearray(serialize_message(_one_marker_array(frame_id='ab')))
    corrupt[length_at + 4 + 2] = ord('x')  # NUL replaced
    bad.append(bytes(corrupt))
    for b in bad:
        with pytest.raises(ValueError, match='truncated or malformed MarkerArray'):
            parse_marker_array(b)
    with pytest.raises(ValueError):
        parse_marker_array(12345)


def _one_marker_array(frame_id):
    m = Marker(ns='BH0')
    m.header.frame_id = frame_id
    return MarkerArray(markers=[m])


def test_random_corruption_never_crashes():
    """Random byte flips give a ValueError or a record, never another exception."""
    rng = random.Random(1234)
    for msg in _messages(42, 25):
        buf = serialize_message(msg)
        for _ in range(40):
            corrupt = bytearray(buf)
            for _ in range(rng.randrange(1, 4)):
                if len(corrupt) > 4:
                    corrupt[rng.randrange(4, len(corrupt))] = rng.randrange(256)
            try:
                parsed = parse_marker_array(bytes(corrupt))
            except ValueError:
                continue
            assert parsed.positions.shape == (len(parsed.ns), 3)
            assert len(parsed.text) == len(parsed.ns) == len(parsed.frame_ids)


# --- MarkerArrayReader: the layout cache ---------------------------------------------------

def _expected_or_error(buf):
    """Return ('ok', ParsedMarkers) or ('error', message) of the full parse."""
    try:
        return 'ok', parse_marker_array(buf)
    except ValueError as exc:
        return 'error', str(exc)


def _assert_reader_matches(reader, buf):
    """Assert the cached reader gives exactly what the full parse gives (or raises)."""
    kind, expected = _expected_or_error(buf)
    if kind == 'error':
        with pytest.raises(ValueError) as info:
            reader(buf)
        assert str(info.value) == expected
    else:
        _assert_same(reader(buf), expected)


def _same_length_string(rng, s):
    """Return a different string of the same UTF-8 length as ``s`` ('' stays '')."""
    if not s:
        return s
    raw = bytearray(s.encode('utf-8'))
    while True:
        i = rng.randrange(len(raw))
        candidate = bytearray(raw)
        candidate[i] = rng.choice(b'abcXYZ019_:')
        if candidate != raw:
            try:
                return candidate.decode('utf-8')
            except UnicodeDecodeError:
                continue


def _move(rng, msg):
    """Change only stamps, positions and orientations (the cached layout still holds)."""
    stamp = (rng.randrange(-2**31, 2**31), rng.randrange(0, 2**32))
    for m in msg.markers:
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
        p, o = m.pose.position, m.pose.orientation
        p.x, p.y, p.z = (_random_float(rng) for _ in range(3))
        o.x, o.y, o.z, o.w = (rng.uniform(-1, 1) for _ in range(4))


def _mutate(rng, msg):
    """Change something the cache must notice (or not: then the results still agree)."""
    if not msg.markers:
        return _random_array(rng)
    m = rng.choice(msg.markers)
    kind = rng.randrange(8)
    if kind == 0:
        m.ns = _same_length_string(rng, m.ns)
    elif kind == 1:
        m.text = _same_length_string(rng, m.text)
    elif kind == 2:
        m.header.frame_id = _same_length_string(rng, m.header.frame_id)
    elif kind == 3:
        frame = _same_length_string(rng, msg.markers[0].header.frame_id)
        for marker in msg.markers:
            marker.header.frame_id = frame
    elif kind == 4:
        m.scale.x, m.id = rng.random(), rng.randrange(-2**31, 2**31)
    elif kind == 5:
        m.points = [Point(x=rng.random()) for _ in range(rng.randrange(0, 4))]
    elif kind == 6:
        m.ns = _random_string(rng)  # usually another length
    else:
        return _random_array(rng)  # another layout altogether
    return msg


def test_reader_cache_matches_full_parse_on_streams():
    """Streams of moving markers with layout changes mid-stream: identical to the full parse."""
    rng = random.Random(20260601)
    reader = MarkerArrayReader()
    for _ in range(40):
        msg = _random_array(rng)
        for _ in range(rng.randrange(5, 25)):
            if rng.random() < 0.2:
                msg = _mutate(rng, msg)
            else:
                _move(rng, msg)
            buf = serialize_message(msg)
            _assert_reader_matches(reader, buf)
            _assert_reader_matches(reader, memoryview(buf))
            if rng.random() < 0.1:  # the same message in the other byte order
                _assert_reader_matches(reader, _serialize_reference(msg, '>'))
    assert reader.cached_reads > reader.full_parses > 40


def test_reader_cache_hits_on_a_steady_stream():
    """Only stamps and poses change: one full parse, every other buffer read from the cache."""
    rng = random.Random(5)
    msg = _random_array(rng, 25)
    reader = MarkerArrayReader()
    for _ in range(50):
        _move(rng, msg)
        _assert_reader_matches(reader, serialize_message(msg))
    assert (reader.full_parses, reader.cached_reads) == (1, 49)


def test_reader_cache_survives_corruption():
    """Byte flips anywhere after a cached buffer: the same record or ValueError as parse."""
    rng = random.Random(77)
    for msg in _messages(8, 30):
        buf = serialize_message(msg)
        reader = MarkerArrayReader()
        reader(buf)
        for _ in range(30):
            corrupt = bytearray(buf)
            for _ in range(rng.randrange(1, 3)):
                if len(corrupt) > 4:
                    corrupt[rng.randrange(4, len(corrupt))] = rng.randrange(256)
            _assert_reader_matches(reader, bytes(corrupt))
            _assert_reader_matches(reader, buf)
        _assert_reader_matches(reader, buf + b'\0' * 8)  # other length: full parse
        _assert_reader_matches(reader, buf[:-1])


def test_reader_malformed_input_keeps_cache():
    msg = _random_array(random.Random(9), 3)
    buf = serialize_message(msg)
    reader = MarkerArrayReader()
    reader(buf)
    for bad in (b'', b'\x00\x01\x00\x00', buf[:len(buf) // 2]):
        with pytest.raises(ValueError, match='truncated or malformed MarkerArray'):
            reader(bad)
    with pytest.raises(ValueError):
        reader(12345)
    _assert_same(reader(buf), parsed_from_msg(msg))
    assert reader.cached_reads == 1
