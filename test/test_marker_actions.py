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
Marker actions and the reader's limits, without DDS (issue 11, defects 7 and 8).

Both readers return every marker with its id, action and stamp; the conversions apply the
array in order (DELETE by ns and id, DELETEALL of everything before it or of its ns); labels
longer than ``MAX_LABEL_LENGTH`` are never resolved (so never cached); the cached reader keeps
no layout of a buffer above ``max_cached_bytes``. The node-side checks over DDS are in
``test_node_input.py``.
"""

from hand_kinematics.model.names import LANDMARKS
from hand_kinematics.ros import conversions as cv
from hand_kinematics.ros.frame_buffer import FrameBuffer, Recording
from hand_kinematics.ros.marker_reader import (
    declared_marker_count, MarkerArrayReader, parse_marker_array, parsed_from_msg)
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray


@pytest.fixture(scope='module')
def frame():
    """Return the markers (m) of one simulated D2 sample."""
    return simulate('D2', duration=0.1, rate=100.0, seed=3).markers[0]


def _array(frame, t=5.25):
    return cv.marker_array_from_positions(frame, LANDMARKS, t, 'mocap')


def _both(msg):
    """Return the records of the raw reader and of the deserialised path (asserted equal)."""
    raw = parse_marker_array(serialize_message(msg))
    ref = parsed_from_msg(msg)
    assert raw.ids == ref.ids and raw.actions == ref.actions
    np.testing.assert_array_equal(raw.stamps, ref.stamps)
    return raw


def test_readers_carry_ids_actions_and_stamps(frame):
    msg = _array(frame)
    msg.markers[3].action = Marker.DELETE
    msg.markers[4].header.stamp.sec = 77
    parsed = _both(msg)
    assert parsed.ids == tuple(range(len(LANDMARKS)))
    assert parsed.actions[3] == Marker.DELETE and parsed.actions.count(0) == len(LANDMARKS) - 1
    assert parsed.stamps.shape == (len(LANDMARKS), 2) and parsed.stamps.dtype == np.int64
    assert tuple(parsed.stamps[4]) == (77, 250000000)
    # The cached reader reads the stamps of a buffer like the last one at the cached offsets.
    reader = MarkerArrayReader()
    reader(serialize_message(msg))
    msg.markers[4].header.stamp.sec = 78
    again = reader(serialize_message(msg))
    assert reader.cached_reads == 1 and tuple(again.stamps[4]) == (78, 250000000)
    assert again.actions == parsed.actions


def test_delete_and_deleteall_in_array_order(frame):
    tip2, tip3 = LANDMARKS.index('Tip2'), LANDMARKS.index('Tip3')
    # A DELETE is no measurement (its position is ignored).
    msg = _array(frame)
    msg.markers[tip2].action = Marker.DELETE
    markers, report = cv.markers_from_parsed(_both(msg))
    assert np.isnan(markers[tip2]).all() and report.deleted == ['Tip2']
    assert 'Tip2' in report.missing and not report.label_problems
    # A DELETE removes the earlier marker of its ns and id, not another id.
    msg = _array(frame)
    msg.markers.append(Marker(ns='Tip3', id=tip3, action=Marker.DELETE))
    msg.markers.append(Marker(ns='Tip2', id=999, action=Marker.DELETE))
    markers, report = cv.markers_from_parsed(_both(msg))
    assert np.isnan(markers[tip3]).all()
    np.testing.assert_array_equal(markers[tip2], frame[tip2])
    assert report.live == len(LANDMARKS) - 1
    # DELETEALL first (no frame id, no stamp): the markers after it count, in their frame.
    msg = _array(frame)
    msg.markers.insert(0, Marker(action=Marker.DELETEALL))
    markers, report = cv.markers_from_parsed(_both(msg))
    np.testing.assert_array_equal(markers, frame)
    assert report.frame_id == 'mocap' and report.stamp == (5, 250000000)
    assert not report.other_frame
    # Stale markers, DELETEALL, the real ones: only the real ones.
    stale = _array(frame + 0.1, t=4.0)
    msg = _array(frame)
    msg.markers = list(stale.markers) + [Marker(action=Marker.DELETEALL)] + list(msg.markers)
    markers, report = cv.markers_from_parsed(_both(msg))
    np.testing.assert_array_equal(markers, frame)
    assert not report.duplicates and report.stamp == (5, 250000000)
    # DELETEALL with an ns removes that ns only (the message definition).
    msg = _array(frame)
    msg.markers.append(Marker(ns='Tip2', action=Marker.DELETEALL))
    markers, report = cv.markers_from_parsed(_both(msg))
    assert np.isnan(markers[tip2]).all() and np.isfinite(markers[tip3]).all()
    # Only deletes: no live marker.
    msg = _array(frame)
    for m in msg.markers:
        m.action = Marker.DELETEALL
    markers, report = cv.markers_from_parsed(_both(msg))
    assert report.live == 0 and np.isnan(markers).all() and report.frame_id == ''


def test_unknown_action_is_ignored_and_reported(frame):
    msg = _array(frame)
    msg.markers[0].action = 1   # deprecated
    msg.markers[1].action = 17
    markers, report = cv.markers_from_parsed(_both(msg))
    assert np.isnan(markers[:2]).all()
    assert report.bad_action == ['BH0', 'BHx'] and report.label_problems


def test_long_labels_are_unknown_and_not_cached(frame):
    long_labels = [f'{k}' + 'x' * cv.MAX_LABEL_LENGTH for k in range(50)]
    parsed = parsed_from_msg(cv.marker_array_from_positions(
        np.tile(frame[:1], (50, 1)), long_labels, 1.0, 'mocap'))
    resolver = cv.LabelResolver()
    markers, report = cv.markers_from_parsed(parsed, resolver=resolver)
    assert report.unknown == long_labels and np.isnan(markers).all()
    assert len(resolver._cache) == 0
    # A label of exactly MAX_LABEL_LENGTH is still resolved.
    label = 'y' * cv.MAX_LABEL_LENGTH
    cv.markers_from_parsed(parsed_from_msg(cv.marker_array_from_positions(
        frame[:1], [label], 1.0, 'mocap')), resolver=resolver)
    assert label in resolver._cache


def test_reader_keeps_no_layout_of_large_buffers(frame):
    small = serialize_message(_array(frame))
    big_msg = _array(frame)
    big_msg.markers[0].text = 'z' * 5000
    big = serialize_message(big_msg)
    reader = MarkerArrayReader(max_cached_bytes=len(small))
    reader(small)
    assert reader._layout is not None
    assert reader(big).text[0] == 'z' * 5000
    assert reader._layout is None
    reader(big)
    assert reader.full_parses == 3 and reader.cached_reads == 0


def test_declared_marker_count(frame):
    assert declared_marker_count(serialize_message(_array(frame))) == len(LANDMARKS)
    assert declared_marker_count(serialize_message(MarkerArray())) == 0
    assert declared_marker_count(b'\x00\x01') is None
    assert declared_marker_count(b'\x07\x07\x00\x00\x05\x00\x00\x00') is None
    assert declared_marker_count(b'\x00\x00\x00\x00\x00\x00\x01\x00') == 256


def test_frame_buffer_window_and_recording():
    buf = FrameBuffer(capacity=8, n_markers=2)
    for k in range(12):
        buf.next_slot()[:] = k
        buf.commit(k * 0.1)
    assert len(buf) == 8
    window = buf.window(0.25)
    assert [int(w[0, 0]) for w in window] == [9, 10, 11]
    slot = buf.next_slot()
    slot[:] = 99  # written, never committed: not in the buffer
    assert 99 not in buf.window(10.0)
    buf.clear()
    assert len(buf) == 0 and buf.window(1.0).shape == (0, 2, 3)
    rec = Recording(max_seconds=0.5)
    flags = [rec.append(np.full((25, 3), float(k)), k * 0.2) for k in range(6)]
    assert len(rec) == 3 and rec.truncated and flags == [False] * 3 + [True, False, False]
    assert rec.take().shape == (3, 25, 3)
