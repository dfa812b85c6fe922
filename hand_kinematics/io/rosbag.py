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
Marker trials from rosbag2 recordings of MarkerArray or mocap4r2 Markers messages.

The types are ``visualization_msgs/msg/MarkerArray`` and ``mocap4r2_msgs/msg/Markers``.

A lab records its motion-capture stream with ``ros2 bag record /markers``; the bag (its
folder, or one ``.db3`` / ``.mcap`` storage file) is read here with the pure-Python
``rosbags`` package, without ROS: no rclpy and no message packages are imported. The bag's
one marker topic is read (``topic=`` chooses one of several); a bag without one is refused
in one line that lists the topics and types it has.

Each message is one frame. Its time is the ``header.stamp`` of its first marker (of the
message, for ``Markers``) (s), or the bag's receive time when that stamp is zero; frames are
sorted by time. The label of each MarkerArray marker is its ``ns`` (default) or ``text``
field; the label of a ``Markers`` marker is its ``marker_name``, or its ``marker_index``
through ``index_map`` (the node's ``marker_index_map``; the rule:
:mod:`hand_kinematics.mocap_labels`; markers with an unknown index are ignored, the indices
logged once). Labels are resolved by the live node's own resolver
(:class:`hand_kinematics.labels.LabelResolver`, marker by marker and frame by frame), so a
bag recorded from the node's topic resolves offline as the node resolved it, given the same
``label_map`` and ``label_prefix``. Positions are ``pose.position`` times ``unit_scale``
(metres). A marker missing in a frame is NaN; two markers resolving to one label in a frame
are NaN in that frame; markers whose ``header.frame_id`` differs from the first marker's of
the bag are ignored. Each of these is logged once, with a count. A canonical label that no
frame gives is NaN throughout, with one warning line per digit; only a missing palm cluster
(BH0, BHx, BHy) is an error.

Messages are deserialised with the message definitions stored in the bag when it has them
(mcap; sqlite3 bags of version 9), else with the ``rosbags`` type store of the bag's ROS
distribution (the latest one if the bag does not name it), to which the ``mocap4r2_msgs``
definitions (:data:`MOCAP4R2_DEFINITIONS`, upstream's files, equal to
``interfaces/mocap4r2_msgs/msg/``: a test checks it) are added.
"""

import logging
import os
from pathlib import Path
from typing import List, Mapping, Optional, Tuple, Union

from hand_kinematics.labels import check_absent, LabelResolver, match_labels
from hand_kinematics.mocap_labels import IndexMapEntries, marker_label, parse_index_map
from hand_kinematics.model.names import LANDMARKS
import numpy as np

_LOG = logging.getLogger(__name__)

#: A file name: ``str`` or ``os.PathLike``.
PathLike = Union[str, os.PathLike]

#: The message types read.
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
MOCAP4R2_MARKERS = 'mocap4r2_msgs/msg/Markers'
MARKER_TYPES = (MARKER_ARRAY, MOCAP4R2_MARKERS)

#: The ``mocap4r2_msgs`` message definitions the type store needs for ``Markers`` (upstream
#: MOCAP4ROS2-Project/mocap4r2_msgs 0.0.3, Apache-2.0; the same text as
#: interfaces/mocap4r2_msgs/msg/*.msg).
MOCAP4R2_DEFINITIONS = {
    'mocap4r2_msgs/msg/Marker': (
        'int8 USE_NAME=0\n'
        'int8 USE_INDEX=1\n'
        'int8 USE_BOTH=2\n'
        '\n'
        'int8 id_type\n'
        'int32 marker_index\n'
        'string marker_name\n'
        'geometry_msgs/Point translation'),
    'mocap4r2_msgs/msg/Markers': (
        'std_msgs/Header header\n'
        'uint32 frame_number\n'
        'mocap4r2_msgs/Marker[] markers\n'),
}

#: Storage file extensions of rosbag2 (a bag folder holds one or more of them).
STORAGE_EXTENSIONS = ('.db3', '.mcap')

#: Marker fields that can carry the label.
LABEL_SOURCES = ('ns', 'text')

_DELETE_ACTIONS = (2, 3)  # visualization_msgs/Marker DELETE, DELETEALL


def _rosbags():
    try:
        from rosbags import rosbag2, typesys
    except ImportError:  # pragma: no cover - rosbags is a declared dependency of the tool
        raise ValueError('reading rosbag2 files needs the rosbags package '
                         '(pip install rosbags)') from None
    return rosbag2, typesys


def register_mocap4r2(typesys, store) -> None:
    """Add the ``mocap4r2_msgs`` Marker and Markers types to a rosbags type store."""
    types = {}
    for name, text in MOCAP4R2_DEFINITIONS.items():
        types.update(typesys.get_types_from_msg(text, name))
    store.register(types)


def _typestore(typesys, connection, distro):
    """Return a type store that deserialises ``connection`` (its own definition first)."""
    msgdef = connection.msgdef
    fmt = getattr(msgdef.format, 'name', '')
    if msgdef.data and fmt in ('MSG', 'IDL'):
        try:
            store = typesys.get_typestore(typesys.Stores.EMPTY)
            if fmt == 'MSG':
                store.register(typesys.get_types_from_msg(msgdef.data, connection.msgtype))
            else:
                store.register(typesys.get_types_from_idl(msgdef.data))
            store.get_msgdef(connection.msgtype)
            return store
        except Exception as exc:  # noqa: BLE001 - any parse failure: use a packaged store
            _LOG.debug('cannot use the message definition stored in the bag (%s)', exc)
    try:
        name = typesys.Stores(f'ros2_{distro}')
    except ValueError:
        name = typesys.Stores.LATEST
    store = typesys.get_typestore(name)
    if connection.msgtype == MOCAP4R2_MARKERS:
        register_mocap4r2(typesys, store)
    return store


def _open_reader(rosbag2, path):
    """Return an opened rosbags Reader of ``path`` (ValueError if it is not a rosbag2)."""
    path = Path(path)
    if path.is_dir():
        if not (path / 'metadata.yaml').is_file():
            raise ValueError(f'{path}: not a rosbag2 folder (no metadata.yaml)')
    elif path.suffix.lower() not in STORAGE_EXTENSIONS:
        raise ValueError(f'{path}: not a rosbag2 folder or storage file '
                         f'({", ".join(STORAGE_EXTENSIONS)})')
    try:
        reader = rosbag2.Reader(path)
        reader.open()
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises ReaderError, sqlite3, mcap errors
        raise ValueError(f'{path}: cannot read as rosbag2 ({exc})') from None
    return reader


def _topic_list(topics):
    """Return ``'topic (type), ...'`` of a bag's topics, or a phrase for none."""
    if not topics:
        return 'no topics at all'
    return ', '.join(f'{name} ({info.msgtype})' for name, info in sorted(topics.items()))


def _choose_topic(path, reader, topic):
    """Return the name, connections and message type of the marker topic to read."""
    topics = reader.topics
    kinds = ' or '.join(MARKER_TYPES)
    if topic is not None:
        if topic not in topics:
            raise ValueError(f'{path}: no topic {topic!r}; the bag has {_topic_list(topics)}')
        info = topics[topic]
        if info.msgtype not in MARKER_TYPES:
            raise ValueError(f'{path}: topic {topic!r} is {info.msgtype}, not {kinds}')
        return topic, info.connections, info.msgtype
    found = sorted(name for name, info in topics.items() if info.msgtype in MARKER_TYPES)
    if not found:
        raise ValueError(f'{path}: no marker topic ({kinds}); the bag has '
                         f'{_topic_list(topics)}')
    if len(found) > 1:
        raise ValueError(f'{path}: several marker topics {found}; choose one (topic=..., '
                         '--topic)')
    return found[0], topics[found[0]].connections, topics[found[0]].msgtype


def _array_frame(msg, receive_ns, label_source):
    """Return (time, labels, frame ids, positions) of a MarkerArray, None without markers."""
    markers = [m for m in msg.markers if m.action not in _DELETE_ACTIONS]
    if not markers:
        return None
    stamp = markers[0].header.stamp
    t = stamp.sec + stamp.nanosec * 1e-9 if (stamp.sec or stamp.nanosec) else receive_ns * 1e-9
    labels = [str(getattr(m, label_source)).strip() for m in markers]
    frame_ids = [m.header.frame_id for m in markers]
    xyz = np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z)
                    for m in markers], dtype=float)
    return t, labels, frame_ids, xyz


def _mocap_frame(msg, receive_ns, index_map, unknown):
    """Return (time, labels, frame ids, positions) of a Markers, None without a label."""
    labels = []
    xyz = []
    for m in msg.markers:
        label = marker_label(m.id_type, m.marker_index, m.marker_name, index_map)
        if label is None:
            unknown[int(m.marker_index)] = unknown.get(int(m.marker_index), 0) + 1
            continue
        labels.append(label)
        xyz.append((m.translation.x, m.translation.y, m.translation.z))
    if not labels:
        return None
    stamp = msg.header.stamp
    t = stamp.sec + stamp.nanosec * 1e-9 if (stamp.sec or stamp.nanosec) else receive_ns * 1e-9
    return t, labels, [msg.header.frame_id] * len(labels), np.array(xyz, dtype=float)


def _read_frames(path, reader, typesys, connections, msgtype, label_source, index_map):
    """
    Deserialise the frames of ``connections`` (messages of ``msgtype``).

    Returns
    -------
    frames : list of (float, list of str, list of str, ndarray (K, 3))
        Time (s), labels, frame ids and positions of each message, in bag order.
    empty : int
        Number of messages without markers (skipped).
    unknown : dict
        ``{marker_index: markers ignored}`` of ``Markers`` markers with an unknown index.

    """
    distro = getattr(reader, 'ros_distro', None) or ''
    stores = {c.id: _typestore(typesys, c, distro) for c in connections}
    frames = []
    empty = 0
    count = 0
    unknown = {}
    try:
        for connection, receive_ns, raw in reader.messages(connections=connections):
            count += 1
            msg = stores[connection.id].deserialize_cdr(raw, connection.msgtype)
            if msgtype == MOCAP4R2_MARKERS:
                frame = _mocap_frame(msg, receive_ns, index_map, unknown)
            else:
                frame = _array_frame(msg, receive_ns, label_source)
            if frame is None:
                empty += 1
            else:
                frames.append(frame)
    except Exception as exc:  # noqa: BLE001 - rosbags SerdeError, storage errors on bad data
        raise ValueError(f'{path}: cannot read message {count} of {msgtype} '
                         f'(truncated or corrupt data? {type(exc).__name__}: {exc})') from None
    return frames, empty, unknown


def _index_list(indices, most=40):
    """Return ``'3, 7, 12'`` of sorted indices (at most ``most``, then ``(+N more)``)."""
    ordered = sorted(indices)
    text = ', '.join(str(i) for i in ordered[:most])
    return text + (f' (+{len(ordered) - most} more)' if len(ordered) > most else '')


def read_rosbag(path: PathLike, topic: Optional[str] = None,
                label_map: Optional[Mapping] = None, label_source: str = 'ns',
                unit_scale: float = 1.0, label_prefix: str = '',
                index_map: IndexMapEntries = None) -> Tuple[np.ndarray, np.ndarray]:
    """
    Read the 25 canonical markers from a rosbag2 of MarkerArray or mocap4r2 Markers messages.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder (with ``metadata.yaml``) or one ``.db3`` / ``.mcap`` file.
    topic : str, optional
        The marker topic; default the only ``visualization_msgs/msg/MarkerArray`` or
        ``mocap4r2_msgs/msg/Markers`` topic of the bag.
    label_map : dict, optional
        ``{their_label: canonical_label}`` (``hand_kinematics.labels`` for the rule).
    label_source : {'ns', 'text'}
        The MarkerArray marker field that carries the label (not used for ``Markers``).
    unit_scale : float
        Factor from the bag's unit to metres (1.0; 0.001 for millimetres).
    label_prefix : str
        Subject prefix of the labels (the node's ``label_prefix``); empty: a ``Subject:``
        prefix is stripped from any label that has one.
    index_map : sequence of str or mapping, optional
        ``Markers`` only: ``'index=label'`` entries or ``{marker_index: label}`` (the node's
        ``marker_index_map``), the labels of markers without a name to use.

    Returns
    -------
    time : ndarray, shape (N,)
        Frame times (s), increasing.
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order; NaN where a marker is missing (in every
        frame for a canonical label no frame gives: logged, by digit).

    Raises
    ------
    FileNotFoundError
        If the path does not exist.
    ValueError
        If the path is not a rosbag2, the bag has no marker topic (the message lists the
        topics and types it has), the topic is missing or ambiguous or of another type, a
        message does not deserialise (truncated data), ``label_map`` or ``index_map`` does
        not parse, no ``Markers`` marker has a label (unknown indices, named), or
        no frame gives a label of the palm cluster BH0, BHx, BHy (the message lists the
        labels found).

    """
    if label_source not in LABEL_SOURCES:
        raise ValueError(f'label_source must be one of {LABEL_SOURCES}, got {label_source!r}')
    unit_scale = float(unit_scale)
    if not np.isfinite(unit_scale) or unit_scale <= 0:
        raise ValueError(f'unit_scale must be a positive number, got {unit_scale}')
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f'no such rosbag2: {path}')
    resolver = LabelResolver(label_map, label_prefix)  # the live node's rule, per marker
    index_map = parse_index_map(index_map)
    rosbag2, typesys = _rosbags()
    reader = _open_reader(rosbag2, path)
    try:
        topic, connections, msgtype = _choose_topic(path, reader, topic)
        frames, empty, unknown_index = _read_frames(path, reader, typesys, connections,
                                                    msgtype, label_source, index_map)
    finally:
        reader.close()
    if unknown_index and not frames:
        raise ValueError(f'{path}: {topic}: no marker has a label: marker_index '
                         f'{_index_list(unknown_index)} not in the index map '
                         "(marker_index_map: 'index=label' entries) and no marker_name")
    if unknown_index:
        _LOG.warning('%s: %s: ignored %d marker(s) with a marker_index not in the index map '
                     '(marker_index_map) and no marker_name: indices %s', path, topic,
                     sum(unknown_index.values()), _index_list(unknown_index))
    if empty:
        _LOG.warning('%s: %s: skipped %d message(s) without markers', path, topic, empty)
    if not frames:
        return np.zeros(0), np.zeros((0, len(LANDMARKS), 3))

    reference_frame = frames[0][2][0]
    frames.sort(key=lambda frame: frame[0])  # stable: equal stamps keep the bag order
    time = np.array([frame[0] for frame in frames])
    markers = np.full((len(frames), len(LANDMARKS), 3), np.nan)
    present = np.zeros(len(LANDMARKS), dtype=bool)
    ambiguous = {}
    other_frame = 0
    duplicated = 0
    for n, (_, frame_labels, frame_ids, xyz) in enumerate(frames):
        hits = {}
        for label, frame_id, row in zip(frame_labels, frame_ids, xyz):
            if frame_id != reference_frame:
                other_frame += 1
                continue
            k = resolver(label)
            if k >= 0:
                hits.setdefault(k, []).append((label, row))
        for k, given in hits.items():
            if len(given) == 1:
                markers[n, k] = given[0][1]
                present[k] = True
            else:
                duplicated += 1
                ambiguous.setdefault(LANDMARKS[k], set()).update(label for label, _ in given)
    markers *= unit_scale
    source = f'{path}: topic {topic!r}'
    if other_frame:
        _LOG.warning("%s: %s: ignored %d marker(s) not in frame_id %r (the first marker's)",
                     path, topic, other_frame, reference_frame)
    if duplicated:
        _LOG.warning('%s: %s: %d label(s) given more than once in a frame (set to NaN there): '
                     '%s', path, topic, duplicated,
                     {k: sorted(v) for k, v in ambiguous.items()})
    labels = list(dict.fromkeys(label for frame in frames for label in frame[1]))
    unknown = match_labels(labels, resolver.label_map, label_prefix).unknown
    absent = [name for name, seen in zip(LANDMARKS, present) if not seen]
    duplicates = {k: tuple(sorted(v)) for k, v in ambiguous.items()}
    what = 'Markers labels' if msgtype == MOCAP4R2_MARKERS else f'marker {label_source} labels'
    for line in check_absent(absent, f'{source}: {what}', labels,
                             duplicates, unknown):
        _LOG.warning('%s', line)
    return time, np.ascontiguousarray(markers)


def read_marker_stamps(path: PathLike, topic: Optional[str] = None
                       ) -> Tuple[np.ndarray, Optional[str]]:
    """
    Return the exact header stamps of a marker bag's frames, and its first marker frame.

    ``read_rosbag`` gives times as float seconds (about 100 ns lost at today's epoch); a
    bag written from a bag (``bag_writer``) keeps the integer stamps instead.

    Returns
    -------
    stamps : ndarray of int64, shape (N,)
        Header stamps (ns), sorted; the receive time where a header stamp is zero.
    frame_id : str or None
        ``header.frame_id`` of the first frame.

    """
    rosbag2, typesys = _rosbags()
    reader = _open_reader(rosbag2, path)
    try:
        _, connections, _ = _choose_topic(path, reader, topic)
        distro = getattr(reader, 'ros_distro', None) or ''
        stores = {c.id: _typestore(typesys, c, distro) for c in connections}
        stamps: List[int] = []
        frame_id = None
        for connection, receive_ns, raw in reader.messages(connections=connections):
            msg = stores[connection.id].deserialize_cdr(raw, connection.msgtype)
            header = getattr(msg, 'header', None)
            if header is None:  # a MarkerArray: its first live marker's header
                live = [m for m in msg.markers if m.action not in _DELETE_ACTIONS]
                if not live:
                    continue
                header = live[0].header
            elif not getattr(msg, 'markers', True):
                continue
            if frame_id is None:
                frame_id = str(header.frame_id)
            ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
            stamps.append(ns if ns else int(receive_ns))
    finally:
        reader.close()
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind='stable')
    return np.asarray(stamps, dtype=np.int64)[order], frame_id


__all__ = ['LABEL_SOURCES', 'MARKER_ARRAY', 'MARKER_TYPES', 'MOCAP4R2_DEFINITIONS',
           'MOCAP4R2_MARKERS', 'read_marker_stamps', 'read_rosbag', 'register_mocap4r2',
           'STORAGE_EXTENSIONS']
