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
The one boundary between ROS messages and the core's numpy arrays.

Everything the node publishes or reads is converted here and nowhere else, and this module
is the one place that knows the ROS quaternion order (x, y, z, w).

Input: a :class:`hand_kinematics.ros.marker_reader.ParsedMarkers` record (from the raw CDR
reader or from a deserialised ``visualization_msgs/MarkerArray``, or from a
``mocap4r2_msgs/Markers`` by :func:`parsed_from_mocap4r2`) becomes a (25, 3) array of
canonical markers (metres, NaN where missing) and a :class:`MarkerReport` of what was wrong
with the labels. The label is the marker's ``ns`` or ``text``, resolved by the one rule of
:mod:`hand_kinematics.labels` (``LabelResolver``, the same as every file reader's; written
down in docs/conventions.md, "Labels").
Marker actions are honoured (:func:`live_markers`): the array is applied in order, as rviz
does, so a DELETE removes the earlier marker of its ``ns`` and ``id``, a DELETEALL every
earlier marker (of its ``ns`` if it has one), and neither is itself a measurement; the
positions are in the frame of the first live marker.

Output: ``sensor_msgs/JointState`` (only the joints of valid digits, never NaN),
``geometry_msgs/TransformStamped`` lists for TF, and the ``~/markers_estimated``
``visualization_msgs/MarkerArray``.
"""

from dataclasses import dataclass, field
from typing import List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, TransformStamped
from hand_kinematics.labels import LabelResolver, parse_label_map  # noqa: F401
from hand_kinematics.mocap_labels import marker_label
from hand_kinematics.model.names import CORS, LANDMARKS, prefixed_joint_names
from hand_kinematics.pipeline import HandResult
# The message-free half (also the offline bag writer's): re-exported here.
from hand_kinematics.published import (  # noqa: F401
    COLOURS, DIGIT_COR_INDICES, DIGIT_JOINT_SLICES, quaternions_from_matrices, SIZES,
    transform_poses_from_result, valid_joint_mask)
from hand_kinematics.ros.marker_reader import ParsedMarkers
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

#: A stamp: a ``builtin_interfaces/Time``, a ``(sec, nanosec)`` pair, or seconds.
Stamp = Union[Time, Tuple[int, int], float]


# ------------------------------------------------------------------------------- labels

@dataclass
class MarkerReport:
    """
    What was wrong with the labels and positions of one MarkerArray.

    Attributes
    ----------
    unknown : list of str
        Source labels that map to no canonical landmark (ignored).
    duplicates : list of str
        Canonical labels given by more than one marker (treated as missing).
    nonfinite : list of str
        Canonical labels with a NaN or infinite coordinate (treated as missing).
    other_frame : list of str
        Source labels whose ``header.frame_id`` differs from the frame of the first live
        marker (dropped).
    missing : list of str
        Canonical labels absent from the frame after all of the above.
    deleted : list of str
        Source labels of markers that are not measurements because of their action: the
        DELETE and DELETEALL markers themselves, and the markers earlier in the array that
        they remove (see :func:`markers_from_parsed`).
    bad_action : list of str
        Source labels of markers with an action other than ADD/MODIFY (0), DELETE (2) and
        DELETEALL (3) (ignored).
    live : int
        Markers that are measurements (ADD/MODIFY and not removed).
    frame_id : str
        ``header.frame_id`` of the first live marker (the frame of the positions; ``''``
        when there is none).
    stamp : tuple of int
        ``header.stamp`` (sec, nanosec) of the first live marker ((0, 0) when none).

    """

    unknown: list = field(default_factory=list)
    duplicates: list = field(default_factory=list)
    nonfinite: list = field(default_factory=list)
    other_frame: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    deleted: list = field(default_factory=list)
    bad_action: list = field(default_factory=list)
    live: int = 0
    frame_id: str = ''
    stamp: tuple = (0, 0)

    @property
    def label_problems(self) -> bool:
        """Return True if any label was unknown, duplicated, non-finite, in another frame."""
        return bool(self.unknown or self.duplicates or self.nonfinite or self.other_frame
                    or self.bad_action)


#: Marker actions (visualization_msgs/Marker).
ADD, DELETE, DELETEALL = 0, 2, 3
#: Labels longer than this (characters) are never resolved (always unknown): no label is
#: that long, and a source sending ever new long labels must not fill the resolver's cache.
MAX_LABEL_LENGTH = 256


def live_markers(parsed: ParsedMarkers) -> Tuple[Optional[List[int]], List[int], List[int]]:
    """
    Return which markers of a parsed MarkerArray are measurements, honouring their actions.

    A MarkerArray is applied in order, as rviz does: ADD/MODIFY (0) adds a marker; DELETE
    (2) removes the markers before it with the same ``ns`` and ``id``; DELETEALL (3) removes
    every marker before it, or, when its ``ns`` is not empty, those of that ``ns`` (the
    message definition). DELETE and DELETEALL markers are never measurements themselves, nor
    is a marker with any other action.

    Parameters
    ----------
    parsed : ParsedMarkers
        A record without ``actions`` (built by hand) counts as all ADD.

    Returns
    -------
    live : list of int or None
        Indices of the live markers in array order; None when every marker is a plain ADD
        (the usual case, nothing to remove).
    deleted : list of int
        Indices of the markers that are not measurements because of DELETE/DELETEALL.
    bad : list of int
        Indices of markers with an unknown action.

    """
    actions = getattr(parsed, 'actions', ())
    if len(actions) != len(parsed.ns) or not any(actions):
        return None, [], []
    ids = parsed.ids
    live, deleted, bad = [], [], []
    for k, action in enumerate(actions):
        if action == ADD:
            live.append(k)
            continue
        if action == DELETE:
            key = (parsed.ns[k], ids[k])
            removed = [i for i in live if (parsed.ns[i], ids[i]) == key]
        elif action == DELETEALL:
            ns = parsed.ns[k]
            removed = [i for i in live if not ns or parsed.ns[i] == ns]
        else:
            bad.append(k)
            continue
        if removed:
            gone = set(removed)
            live = [i for i in live if i not in gone]
        deleted.extend(removed)
        deleted.append(k)
    return live, sorted(deleted), bad


class _LabelPlan:
    """What a MarkerArray's labels, frames and actions decide, whatever its positions."""

    __slots__ = ('first', 'frame_id', 'live', 'deleted', 'bad_action', 'other_frame',
                 'unknown', 'duplicates', 'rows', 'targets', 'all_targets')

    def __init__(self, parsed: ParsedMarkers, labels: Sequence[str],
                 resolver: LabelResolver) -> None:
        frame_ids = getattr(parsed, 'frame_ids', None)
        live, deleted, bad = live_markers(parsed)
        self.deleted: List[str] = []
        self.bad_action: List[str] = []
        if live is None:
            order = range(len(labels))
            first = 0
        else:
            order = live
            first = live[0] if live else None
            self.deleted = [labels[k] for k in deleted]
            self.bad_action = [labels[k] for k in bad]
        self.first = first
        self.live = len(order)
        if first is None:
            frame_id = ''
        elif frame_ids is not None and first < len(frame_ids):
            frame_id = frame_ids[first]
        else:
            frame_id = parsed.frame_id
        self.frame_id = frame_id
        self.other_frame: List[str] = []
        self.unknown: List[str] = []
        seen = {}
        rows = []
        targets = []
        for k in order:
            label = labels[k]
            if frame_ids is not None and frame_ids[k] != frame_id:
                self.other_frame.append(label)
                continue
            if len(label) > MAX_LABEL_LENGTH:
                self.unknown.append(label)
                continue
            index = resolver(label)
            if index < 0:
                self.unknown.append(label)
                continue
            if index in seen:
                seen[index] += 1
                continue
            seen[index] = 1
            rows.append(k)
            targets.append(index)
        unique = [i for i, (k, t) in enumerate(zip(rows, targets)) if seen[t] == 1]
        self.rows = np.array([rows[i] for i in unique], dtype=np.intp)
        self.targets = np.array([targets[i] for i in unique], dtype=np.intp)
        self.duplicates = [LANDMARKS[i] for i, n in seen.items() if n > 1]


class LabelPlanCache:
    """
    The label plan of the last MarkerArray layout (:func:`markers_from_parsed`'s ``cache``).

    A mocap stream sends the same labels, frames, ids and actions every frame; with a cache,
    :func:`markers_from_parsed` resolves them once and then only copies the positions. The
    key holds every input of the plan (labels, frame ids, ids, actions, the label source and
    the resolver object), so a changed message or resolver is planned again.
    """

    def __init__(self) -> None:
        self._key: Optional[tuple] = None
        self._plan: Optional[_LabelPlan] = None

    def plan(self, parsed: ParsedMarkers, label_source: str, labels: Sequence[str],
             resolver: LabelResolver) -> _LabelPlan:
        """Return the plan of ``parsed`` (the cached one if its layout is the last one)."""
        frame_ids = getattr(parsed, 'frame_ids', None)
        key = (label_source, id(resolver), tuple(labels),
               None if frame_ids is None else tuple(frame_ids),
               tuple(getattr(parsed, 'actions', ())), tuple(getattr(parsed, 'ids', ())))
        if key != self._key or self._plan is None:
            self._plan = _LabelPlan(parsed, labels, resolver)
            self._key = key
            self._resolver = resolver  # keeps id(resolver) unique while it is cached
        return self._plan


def markers_from_parsed(parsed: ParsedMarkers, label_source: str = 'ns', label_map=(),
                        label_prefix: str = '', unit_scale: float = 1.0,
                        resolver: Optional[LabelResolver] = None,
                        out: Optional[np.ndarray] = None,
                        cache: Optional[LabelPlanCache] = None
                        ) -> Tuple[np.ndarray, MarkerReport]:
    """
    Convert one parsed MarkerArray into the canonical (25, 3) marker array.

    Only live markers are measurements (:func:`live_markers`: DELETE and DELETEALL are
    honoured); the positions are in the frame of the first live marker, and live markers
    in another frame are dropped. Labels longer than :data:`MAX_LABEL_LENGTH` are unknown.

    Parameters
    ----------
    parsed : ParsedMarkers
        From ``marker_reader.parse_marker_array`` or ``parsed_from_msg``.
    label_source : {'ns', 'text'}
        Which marker field carries the label.
    label_map : sequence of str or mapping
        ``'their_label=canonical'`` entries (ignored when ``resolver`` is given).
    label_prefix : str
        Prefix stripped from labels (ignored when ``resolver`` is given).
    unit_scale : float
        Factor from the source unit to metres (1.0; 0.001 for millimetres).
    resolver : LabelResolver, optional
        A prepared resolver (the node keeps one; faster than re-parsing ``label_map``).
    out : ndarray, shape (25, 3), optional
        Array to fill (e.g. a ring-buffer slot); a new one is allocated if omitted.
    cache : LabelPlanCache, optional
        Keeps the label plan of the last layout (the node keeps one): the same result,
        without resolving the labels again while they repeat.

    Returns
    -------
    markers : ndarray, shape (25, 3)
        Positions (m) in ``report.frame_id``, ``LANDMARKS`` order; NaN where missing.
    report : MarkerReport

    """
    if label_source not in ('ns', 'text'):
        raise ValueError(f"label_source must be 'ns' or 'text', got {label_source!r}")
    if resolver is None:
        resolver = LabelResolver(label_map, label_prefix)
    labels = parsed.ns if label_source == 'ns' else parsed.text
    positions = np.asarray(parsed.positions, dtype=float).reshape(-1, 3)
    plan = (_LabelPlan(parsed, labels, resolver) if cache is None
            else cache.plan(parsed, label_source, labels, resolver))
    markers = np.full((len(LANDMARKS), 3), np.nan) if out is None else out
    markers.fill(np.nan)
    first = plan.first
    stamps = getattr(parsed, 'stamps', None)
    if first is None:
        stamp = (0, 0)
    elif stamps is not None and first < len(stamps):
        stamp = (int(stamps[first][0]), int(stamps[first][1]))
    else:
        stamp = (int(parsed.stamp_sec), int(parsed.stamp_nanosec))
    report = MarkerReport(unknown=list(plan.unknown), duplicates=list(plan.duplicates),
                          other_frame=list(plan.other_frame), deleted=list(plan.deleted),
                          bad_action=list(plan.bad_action), live=plan.live,
                          frame_id=plan.frame_id, stamp=stamp)
    if len(plan.rows):
        values = positions[plan.rows] * unit_scale
        finite = np.isfinite(values).all(axis=1)
        if finite.all():
            markers[plan.targets] = values
        else:
            markers[plan.targets[finite]] = values[finite]
            report.nonfinite = [LANDMARKS[i] for i in plan.targets[~finite]]
    present = np.isfinite(markers).all(axis=1)
    if not present.all():
        report.missing = [LANDMARKS[i] for i in np.flatnonzero(~present)]
    return markers, report


class MocapParsed(NamedTuple):
    """
    A ``mocap4r2_msgs/Markers`` message as the MarkerArray path reads it.

    Attributes
    ----------
    parsed : ParsedMarkers
        The markers that have a label (``ns`` and ``text`` both hold it), with the message's
        ``header`` stamp and frame for each; ``ids`` are the ``marker_index`` values.
    unknown_indices : tuple of int
        ``marker_index`` of the markers without a name to use whose index is not in the
        index map (left out of ``parsed``), in message order, each once.

    """

    parsed: ParsedMarkers
    unknown_indices: Tuple[int, ...]


def parsed_from_mocap4r2(msg: object, index_map: Mapping) -> MocapParsed:
    """
    Read a deserialised ``mocap4r2_msgs/msg/Markers`` into the MarkerArray path's record.

    Each marker's label is its name or its index through ``index_map``
    (:func:`hand_kinematics.mocap_labels.marker_label`); the frame and stamp of every marker
    are the message's ``header``. The result goes through :func:`markers_from_parsed` with
    ``label_source='ns'``, exactly as a MarkerArray does.

    Parameters
    ----------
    msg : mocap4r2_msgs.msg.Markers
        The message (any object with ``header`` and ``markers``, each marker with
        ``id_type``, ``marker_index``, ``marker_name`` and ``translation``).
    index_map : mapping
        ``{marker_index: label}`` (``mocap_labels.parse_index_map``).

    Returns
    -------
    MocapParsed
        The record (positions (K, 3) in the message's unit, normally metres) and the unknown
        indices.

    """
    header = msg.header
    stamp = (int(header.stamp.sec), int(header.stamp.nanosec))
    frame_id = header.frame_id
    labels = []
    ids = []
    positions = []
    unknown = {}
    for marker in msg.markers:
        label = marker_label(marker.id_type, marker.marker_index, marker.marker_name, index_map)
        if label is None:
            unknown.setdefault(int(marker.marker_index), None)
            continue
        labels.append(label)
        ids.append(int(marker.marker_index))
        p = marker.translation
        positions.append((p.x, p.y, p.z))
    count = len(labels)
    parsed = ParsedMarkers(
        stamp[0], stamp[1], frame_id, labels, list(labels),
        np.array(positions, dtype=np.float64).reshape(count, 3), [frame_id] * count,
        tuple(ids), (), np.tile(np.array(stamp, dtype=np.int64), (count, 1)))
    return MocapParsed(parsed, tuple(unknown))


# ------------------------------------------------------------------------------- rotations

def quaternion_from_matrix(R: np.ndarray) -> Tuple[float, float, float, float]:
    """Return the unit quaternion ``(x, y, z, w)`` (ROS order, w >= 0) of a 3x3 rotation."""
    return tuple(float(v) for v in quaternions_from_matrices(np.asarray(R)[:3, :3]))


# ------------------------------------------------------------------------------- messages

def to_time(stamp: Stamp) -> Time:
    """Return a ``builtin_interfaces/Time`` from a Time, a ``(sec, nanosec)`` pair or seconds."""
    if isinstance(stamp, Time):
        return stamp
    if isinstance(stamp, (tuple, list)):
        return Time(sec=int(stamp[0]), nanosec=int(stamp[1]))
    seconds = float(stamp)
    sec = int(np.floor(seconds))
    return Time(sec=sec, nanosec=min(int(round((seconds - sec) * 1e9)), 999999999))


def transform_from_matrix(T: np.ndarray, stamp: Stamp, parent: str, child: str,
                          quaternion: Optional[Sequence[float]] = None) -> TransformStamped:
    """Return a ``TransformStamped`` of the 4x4 pose ``T`` of ``child`` in ``parent``."""
    msg = TransformStamped()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = parent
    msg.child_frame_id = child
    tr = msg.transform.translation
    tr.x, tr.y, tr.z = (float(v) for v in T[:3, 3])
    x, y, z, w = quaternion if quaternion is not None else quaternion_from_matrix(T[:3, :3])
    rot = msg.transform.rotation
    rot.x, rot.y, rot.z, rot.w = float(x), float(y), float(z), float(w)
    return msg


def joint_state_from_result(result: HandResult, stamp: Stamp, prefix: str, index: int = 0,
                            names: Optional[Sequence[str]] = None) -> Optional[JointState]:
    """
    Return the ``JointState`` of one frame: only the joints of valid digits, never NaN.

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``.
    stamp : builtin_interfaces.msg.Time or (sec, nanosec) or float
        The incoming marker stamp.
    prefix : str
        Joint name prefix (``'rh_'``).
    index : int
        Frame of ``result``.
    names : sequence of str, optional
        Precomputed ``prefixed_joint_names(prefix)``.

    Returns
    -------
    sensor_msgs.msg.JointState or None
        None if no digit is valid. ``header.frame_id`` is empty; velocities and efforts are
        empty; positions are radians in ``prefixed_joint_names`` order (invalid digits left
        out).

    """
    mask = valid_joint_mask(result, index)
    if not mask.any():
        return None
    if names is None:
        names = prefixed_joint_names(prefix)
    msg = JointState()
    msg.header.stamp = to_time(stamp)
    if mask.all():
        msg.name = list(names)
        msg.position = result.q[index].tolist()
    else:
        rows = np.flatnonzero(mask)
        msg.name = [names[i] for i in rows]
        msg.position = result.q[index, rows].tolist()
    return msg


def bh_transform(bh2w: np.ndarray, stamp: Stamp, frame_id: str, prefix: str) -> TransformStamped:
    """Return the ``{marker frame} -> {prefix}bh`` transform of a 4x4 {BH} pose."""
    return transform_from_matrix(bh2w, stamp, frame_id, prefix + 'bh')


def _transform_from_pose(stamp, parent, child, pose):
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    tr = msg.transform.translation
    rot = msg.transform.rotation
    tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w = pose.tolist()
    return msg


def transforms_from_result(result: HandResult, stamp: Stamp, frame_id: str, prefix: str,
                           index: int = 0, cor_frames: Optional[Sequence[str]] = None,
                           cor2bh: Optional[np.ndarray] = None) -> List[TransformStamped]:
    """
    Return the TF transforms of one frame, for ONE ``sendTransform`` call.

    ``{frame_id} -> {prefix}bh`` when the BH cluster is valid, then ``{prefix}bh ->
    {prefix}cor_<cor>`` for the CoRs of every valid digit, with the rotation of that joint's
    skeletal frame (``result.cor2bh``: x along the distal bone, z the flexion axis).

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``.
    stamp : builtin_interfaces.msg.Time or (sec, nanosec) or float
        The incoming marker stamp.
    frame_id : str
        The marker frame.
    prefix : str
        TF frame prefix (``'rh_'``).
    index : int
        Frame of ``result``.
    cor_frames : sequence of str, optional
        Precomputed child frame names, ``CORS`` order.
    cor2bh : ndarray, shape (N, 15, 4, 4), optional
        The CoR frames to publish (see :func:`transform_poses_from_result`).

    Returns
    -------
    list of geometry_msgs.msg.TransformStamped

    """
    slots, poses = transform_poses_from_result(result, index, cor2bh)
    if poses is None:
        return []
    stamp = to_time(stamp)
    if cor_frames is None:
        cor_frames = [f'{prefix}cor_{c}' for c in CORS]
    parent = prefix + 'bh'
    out = [_transform_from_pose(stamp, frame_id, parent, poses[0])]
    out += [_transform_from_pose(stamp, parent, cor_frames[slot], pose)
            for slot, pose in zip(slots, poses[1:])]
    return out


def _sphere_list(ns, points, stamp, frame_id):
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = frame_id
    marker.ns = ns
    marker.id = 0
    marker.type = Marker.SPHERE_LIST
    pts = points[np.isfinite(points).all(axis=1)]
    if len(pts) == 0:
        marker.action = Marker.DELETE
        return marker
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    size = SIZES[ns]
    marker.scale.x = marker.scale.y = marker.scale.z = size
    r, g, b, a = COLOURS[ns]
    marker.color = ColorRGBA(r=r, g=g, b=b, a=a)
    marker.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
    return marker


def marker_array_from_result(result: HandResult, markers: np.ndarray, stamp: Stamp,
                             frame_id: str, index: int = 0) -> MarkerArray:
    """
    Return the ``~/markers_estimated`` MarkerArray of one frame (in the marker frame).

    Three SPHERE_LIST markers: namespace ``measured`` (the measured markers, blue),
    ``estimated`` (X-hat reconstructed from q by the calibrated model, orange) and ``cors``
    (centres of rotation, red). A namespace with no point is sent as a DELETE.

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``.
    markers : ndarray, shape (25, 3)
        The measured markers of that frame (m).
    stamp : builtin_interfaces.msg.Time or (sec, nanosec) or float
        The incoming marker stamp.
    frame_id : str
        The marker frame.
    index : int
        Frame of ``result``.

    Returns
    -------
    visualization_msgs.msg.MarkerArray

    """
    stamp = to_time(stamp)
    msg = MarkerArray()
    msg.markers = [
        _sphere_list('measured', np.asarray(markers, dtype=float), stamp, frame_id),
        _sphere_list('estimated', result.markers_hat[index], stamp, frame_id),
        _sphere_list('cors', result.cors[index], stamp, frame_id),
    ]
    return msg


def marker_array_from_positions(positions: np.ndarray, labels: Sequence[str], stamp: Stamp,
                                frame_id: str, label_source: str = 'ns') -> MarkerArray:
    """
    Build a MarkerArray with one SPHERE marker per labelled position (tests, simulators).

    Parameters
    ----------
    positions : ndarray, shape (K, 3)
        Marker positions.
    labels : sequence of str
        Label of each marker.
    stamp : builtin_interfaces.msg.Time or (sec, nanosec) or float
        Stamp of every marker header.
    frame_id : str
        Frame of every marker header.
    label_source : {'ns', 'text'}
        Field that carries the label.

    Returns
    -------
    visualization_msgs.msg.MarkerArray

    """
    stamp = to_time(stamp)
    out = MarkerArray()
    for k, (label, p) in enumerate(zip(labels, np.asarray(positions, dtype=float))):
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        if label_source == 'ns':
            m.ns = label
        else:
            m.text = label
        m.id = k
        m.type = Marker.SPHERE
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.01
        m.color.a = 1.0
        out.markers.append(m)
    return out


__all__ = [
    'ADD', 'COLOURS', 'DELETE', 'DELETEALL', 'DIGIT_COR_INDICES', 'DIGIT_JOINT_SLICES',
    'LabelResolver', 'live_markers', 'MAX_LABEL_LENGTH', 'MarkerReport', 'bh_transform',
    'joint_state_from_result', 'marker_array_from_positions',
    'LabelPlanCache', 'marker_array_from_result', 'markers_from_parsed', 'parse_label_map',
    'quaternion_from_matrix', 'quaternions_from_matrices', 'to_time', 'transform_from_matrix',
    'transform_poses_from_result', 'transforms_from_result', 'valid_joint_mask',
]
