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
The ``markers`` subscription: MarkerArray (or mocap4r2 Markers) messages in, marker frames out.

The parameter ``input_type`` chooses the message type: ``marker_array``
(``visualization_msgs/MarkerArray``) or ``mocap4r2_markers`` (``mocap4r2_msgs/Markers``, the
mocap4r2 drivers; read as deserialised messages, converted at one boundary by
``conversions.parsed_from_mocap4r2`` into the record a MarkerArray gives, and from there on
the same path). ``mocap4r2_msgs`` is imported only for that input type.

For every message :class:`MarkerInput` reads the labels and positions (raw CDR bytes through
``marker_reader.MarkerArrayReader``, or a deserialised message), resolves the labels into
the next slot of the node's :class:`~hand_kinematics.ros.frame_buffer.FrameBuffer`, checks
the frame, and hands a usable frame to the node's callback with its stamp and marker frame.
A message that cannot be used is counted in the diagnostics under its reason and dropped:

============================  =========================================================
reason                        when
============================  =========================================================
``message too large``         more than ``MAX_MESSAGE_BYTES`` (1 MiB) serialised (raw
                              reader; refused before parsing)
``too many markers``          more than ``MAX_MARKERS`` (1024) markers
``frame_id too long``         the marker frame id is longer than ``MAX_FRAME_ID_BYTES``
``malformed message``         the CDR bytes do not parse
``empty MarkerArray``         no marker at all
``no live markers``           every marker is a DELETE/DELETEALL or deleted by one
``bad positions``             the conversion refused the positions
``millimetres?``              BH0-BHx longer than 0.5 "m" (set ``unit_scale``)
============================  =========================================================

A mocap4r2 marker without a name to use whose ``marker_index`` is not in
``marker_index_map`` is ignored, the rest of its message used; the indices are listed in a
throttled warning ("unknown labels (ignored): index 7 not in marker_index_map")
and in the diagnostics' unknown labels.

The node never stops on bad input, and what it keeps between messages is bounded whatever
a publisher sends (see ``marker_reader`` and the diagnostics).
"""

import math
import time
from typing import Any, Callable, Dict, Tuple, Union

from hand_kinematics.mocap_labels import parse_index_map
from hand_kinematics.pipeline import MAX_PLAUSIBLE_CLUSTER_EDGE
# The frame used when the markers have no header.frame_id.
from hand_kinematics.published import DEFAULT_FRAME
from hand_kinematics.ros import conversions
from hand_kinematics.ros.diagnostics import HandDiagnostics
from hand_kinematics.ros.frame_buffer import FrameBuffer
from hand_kinematics.ros.marker_reader import (
    declared_marker_count, MarkerArrayReader, MAX_FRAME_ID_BYTES, MAX_MARKERS,
    MAX_MESSAGE_BYTES, parsed_from_msg, ParsedMarkers)
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

__all__ = ['markers_type', 'MarkerInput', 'TIME_JUMP', 'UNKNOWN_INDEX']

#: A marker time that goes back more than this (s) empties the frame buffer.
TIME_JUMP = 1.0
#: An unknown mocap4r2 marker index as named among the unknown labels (log, diagnostics).
UNKNOWN_INDEX = 'index {} not in marker_index_map'

#: on_frame(markers (25, 3), stamp (sec, nanosec), time (s), marker frame).
FrameCallback = Callable[[np.ndarray, Tuple[int, int], float, str], None]


class MarkerInput:
    """
    The markers subscription of a node (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    cfg : dict
        The node's parameter values: ``input_type``, ``qos_depth``, ``qos_reliability``,
        ``fast_reader`` (read at construction), ``label_source``, ``unit_scale`` (read every
        frame), ``label_map``, ``label_prefix``, ``marker_index_map`` (see
        :meth:`update_labels`).
    buffer : FrameBuffer
        Receives every usable frame.
    diagnostics : HandDiagnostics
        Counts and reports.
    on_frame : callable
        Called with every usable frame (after it was committed to ``buffer``).

    """

    def __init__(self, node: Node, cfg: Dict[str, object], buffer: FrameBuffer,
                 diagnostics: HandDiagnostics, on_frame: FrameCallback) -> None:
        self._node = node
        self._cfg = cfg
        self._buffer = buffer
        self._diagnostics = diagnostics
        self._on_frame = on_frame
        self._mocap = cfg.get('input_type', 'marker_array') == 'mocap4r2_markers'
        self._fast = bool(cfg['fast_reader']) and not self._mocap
        self._reader = MarkerArrayReader(max_cached_bytes=MAX_MESSAGE_BYTES)
        self._resolver = self.make_resolver()
        self._index_map = self.make_index_map()
        self._plans = conversions.LabelPlanCache()
        self._frame_id = None
        self._empty_frame_warned = False
        reliability = (ReliabilityPolicy.RELIABLE if cfg['qos_reliability'] == 'reliable'
                       else ReliabilityPolicy.BEST_EFFORT)
        qos = QoSProfile(depth=int(cfg['qos_depth']), reliability=reliability)
        if self._mocap:
            self._sub = node.create_subscription(markers_type(), 'markers',
                                                 self.on_mocap_markers, qos)
        else:
            self._sub = node.create_subscription(MarkerArray, 'markers', self.on_markers, qos,
                                                 raw=self._fast)

    @property
    def topic(self) -> str:
        """Return the resolved markers topic."""
        return self._sub.topic_name

    @property
    def frame_id(self) -> str:
        """Return the marker frame of the last usable frame ('' before the first)."""
        return self._frame_id or ''

    def describe(self) -> str:
        """Return how the markers are read (for the start-up log)."""
        kind = 'mocap4r2_msgs/Markers' if self._mocap else 'MarkerArray'
        return (f'{self.topic} ({kind}, {self._cfg["qos_reliability"]}, depth '
                f'{self._cfg["qos_depth"]}, {"raw CDR reader" if self._fast else "messages"})')

    def make_resolver(self) -> conversions.LabelResolver:
        """Return the label resolver of ``label_map`` and ``label_prefix``."""
        entries = [e for e in (self._cfg.get('label_map') or []) if e]
        return conversions.LabelResolver(entries, self._cfg.get('label_prefix') or '')

    def make_index_map(self) -> Dict[int, str]:
        """Return ``{marker_index: label}`` of ``marker_index_map``."""
        return parse_index_map(self._cfg.get('marker_index_map') or [])

    def update_labels(self) -> None:
        """Resolve labels with the current ``label_map``, ``label_prefix``, index map."""
        self._resolver = self.make_resolver()
        self._index_map = self.make_index_map()

    def on_mocap_markers(self, msg: Any) -> None:
        """Read one ``mocap4r2_msgs/Markers`` into a frame (the MarkerArray path from there)."""
        t_start = time.perf_counter()
        diagnostics = self._diagnostics
        diagnostics.received()
        try:
            count = len(msg.markers)
        except (TypeError, AttributeError):
            count = None
        if count is not None and count > MAX_MARKERS:
            diagnostics.reject('too many markers', (
                f'dropped a Markers message of {count} markers (at most {MAX_MARKERS} are '
                'accepted)'))
            return
        try:
            mocap = conversions.parsed_from_mocap4r2(msg, self._index_map)
        except (ValueError, AttributeError, TypeError) as exc:
            diagnostics.reject('malformed message', f'dropped a malformed Markers: {exc}')
            return
        unknown = [UNKNOWN_INDEX.format(i) for i in mocap.unknown_indices]
        if not mocap.parsed.ns:
            if unknown:
                diagnostics.note_labels(conversions.MarkerReport(unknown=unknown))
            diagnostics.reject('empty MarkerArray', (
                'dropped a Markers message without a labelled marker' if count else
                'dropped an empty Markers message'))
            return
        self._process(mocap.parsed, 'Markers message', t_start, unknown)

    def on_markers(self, msg: Union[bytes, MarkerArray]) -> None:
        """Read one MarkerArray (raw CDR bytes with ``fast_reader``) into a frame."""
        t_start = time.perf_counter()
        diagnostics = self._diagnostics
        stats = diagnostics.stats
        diagnostics.received()
        if self._fast and len(msg) > MAX_MESSAGE_BYTES:
            stats.largest_refused = max(stats.largest_refused or 0, len(msg))
            diagnostics.reject('message too large', (
                f'dropped a MarkerArray of {len(msg)} bytes (the largest accepted is '
                f'{MAX_MESSAGE_BYTES} bytes)'))
            return
        try:
            count = declared_marker_count(msg) if self._fast else len(msg.markers)
        except (TypeError, AttributeError):
            count = None
        if count is not None and count > MAX_MARKERS:
            diagnostics.reject('too many markers', (
                f'dropped a MarkerArray of {count} markers (at most {MAX_MARKERS} are '
                'accepted)'))
            return
        try:
            parsed = self._reader(msg) if self._fast else parsed_from_msg(msg)
        except (ValueError, AttributeError, TypeError) as exc:
            diagnostics.reject('malformed message', f'dropped a malformed MarkerArray: {exc}')
            return
        if not parsed.ns:
            diagnostics.reject('empty MarkerArray', 'dropped an empty MarkerArray')
            return
        self._process(parsed, 'MarkerArray', t_start)

    def _process(self, parsed: ParsedMarkers, what: str, t_start: float,
                 unknown: Tuple[str, ...] = ()) -> None:
        """Convert a parsed message into a frame, check it, commit it, hand it on."""
        diagnostics = self._diagnostics
        stats = diagnostics.stats
        buffer = self._buffer
        try:
            markers, report = conversions.markers_from_parsed(
                parsed, self._cfg['label_source'], resolver=self._resolver,
                unit_scale=self._cfg['unit_scale'], out=buffer.next_slot(), cache=self._plans)
        except ValueError as exc:
            diagnostics.reject('bad positions', f'dropped a {what}: {exc}')
            return
        stats.deleted += len(report.deleted)
        if report.live == 0:
            diagnostics.reject('no live markers', (
                f'dropped a MarkerArray whose {len(parsed.ns)} markers are all DELETE/DELETEALL '
                'or deleted by one'))
            return
        report.unknown[:0] = unknown
        frame_id = report.frame_id
        if len(frame_id.encode('utf-8', 'replace')) > MAX_FRAME_ID_BYTES:
            diagnostics.reject('frame_id too long', (
                f'dropped a {what} whose header.frame_id has more than '
                f'{MAX_FRAME_ID_BYTES} bytes'))
            return
        if report.label_problems:
            diagnostics.note_labels(report)
        if not frame_id:
            frame_id = DEFAULT_FRAME
            if not self._empty_frame_warned:
                self._empty_frame_warned = True
                self._node.get_logger().warning(
                    f'markers have no header.frame_id; using {DEFAULT_FRAME!r}')
        # Millimetres given as metres: the BH cluster edge is metres long. (NaN where BH0 or
        # BHx is missing, and NaN > limit is False; positions are finite or NaN here.)
        edge = math.dist(markers[0], markers[1])
        if edge > MAX_PLAUSIBLE_CLUSTER_EDGE:
            stats.units_edge = edge
            diagnostics.reject('millimetres?', (
                f'dropped markers: BH0-BHx is {edge:.1f} m; the data look like millimetres? '
                'set unit_scale to 0.001'))
            return
        if frame_id != self._frame_id:
            if self._frame_id is not None:
                diagnostics.frame_changed(self._frame_id, frame_id)
                self._node.get_logger().warning(
                    f'marker frame changed from {self._frame_id[:80]!r} to {frame_id[:80]!r}: '
                    'TF parent follows it; the frame buffer is emptied',
                    throttle_duration_sec=1.0)
                buffer.clear()
            self._frame_id = frame_id
        sec, nanosec = report.stamp
        t = sec + nanosec * 1e-9 if (sec or nanosec) else time.monotonic()
        if t < buffer.last_time - TIME_JUMP:
            buffer.clear()
        buffer.commit(t)
        if report.missing:
            stats.missing += ~np.isfinite(markers).all(axis=1)
        stats.processed += 1
        self._on_frame(markers, (sec, nanosec), t, frame_id)
        stats.add_latency(time.perf_counter() - t_start)


def markers_type() -> type:
    """
    Return the ``mocap4r2_msgs/msg/Markers`` class (imported only for that input type).

    Raises
    ------
    ValueError
        If ``mocap4r2_msgs`` is not installed (the message says how to get it).

    """
    try:
        from mocap4r2_msgs.msg import Markers
    except ImportError as exc:
        raise ValueError(
            "input_type 'mocap4r2_markers' needs the mocap4r2_msgs package (on a ROS 2 distro: "
            'apt install ros-$ROS_DISTRO-mocap4r2-msgs, or rosdep install; the plain-Python '
            f'venv builds it in scripts/setup_venv.sh): {exc}') from None
    return Markers
