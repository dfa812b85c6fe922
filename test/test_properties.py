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
Property-based tests (hypothesis) of the raw CDR reader and of the message conversions.

The oracle of the reader is rclpy itself: a MarkerArray drawn by hypothesis (labels with
any Unicode or empty, frame ids, positions including NaN, infinities, subnormals and
1e308, 0..60 markers, any action, variable-length fields sometimes filled) is serialised with
``rclpy.serialization.serialize_message``, and ``parse_marker_array`` must return exactly
what ``deserialize_message`` gives (positions bit for bit). Arbitrary, truncated and
corrupted buffers (absurd length prefixes, flipped bytes) must give a record or the reader's
documented ``ValueError``, nothing else, with bounded work and memory: the number of Python
and C function calls and the peak allocation during a parse are bounded by the buffer size,
which is how "never hangs" is checked without a clock.

``conversions``: label-map parsing and label resolution against the rule in the module
docstring; ``markers_from_parsed`` against a small reference model, and its properties one by
one (unit scale, duplicates treated as missing, unknown labels ignored, a NaN or infinity
never becomes a finite number); and a pipeline fed broken frames never publishes a non-finite
joint angle or transform.

Every test is deterministic (``derandomize=True``, no example database) and has no deadline:
no test fails on a timing. ``pytest --hypothesis-show-statistics`` prints the cases run.
"""

import functools
import math
import struct
import sys
import tracemalloc

from geometry_msgs.msg import Point
from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import LANDMARKS, prefixed_joint_names
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.ros import conversions as cv
from hand_kinematics.ros import marker_reader
from hand_kinematics.ros.marker_reader import (
    MarkerArrayReader, parse_marker_array, parsed_from_msg, ParsedMarkers)
from hand_kinematics.simulator import simulate
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA
from test_marker_reader import _serialize_reference
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

#: Shared settings: deterministic, no database, no deadline or timing health check.
BASE = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

ERROR = 'truncated or malformed MarkerArray'
_LANDMARK_INDEX = {name: i for i, name in enumerate(LANDMARKS)}
#: Actions of visualization_msgs/Marker (ADD = MODIFY = 0, DELETE = 2, DELETEALL = 3), and
#: values no publisher should send.
_ACTIONS = st.one_of(st.sampled_from([0, 1, 2, 3]), st.integers(-2**31, 2**31 - 1))


# ------------------------------------------------------------------------------ strategies

#: Any text rclpy can serialise (UTF-8: no lone surrogates); NUL included (rclpy cuts the
#: string there, and the oracle sees the same).
_ANY_TEXT = st.text(st.characters(codec='utf-8'), max_size=24)
_LONG_TEXT = st.text(st.characters(codec='utf-8'), min_size=100, max_size=400)
LABELS = st.one_of(
    st.sampled_from(LANDMARKS),
    st.sampled_from(['', 'RHand:BH0', 'RHand:Tip5', 'Wand1', ' BH0', 'bh0', 'Tip6']),
    _ANY_TEXT,
    _LONG_TEXT,
)
FRAME_IDS = st.one_of(st.sampled_from(['mocap', 'world', '', 'vicon/origin']), _ANY_TEXT)
#: Every float64 (NaN with any payload, +-inf, +-0, subnormals, +-1.8e308), and plain ones.
COORDS = st.one_of(st.floats(), st.floats(-10.0, 10.0))
INT32 = st.integers(-2**31, 2**31 - 1)
UINT32 = st.integers(0, 2**32 - 1)
UNIT = st.floats(0.0, 1.0, width=32)


@st.composite
def markers(draw, frame_id, stamp):
    """Draw one Marker; sometimes in another frame, sometimes with variable-length fields."""
    m = Marker()
    if draw(st.integers(0, 9)) == 0:
        m.header.frame_id = draw(FRAME_IDS)
        m.header.stamp.sec, m.header.stamp.nanosec = draw(INT32), draw(UINT32)
    else:
        m.header.frame_id = frame_id
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.ns = draw(LABELS)
    m.text = draw(LABELS)
    m.id = draw(INT32)
    m.type = draw(st.integers(0, 12))
    m.action = draw(_ACTIONS)
    p = m.pose.position
    p.x, p.y, p.z = draw(COORDS), draw(COORDS), draw(COORDS)
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = (draw(COORDS) for _ in range(4))
    m.scale.x = draw(COORDS)
    m.color = ColorRGBA(r=draw(UNIT), a=1.0)
    m.lifetime.sec, m.lifetime.nanosec = draw(INT32), draw(UINT32)
    m.frame_locked = draw(st.booleans())
    if draw(st.integers(0, 4)) == 0:  # the variable-length fields the reader must skip
        m.points = [Point(x=draw(COORDS), y=1.0, z=-1.0)
                    for _ in range(draw(st.integers(0, 5)))]
        m.colors = [ColorRGBA(g=draw(UNIT)) for _ in range(draw(st.integers(0, 4)))]
        m.texture_resource = draw(_ANY_TEXT)
        m.texture.header.frame_id = draw(_ANY_TEXT)
        m.texture.format = draw(st.sampled_from(['', 'png', 'jpeg']))
        m.texture.data = draw(st.binary(max_size=33))
        m.uv_coordinates = [UVCoordinate(u=draw(UNIT), v=0.5)
                            for _ in range(draw(st.integers(0, 4)))]
        m.mesh_resource = draw(_ANY_TEXT)
        m.mesh_file.filename = draw(_ANY_TEXT)
        m.mesh_file.data = draw(st.binary(max_size=19))
    m.mesh_use_embedded_materials = draw(st.booleans())
    return m


@st.composite
def marker_arrays(draw, max_markers=60):
    """Draw a MarkerArray of 0..max_markers markers (most in one frame, one stamp)."""
    frame_id = draw(FRAME_IDS)
    stamp = (draw(INT32), draw(UINT32))
    count = draw(st.one_of(st.integers(0, max_markers), st.sampled_from([0, 1, 25])))
    return MarkerArray(markers=[draw(markers(frame_id, stamp)) for _ in range(count)])


#: A smaller message, for the corruption tests (every case parses it several times).
SMALL_ARRAYS = marker_arrays(max_markers=8)


# ------------------------------------------------------------------------------ helpers

def _bits(a):
    """Return the float64 array ``a`` as raw uint64 bits (NaN payloads and signs compared)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def assert_same_record(parsed, expected):
    """Assert two ParsedMarkers are equal field by field (arrays bit for bit)."""
    assert isinstance(parsed, ParsedMarkers)
    assert parsed._fields == expected._fields
    for name, ours, theirs in zip(parsed._fields, parsed, expected):
        if isinstance(ours, np.ndarray) or isinstance(theirs, np.ndarray):
            assert isinstance(ours, np.ndarray) and isinstance(theirs, np.ndarray), name
            assert ours.dtype == theirs.dtype, name
            assert ours.shape == theirs.shape, name
            if ours.dtype.kind == 'f':
                assert np.array_equal(_bits(ours), _bits(theirs)), name
            else:
                assert np.array_equal(ours, theirs), name
        else:
            assert ours == theirs, name


def assert_matches_rclpy(parsed, msg):
    """Assert the record holds exactly the labels, positions (and ids, actions, stamps)."""
    ms = msg.markers
    assert parsed.ns == [m.ns for m in ms]
    assert parsed.text == [m.text for m in ms]
    assert parsed.frame_ids == [m.header.frame_id for m in ms]
    first = ms[0].header if ms else None
    assert parsed.frame_id == (first.frame_id if ms else '')
    assert (parsed.stamp_sec, parsed.stamp_nanosec) == (
        (first.stamp.sec, first.stamp.nanosec) if ms else (0, 0))
    expected = np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                         for m in ms], dtype=np.float64).reshape(-1, 3)
    assert parsed.positions.dtype == np.float64 and parsed.positions.shape == (len(ms), 3)
    assert np.array_equal(_bits(parsed.positions), _bits(expected))
    # The ids, actions and per-marker stamps are rclpy's too.
    assert list(parsed.ids) == [m.id for m in ms]
    assert list(parsed.actions) == [m.action for m in ms]
    assert parsed.stamps.shape == (len(ms), 2)
    assert parsed.stamps.tolist() == [[m.header.stamp.sec, m.header.stamp.nanosec] for m in ms]


def assert_well_formed(parsed):
    """Assert a record returned for arbitrary bytes is internally consistent."""
    assert isinstance(parsed, ParsedMarkers)
    k = len(parsed.ns)
    assert len(parsed.text) == len(parsed.frame_ids) == k
    assert parsed.positions.shape == (k, 3) and parsed.positions.dtype == np.float64
    assert all(isinstance(s, str) for s in parsed.ns + parsed.text + parsed.frame_ids)
    assert -2**31 <= parsed.stamp_sec < 2**31 and 0 <= parsed.stamp_nanosec < 2**32
    assert parsed.frame_id == (parsed.frame_ids[0] if k else '')


class _CallCounter:
    """A ``sys.setprofile`` hook counting Python and C function calls (a clock-free budget)."""

    def __init__(self):
        self.calls = 0

    def __call__(self, frame, event, arg):
        if event in ('call', 'c_call'):
            self.calls += 1


#: Work and memory budgets of one parse of an n-byte buffer, far above what the reader needs
#: (it walks each byte at most once; a marker takes >= 130 bytes and about 60 calls).
CALL_BUDGET = (2000, 2.0)   # calls <= 2000 + 2.0 * n
MEMORY_BUDGET = (1 << 20, 16)  # peak bytes <= 1 MiB + 16 * n


def parse_bounded(parse, buf):
    """
    Return ('ok', record) or ('error', message) of ``parse(buf)``, checking its budgets.

    Any exception other than ValueError propagates (and fails the test). The parse must stay
    within CALL_BUDGET function calls and MEMORY_BUDGET bytes of peak allocation.
    """
    counter = _CallCounter()
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    sys.setprofile(counter)
    try:
        result = 'ok', parse(buf)
    except ValueError as exc:
        result = 'error', str(exc)
    finally:
        sys.setprofile(None)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    n = len(buf)
    assert counter.calls <= CALL_BUDGET[0] + CALL_BUDGET[1] * n, (counter.calls, n)
    assert peak - base <= MEMORY_BUDGET[0] + MEMORY_BUDGET[1] * n, (peak - base, n)
    if result[0] == 'error':
        assert result[1].startswith(ERROR), result[1]
    else:
        assert_well_formed(result[1])
    return result


# ------------------------------------------------------------------------------ the reader

@settings(BASE, max_examples=150)
@given(marker_arrays())
def test_reader_round_trips_what_rclpy_serialises(msg):
    buf = serialize_message(msg)
    oracle = deserialize_message(buf, MarkerArray)
    parsed = parse_marker_array(buf)
    assert_matches_rclpy(parsed, oracle)
    assert_same_record(parsed, parsed_from_msg(oracle))
    assert_same_record(parse_marker_array(memoryview(buf)), parsed)
    assert_same_record(parse_marker_array(bytearray(buf)), parsed)
    # The cached reader: a fresh one, then the same buffer again (read from the cache).
    reader = MarkerArrayReader()
    assert_same_record(reader(buf), parsed)
    assert_same_record(reader(buf), parsed)
    # The count a consumer checks before parsing.
    assert marker_reader.declared_marker_count(buf) == len(oracle.markers)


@settings(BASE, max_examples=40)
@given(marker_arrays(max_markers=12))
def test_reader_big_endian_equals_little_endian(msg):
    little = serialize_message(msg)
    # The reference writer (test_marker_reader) of rclpy's own message: strings already cut
    # at an embedded NUL, as rclpy serialises them.
    big = _serialize_reference(deserialize_message(little, MarkerArray), '>')
    assert_same_record(parse_marker_array(big), parse_marker_array(little))


@settings(BASE, max_examples=60)
@given(SMALL_ARRAYS, st.data())
def test_truncated_messages_raise_the_documented_error(msg, data):
    buf = serialize_message(msg)
    cut = data.draw(st.integers(0, len(buf) - 1), label='cut')
    kind, _ = parse_bounded(parse_marker_array, buf[:cut])
    assert kind == 'error', f'a {cut}-byte prefix of {len(buf)} bytes parsed'


@settings(BASE, max_examples=80)
@given(st.one_of(
    st.binary(max_size=2048),
    st.binary(max_size=2048).map(lambda b: b'\x00\x01\x00\x00' + b),
    st.binary(max_size=2048).map(lambda b: b'\x00\x00\x00\x00' + b),
    st.tuples(UINT32, st.binary(max_size=2048)).map(
        lambda c: b'\x00\x01\x00\x00' + struct.pack('<I', c[0]) + c[1]),
))
def test_arbitrary_bytes_give_a_record_or_the_documented_error(buf):
    expected = parse_bounded(parse_marker_array, buf)
    got = parse_bounded(MarkerArrayReader(), buf)
    assert got[0] == expected[0]
    # The declared count never raises: an int, or None for a buffer it cannot read.
    count = marker_reader.declared_marker_count(buf)
    assert count is None or 0 <= count < 2**32
    if expected[0] == 'ok':
        assert count == len(expected[1].ns)


#: Length prefixes and counts a hostile or broken publisher might send.
ABSURD = st.one_of(st.sampled_from([2**32 - 1, 2**31, 2**31 - 1, 2**24, 0x01000000 - 1]),
                   UINT32)


@settings(BASE, max_examples=80)
@given(SMALL_ARRAYS, st.data())
def test_absurd_length_prefixes_are_rejected_within_budget(msg, data):
    buf = bytearray(serialize_message(msg))
    n_words = (len(buf) - 4) // 4
    for _ in range(data.draw(st.integers(1, 3), label='words')):
        at = 4 + 4 * data.draw(st.integers(0, n_words - 1), label='word')
        value = data.draw(st.one_of(ABSURD, st.integers(len(buf) - 8, len(buf) + 8)),
                          label='value')
        buf[at:at + 4] = struct.pack('<I', value % 2**32)
    parse_bounded(parse_marker_array, bytes(buf))


@settings(BASE, max_examples=60)
@given(SMALL_ARRAYS, st.data())
def test_reader_cache_agrees_with_the_full_parse_on_corrupted_buffers(msg, data):
    """Byte flips of a cached buffer (same length): the cache answers as the full parse."""
    buf = serialize_message(msg)
    reader = MarkerArrayReader()
    reader(buf)
    for _ in range(data.draw(st.integers(1, 4), label='buffers')):
        corrupt = bytearray(buf)
        for _ in range(data.draw(st.integers(1, 3), label='flips')):
            at = data.draw(st.integers(0, len(buf) - 1), label='at')
            corrupt[at] = data.draw(st.integers(0, 255), label='byte')
        corrupt = bytes(corrupt)
        expected = parse_bounded(parse_marker_array, corrupt)
        got = parse_bounded(reader, corrupt)
        assert got[0] == expected[0]
        if got[0] == 'ok':
            assert_same_record(got[1], expected[1])
        else:
            assert got[1] == expected[1]
    assert_same_record(reader(buf), parse_marker_array(buf))


# ------------------------------------------------------------------------------ labels

#: Labels of another labelling scheme: never canonical, never containing a canonical label.
THEIR_LABELS = st.text(st.characters(codec='utf-8', exclude_characters='=\x00'),
                       min_size=1, max_size=12).map(str.strip).filter(
    lambda s: s and not any(name in s for name in LANDMARKS))
#: Configured subject prefixes ('' = none): none is the start of a canonical label.
PREFIXES = st.one_of(
    st.just(''), st.sampled_from(['RHand:', 'Subject1:', 'hand/']),
    THEIR_LABELS.map(lambda s: s + ':').filter(
        lambda p: not any(name.startswith(p) for name in LANDMARKS)))


@st.composite
def label_maps(draw):
    """Draw ``{their_label: canonical}`` with distinct, non-canonical source labels."""
    theirs = draw(st.lists(THEIR_LABELS, max_size=8, unique=True))
    return {t: draw(st.sampled_from(LANDMARKS)) for t in theirs}


@settings(BASE, max_examples=60)
@given(label_maps(), st.lists(st.sampled_from([' ', '\t', '']), min_size=2, max_size=2))
def test_label_map_entries_round_trip(mapping, pad):
    entries = [f'{pad[0]}{theirs}{pad[1]}={pad[1]}{canonical}{pad[0]}'
               for theirs, canonical in mapping.items()]
    assert cv.parse_label_map(entries) == mapping
    assert cv.parse_label_map(mapping) == mapping
    if mapping:  # a repeated source label is refused, whatever it maps to
        first = next(iter(mapping))
        with pytest.raises(ValueError):
            cv.parse_label_map(entries + [f'{first}=BH0'])


@settings(BASE, max_examples=80)
@given(label_maps(), PREFIXES, st.data())
def test_label_resolution(mapping, prefix, data):
    """
    Resolve labels by the documented rule.

    A canonical label is itself; ``label_prefix`` + a canonical label is that label; a label
    in ``label_map`` (whole, or after ``label_prefix``) is what the map says; a label that
    contains neither a canonical label nor a mapped one is unknown (-1).
    """
    resolver = cv.LabelResolver(mapping, prefix)
    mapped = sorted(mapping)
    kinds = {'canonical': st.sampled_from(LANDMARKS).map(lambda s: (s, s))}
    if prefix:
        kinds['prefixed'] = st.sampled_from(LANDMARKS).map(lambda s: (prefix + s, s))
    if mapped:
        kinds['mapped'] = st.sampled_from(mapped).map(lambda s: (s, mapping[s]))
        if prefix:
            kinds['prefixed mapped'] = st.sampled_from(mapped).map(
                lambda s: (prefix + s, mapping[s]))
    kinds['unknown'] = st.one_of(THEIR_LABELS, LABELS).filter(
        lambda s: not any(t in s for t in mapped + list(LANDMARKS))).map(lambda s: (s, None))
    kind = data.draw(st.sampled_from(sorted(kinds)), label='kind')
    label, canonical = data.draw(kinds[kind], label='label')
    if kind == 'prefixed' and prefix + canonical in mapping:
        canonical = mapping[prefix + canonical]  # the whole label is mapped: the map wins
    index = resolver(label)
    assert index == (-1 if canonical is None else _LANDMARK_INDEX[canonical]), kind
    assert resolver(label) == index  # cached: the same answer
    assert cv.LabelResolver(mapping, prefix)(label) == index  # fresh: the same answer
    # Any label at all: an index or -1, the same from a fresh resolver.
    other = data.draw(LABELS, label='any label')
    assert -1 <= resolver(other) < len(LANDMARKS)
    assert resolver(other) == cv.LabelResolver(mapping, prefix)(other)


# ------------------------------------------------------------------------ markers_from_parsed

@st.composite
def labelled_frames(draw, frames=True, coords=COORDS, unknown=True):
    """
    Draw (parsed record, label_source, label_map, prefix, unit_scale).

    The record is built from a MarkerArray by ``parsed_from_msg`` (all markers ADD); labels
    are canonical, prefixed, mapped or unknown, sometimes repeated; the other label field
    holds noise.
    """
    mapping = draw(label_maps())
    prefix = draw(PREFIXES)
    source = draw(st.sampled_from(['ns', 'text']))
    scale = draw(st.one_of(st.sampled_from([1.0, 0.001, 0.01]), st.floats(1e-6, 1.0)))
    kinds = [st.sampled_from(LANDMARKS), st.sampled_from(LANDMARKS).map(lambda s: prefix + s)]
    if mapping:
        kinds.append(st.sampled_from(list(mapping)))
    if unknown:
        kinds.append(THEIR_LABELS)
    label_st = st.one_of(*kinds)
    frame_id = draw(st.sampled_from(['mocap', 'world']))
    msg = MarkerArray()
    for _ in range(draw(st.integers(0, 40))):
        m = Marker(action=Marker.ADD)
        m.header.frame_id = frame_id
        if frames and msg.markers and draw(st.integers(0, 15)) == 0:
            m.header.frame_id = 'camera'
        label = draw(label_st)
        setattr(m, source, label)
        setattr(m, 'text' if source == 'ns' else 'ns', draw(LABELS))
        p = m.pose.position
        p.x, p.y, p.z = draw(coords), draw(coords), draw(coords)
        msg.markers.append(m)
    return parsed_from_msg(msg), source, mapping, prefix, scale


def reference_markers(parsed, source, mapping, prefix, scale):
    """Return (markers, {report field: set}) by the documented rules, marker by marker."""
    labels = parsed.ns if source == 'ns' else parsed.text
    out = np.full((len(LANDMARKS), 3), np.nan)
    report = {k: set() for k in ('unknown', 'duplicates', 'nonfinite', 'other_frame',
                                 'missing')}
    found = {}
    for k, label in enumerate(labels):
        if parsed.frame_ids[k] != parsed.frame_id:
            report['other_frame'].add(label)
            continue
        index = cv.LabelResolver(mapping, prefix)(label)
        if index < 0:
            report['unknown'].add(label)
        else:
            found.setdefault(index, []).append(k)
    with np.errstate(over='ignore', invalid='ignore'):
        for index, rows in found.items():
            if len(rows) > 1:
                report['duplicates'].add(LANDMARKS[index])
                continue
            value = parsed.positions[rows[0]] * scale
            if np.isfinite(value).all():
                out[index] = value
            else:
                report['nonfinite'].add(LANDMARKS[index])
    report['missing'] = {LANDMARKS[i] for i in range(len(LANDMARKS))
                         if not np.isfinite(out[i]).all()}
    return out, report


def convert(parsed, source, mapping, prefix, scale, out=None):
    """Return markers_from_parsed's (markers, report) for one drawn frame."""
    with np.errstate(over='ignore', invalid='ignore'):
        return cv.markers_from_parsed(parsed, source, label_map=mapping, label_prefix=prefix,
                                      unit_scale=scale, out=out)


def assert_rows_all_or_nothing(markers):
    """Assert each row is all finite or all NaN (a NaN or inf never becomes a number)."""
    finite = np.isfinite(markers)
    assert (finite.all(axis=1) | np.isnan(markers).all(axis=1)).all()


@settings(BASE, max_examples=120)
@given(labelled_frames())
def test_markers_from_parsed_follows_the_documented_rules(case):
    parsed, source, mapping, prefix, scale = case
    garbage = np.full((len(LANDMARKS), 3), 1234.5)
    markers, report = convert(parsed, source, mapping, prefix, scale, out=garbage)
    assert markers is garbage and markers.shape == (len(LANDMARKS), 3)
    expected, expected_report = reference_markers(parsed, source, mapping, prefix, scale)
    assert np.array_equal(_bits(markers), _bits(expected))
    for name, values in expected_report.items():
        assert set(getattr(report, name)) == values, name
    assert len(report.duplicates) == len(set(report.duplicates))
    assert_rows_all_or_nothing(markers)
    assert report.label_problems == bool(
        report.unknown or report.duplicates or report.nonfinite or report.other_frame)


@settings(BASE, max_examples=80)
@given(labelled_frames(), labelled_frames())
def test_label_plan_cache_gives_the_uncached_result(case, other):
    """With the node's LabelPlanCache, every frame converts as without it (layout changes)."""
    cache = cv.LabelPlanCache()
    resolvers = {}
    for parsed, source, mapping, prefix, scale in (case, other, case, case, other):
        key = (tuple(mapping.items()) if isinstance(mapping, dict) else tuple(mapping),
               prefix)
        resolver = resolvers.setdefault(key, cv.LabelResolver(mapping, prefix))
        with np.errstate(over='ignore', invalid='ignore'):
            expected, expected_report = cv.markers_from_parsed(
                parsed, source, resolver=resolver, unit_scale=scale)
            markers, report = cv.markers_from_parsed(
                parsed, source, resolver=resolver, unit_scale=scale, cache=cache)
        assert np.array_equal(_bits(markers), _bits(expected))
        assert report == expected_report


@settings(BASE, max_examples=60)
@given(labelled_frames(coords=st.floats(-1e3, 1e3)), st.floats(1e-6, 1.0))
def test_unit_scale_scales_every_published_marker(case, scale):
    parsed, source, mapping, prefix, _ = case
    ones, _ = convert(parsed, source, mapping, prefix, 1.0)
    scaled, _ = convert(parsed, source, mapping, prefix, scale)
    present = np.isfinite(ones).all(axis=1)
    assert (np.isfinite(scaled).all(axis=1) == present).all()
    raw = np.full((len(LANDMARKS), 3), np.nan)
    for k, label in enumerate(parsed.ns if source == 'ns' else parsed.text):
        index = cv.LabelResolver(mapping, prefix)(label)
        if index >= 0 and present[index] and parsed.frame_ids[k] == parsed.frame_id:
            raw[index] = parsed.positions[k]
    # One multiply per coordinate, as documented: metres = source unit * unit_scale.
    assert np.array_equal(_bits(scaled[present]), _bits(raw[present] * scale))
    assert np.array_equal(_bits(ones[present]), _bits(raw[present]))


@settings(BASE, max_examples=60)
@given(labelled_frames(frames=False), st.data())
def test_duplicates_are_missing_and_unknown_labels_are_ignored(case, data):
    parsed, source, mapping, prefix, scale = case
    base, base_report = convert(parsed, source, mapping, prefix, scale)
    labels = list(parsed.ns if source == 'ns' else parsed.text)
    positions = [tuple(p) for p in parsed.positions]
    # Unknown labels with any position (NaN too), inserted anywhere: nothing changes but the
    # report's unknown list.
    unknown = data.draw(st.lists(st.tuples(THEIR_LABELS, st.tuples(COORDS, COORDS, COORDS)),
                                 max_size=6), label='unknown')
    unknown = [(t, p) for t, p in unknown if cv.LabelResolver(mapping, prefix)(t) < 0]
    for label, position in unknown:
        at = data.draw(st.integers(1 if labels else 0, len(labels)), label='insert at')
        labels.insert(at, label)
        positions.insert(at, position)
    more = _record(parsed, source, labels, positions)
    markers, report = convert(more, source, mapping, prefix, scale)
    assert np.array_equal(markers, base, equal_nan=True)
    assert set(report.unknown) == set(base_report.unknown) | {t for t, _ in unknown}
    # A canonical label given twice (the copy finite, anywhere): that landmark is missing.
    name = data.draw(st.sampled_from(LANDMARKS), label='duplicated')
    labels += [name, name]
    positions += [(0.01, 0.02, 0.03), (0.01, 0.02, 0.03)]
    order = data.draw(st.permutations(range(len(labels))), label='order')
    twice = _record(parsed, source, [labels[i] for i in order],
                    [positions[i] for i in order])
    markers, report = convert(twice, source, mapping, prefix, scale)
    index = _LANDMARK_INDEX[name]
    if cv.LabelResolver(mapping, prefix)(name) == index:
        assert np.isnan(markers[index]).all()
        assert name in report.duplicates and name in report.missing
    assert_rows_all_or_nothing(markers)


def _record(parsed, source, labels, positions):
    """Return a record like ``parsed`` (same frame) with other labels and positions."""
    msg = MarkerArray()
    for label, (x, y, z) in zip(labels, positions):
        m = Marker(action=Marker.ADD)
        m.header.frame_id = parsed.frame_id or 'mocap'
        setattr(m, source, label)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
        msg.markers.append(m)
    return parsed_from_msg(msg)


@settings(BASE, max_examples=60)
@given(labelled_frames(unknown=False, coords=st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308]), st.floats())))
def test_nonfinite_coordinates_never_become_numbers(case):
    parsed, source, mapping, prefix, scale = case
    markers, report = convert(parsed, source, mapping, prefix, scale)
    assert_rows_all_or_nothing(markers)
    labels = parsed.ns if source == 'ns' else parsed.text
    with np.errstate(over='ignore', invalid='ignore'):
        for k, label in enumerate(labels):
            index = cv.LabelResolver(mapping, prefix)(label)
            if (index >= 0 and parsed.frame_ids[k] == parsed.frame_id
                    and not np.isfinite(parsed.positions[k] * scale).all()):
                assert not np.isfinite(markers[index]).any()
    assert not (set(report.nonfinite) - set(report.missing))


# ------------------------------------------------------------------------------ outputs

@functools.lru_cache(maxsize=1)
def _pipeline_and_frames():
    """Return (HandPipeline identified on a simulated S1, 40 simulated D2 frames)."""
    s1 = simulate('S1', duration=0.5, seed=21)
    cal = identify_reference(s1.markers, s1.hand_length, 'right')
    return HandPipeline(cal), simulate('D2', duration=0.4, seed=21).markers


@settings(BASE, max_examples=40)
@given(st.data())
def test_broken_frames_never_publish_a_nonfinite_number(data):
    pipeline, frames = _pipeline_and_frames()
    frame = frames[data.draw(st.integers(0, len(frames) - 1), label='frame')].copy()
    n = len(LANDMARKS)
    for index in data.draw(st.lists(st.integers(0, n - 1), max_size=10), label='broken'):
        kind = data.draw(st.sampled_from(['nan', 'inf', 'far', 'jitter', 'swap']),
                         label='how')
        if kind == 'nan':
            frame[index] = np.nan
        elif kind == 'inf':
            frame[index, data.draw(st.integers(0, 2))] = data.draw(
                st.sampled_from([math.inf, -math.inf, 1e308]))
        elif kind == 'far':
            frame[index] = data.draw(st.tuples(*[st.floats(-1e6, 1e6)] * 3))
        elif kind == 'jitter':
            frame[index] += data.draw(st.tuples(*[st.floats(-0.05, 0.05)] * 3))
        else:
            other = data.draw(st.integers(0, n - 1))
            frame[[index, other]] = frame[[other, index]]
    try:
        with np.errstate(all='ignore'):
            result = pipeline.process(frame[None])
    except ValueError as exc:  # documented: a BH cluster metres wide (millimetres?)
        assert 'millimetres' in str(exc)
        return  # the node drops such a frame: nothing is published
    names = prefixed_joint_names('rh_')
    msg = cv.joint_state_from_result(result, (1, 2), 'rh_')
    if msg is not None:
        assert np.isfinite(msg.position).all()
        assert len(msg.name) == len(msg.position) == len(set(msg.name))
        assert set(msg.name) <= set(names)
    for tf in cv.transforms_from_result(result, (1, 2), 'mocap', 'rh_'):
        t, r = tf.transform.translation, tf.transform.rotation
        values = [t.x, t.y, t.z, r.x, r.y, r.z, r.w]
        assert all(math.isfinite(v) for v in values)
        assert abs(math.sqrt(r.x ** 2 + r.y ** 2 + r.z ** 2 + r.w ** 2) - 1.0) < 1e-6
    estimated = cv.marker_array_from_result(result, frame, (1, 2), 'mocap')
    for marker in estimated.markers:
        assert all(math.isfinite(v) for p in marker.points for v in (p.x, p.y, p.z))
