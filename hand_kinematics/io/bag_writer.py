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
A processed trial as a rosbag2 bag: what the live node would have published, offline.

``ros2 bag play`` of the bag drives rviz and robot_state_publisher as the live node does:
it holds the node's topics, with its names, frames and stamps (:mod:`hand_kinematics.
published`, the numbers the node's messages are built from):

* ``joint_states`` (sensor_msgs/JointState): per frame, the joints of the valid digits
  (``published.valid_joint_mask``); a frame without any is left out, as the node does;
* ``/tf`` (tf2_msgs/TFMessage): per frame with a valid {BH}, ``{marker frame} ->
  {prefix}bh`` and ``{prefix}bh -> {prefix}cor_<cor>`` of the valid digits, the CoR frames
  the calibrated model's forward kinematics at the published angles with constant offsets
  (``pipeline.model_forward(cal, q, constant_offsets=True)``: the generated URDF's, as the
  node publishes);
* ``/tf_static``: once, at the first stamp, ``{prefix}bh -> {prefix}bt``, with the QoS the
  node offers (transient local), so a late rviz still gets it;
* ``~/markers_estimated`` (resolved: ``/hand_kinematics_node/markers_estimated``): the
  measured markers, X-hat and the measured CoRs, at most ``markers_estimated_rate`` per
  second of marker time (the node throttles by wall time, which a live stream equals).

Every message is stamped with its incoming marker stamp, and that is its bag time too.
Messages are built with the ``rosbags`` type store of ROS 2 Kilted (the distribution of this
package's wheels) and written by ``rosbags.rosbag2.Writer`` (bag version 9, sqlite3 or mcap):
no rclpy. The bag is written in a temporary folder beside the target and renamed to it at the
end; a target that exists already is refused, never overwritten.
"""

from dataclasses import dataclass
import logging
import math
import os
from pathlib import Path
import secrets
import shutil
import struct
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

from hand_kinematics.calibration import Calibration
from hand_kinematics.model.names import CORS, prefixed_joint_names
from hand_kinematics.pipeline import HandResult, model_forward
from hand_kinematics.published import (
    COLOURS, DEFAULT_FRAME, node_topics, NodeTopics, quaternions_from_matrices, SIZES,
    transform_poses_from_result, valid_joint_mask)
import numpy as np

_LOG = logging.getLogger(__name__)

#: A file name: ``str`` or ``os.PathLike``.
PathLike = Union[str, os.PathLike]

#: Storage plugins of ``--bag-storage``; the first is the default (an ``.mcap`` name: mcap).
STORAGES = ('sqlite3', 'mcap')
#: Default of the largest ``~/markers_estimated`` rate (Hz): the node's parameter default.
DEFAULT_ESTIMATED_RATE = 30.0
#: The rosbag2 bag format version written.
BAG_VERSION = 9
#: Frames whose model CoR frames are evaluated at once (memory: ~2 kB a frame).
CHUNK = 4096

_NS = 1_000_000_000
_JOINT_STATE = 'sensor_msgs/msg/JointState'
_TF_MESSAGE = 'tf2_msgs/msg/TFMessage'
_MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'


@dataclass(frozen=True)
class BagSettings:
    """
    How the bag names and stamps what it holds: the node's parameters that matter here.

    Attributes
    ----------
    prefix : str
        Joint and TF prefix (``published.active_prefix``: ``rh_`` / ``lh_`` by side).
    frame_id : str
        The marker frame (TF parent of ``{prefix}bh``; ``~/markers_estimated``'s frame).
    error_kind : str
        What the marker error is (``published.marker_error_kind``): the X-hat marker's text.
    storage : str
        ``'sqlite3'`` or ``'mcap'`` (:data:`STORAGES`).
    markers_estimated_rate : float
        Largest rate of ``~/markers_estimated`` (Hz) in marker time; 0: not written.
    namespace : str
        The node's namespace (``/``).

    """

    prefix: str
    frame_id: str = DEFAULT_FRAME
    error_kind: str = ''
    storage: str = STORAGES[0]
    markers_estimated_rate: float = DEFAULT_ESTIMATED_RATE
    namespace: str = '/'


class BagCounts(NamedTuple):
    """
    How many messages a bag got per topic.

    Attributes
    ----------
    topics : NodeTopics
        The topic names.
    counts : dict
        ``{topic: messages}``.

    """

    topics: NodeTopics
    counts: Dict[str, int]


def storage_for(path: PathLike, storage: Optional[str] = None) -> str:
    """
    Return the storage plugin of a bag: ``storage``, or by the name (``.mcap``: mcap).

    Raises
    ------
    ValueError
        If ``storage`` is not one of :data:`STORAGES`.

    """
    if storage is None:
        return 'mcap' if os.fspath(path).lower().endswith('.mcap') else STORAGES[0]
    if storage not in STORAGES:
        raise ValueError(f'unknown bag storage {storage!r}; expected one of {list(STORAGES)}')
    return storage


def check_new_bag(path: PathLike) -> None:
    """
    Refuse a bag target that exists already, or whose folder does not exist.

    Raises
    ------
    FileExistsError
        If ``path`` exists (a bag is never overwritten).
    FileNotFoundError
        If its parent folder does not exist.

    """
    path = os.fspath(path)
    if os.path.lexists(path):
        raise FileExistsError(f'{path}: the output bag exists already; a bag is not '
                              'overwritten (remove it or choose another --bag)')
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise FileNotFoundError(f'output folder does not exist: {parent}')


def stamps_from_seconds(time: np.ndarray) -> np.ndarray:
    """
    Return stamps in integer nanoseconds of times in seconds (rounded to the nanosecond).

    Parameters
    ----------
    time : ndarray, shape (N,)
        s, >= 0.

    Returns
    -------
    ndarray of int64, shape (N,)
        ns.

    Raises
    ------
    ValueError
        If a time is negative or not finite (a ROS stamp is neither).

    """
    time = np.asarray(time, dtype=float).reshape(-1)
    if len(time) and (not np.isfinite(time).all() or time.min() < 0):
        raise ValueError('time: ROS stamps need finite times >= 0 s')
    sec = np.floor(time)
    nanosec = np.round((time - sec) * 1e9).astype(np.int64)
    return sec.astype(np.int64) * _NS + nanosec


def marker_stamps(path: PathLike, time: np.ndarray,
                  topic: Optional[str] = None) -> Tuple[np.ndarray, Optional[str]]:
    """
    Return the exact incoming stamps (and marker frame) of a trial's frames.

    A rosbag2 input's marker messages carry integer stamps, which the reader's times (s,
    float) round; they are read again here, in the reader's order (by time, ties in bag
    order), and used when they are the reader's times (to 1 µs, one per frame). Otherwise,
    and for CSV and C3D trials, the stamps are ``time`` rounded to the nanosecond and the
    frame is None (the caller's default).

    Parameters
    ----------
    path : str or os.PathLike
        The trial.
    time : ndarray, shape (N,)
        Its frame times (s), as read (``io.read_markers``).
    topic : str, optional
        A rosbag2 input's marker topic.

    Returns
    -------
    stamps : ndarray of int64, shape (N,)
        ns.
    frame_id : str or None
        The ``header.frame_id`` of the first marker of a rosbag2 input; None otherwise.

    """
    time = np.asarray(time, dtype=float).reshape(-1)
    fallback = stamps_from_seconds(time), None
    from hand_kinematics.io import MARKER_FORMATS
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if not os.path.isdir(path) and MARKER_FORMATS.get(ext) != 'rosbag2':
        return fallback
    try:
        from hand_kinematics.io.rosbag import read_marker_stamps
        stamps, frame_id = read_marker_stamps(path, topic)
    except (ValueError, OSError) as exc:
        _LOG.debug('%s: stamps from the frame times (%s)', path, exc)
        return fallback
    if len(stamps) != len(time) or (len(time) and np.abs(
            stamps * 1e-9 - time).max() > 1e-6):
        _LOG.debug('%s: the bag stamps are not the frame times; stamps from the times', path)
        return fallback
    return stamps, frame_id


# ------------------------------------------------------------------------------- messages

#: Sentinels of the message templates: a stamp's seconds (plus the transform's index) and
#: the first number of a transform or joint vector (plus 1/8 per number, 64 per transform).
_SENTINEL_SEC = 0x2B3C_4D5E
_SENTINEL_VALUE = 1234567.0


def _find_once(data: bytes, pattern: bytes) -> int:
    """Return the offset of the one occurrence of ``pattern`` in ``data``."""
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:  # pragma: no cover - a layout surprise
        raise RuntimeError('message template: a sentinel is not found exactly once')
    return at


class _Template:
    """
    A serialised message whose stamps and numbers are patched in (as the node's templates).

    Made from one prototype serialised by rosbags, with sentinel stamps and numbers whose
    offsets are looked up in its bytes; every field in between (names, frame ids, padding)
    is rosbags' own. Little-endian CDR only (rosbags' default).
    """

    def __init__(self, data: bytes, stamps: Sequence[int], blocks: Sequence[int],
                 block_size: int) -> None:
        self.data = data
        self.stamps = list(stamps)
        self.blocks = list(blocks)
        self.block = struct.Struct(f'<{block_size}d')

    def fill(self, ns: int, values: np.ndarray) -> bytes:
        """Return the message stamped ``ns`` whose blocks hold the rows of ``values``."""
        buf = bytearray(self.data)
        sec, nanosec = divmod(int(ns), _NS)
        for at in self.stamps:
            _STAMP.pack_into(buf, at, sec, nanosec)
        for at, row in zip(self.blocks, np.asarray(values, dtype=float).reshape(
                len(self.blocks), -1).tolist()):
            self.block.pack_into(buf, at, *row)
        return bytes(buf)


_STAMP = struct.Struct('<iI')


class _Messages:
    """Builders of the node's messages, serialised by rosbags (ROS 2 Kilted type store)."""

    def __init__(self):
        from rosbags.typesys import get_typestore, Stores
        self.store = get_typestore(Stores.ROS2_KILTED)
        t = self.store.types
        self.t = t
        self._empty = np.zeros(0, dtype=np.float64)
        self._joint_templates: Dict[Tuple[str, ...], _Template] = {}
        self._tf_templates: Dict[Tuple[Tuple[str, str], ...], _Template] = {}

    def joint_state_fast(self, ns: int, names: Sequence[str], positions: np.ndarray) -> bytes:
        """Return :meth:`joint_state`'s bytes, from a template of these names."""
        key = tuple(names)
        template = self._joint_templates.get(key)
        if template is None:
            values = _SENTINEL_VALUE + 0.125 * np.arange(len(key))
            data = self.joint_state(_SENTINEL_SEC * _NS, list(key), values)
            template = _Template(data, [_find_once(data, _STAMP.pack(_SENTINEL_SEC, 0))],
                                 [_find_once(data, struct.pack(f'<{len(key)}d', *values))],
                                 len(key))
            self._joint_templates[key] = template
        return template.fill(ns, positions)

    def tf_message_fast(self, ns: int, links: Sequence[Tuple[str, str]],
                        poses: np.ndarray) -> bytes:
        """Return :meth:`tf_message`'s bytes, from a template of these links."""
        key = tuple(links)
        template = self._tf_templates.get(key)
        if template is None:
            values = (_SENTINEL_VALUE + 64.0 * np.arange(len(key))[:, None]
                      + 0.125 * np.arange(7))
            data = self._tf_message(list(key), values,
                                    [(_SENTINEL_SEC + k, k) for k in range(len(key))])
            template = _Template(
                data, [_find_once(data, _STAMP.pack(_SENTINEL_SEC + k, k))
                       for k in range(len(key))],
                [_find_once(data, struct.pack('<7d', *row)) for row in values.tolist()], 7)
            self._tf_templates[key] = template
        return template.fill(ns, poses)

    def time(self, ns: int):
        sec, nanosec = divmod(int(ns), _NS)
        return self.t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)

    def header(self, ns: int, frame_id: str = ''):
        return self.t['std_msgs/msg/Header'](stamp=self.time(ns), frame_id=frame_id)

    def joint_state(self, ns: int, names: List[str], positions: np.ndarray) -> bytes:
        msg = self.t[_JOINT_STATE](
            header=self.header(ns), name=names,
            position=np.ascontiguousarray(positions, dtype=np.float64),
            velocity=self._empty, effort=self._empty)
        return bytes(self.store.serialize_cdr(msg, _JOINT_STATE))

    def tf_message(self, ns: int, links: List[Tuple[str, str]], poses: np.ndarray) -> bytes:
        sec, nanosec = divmod(int(ns), _NS)
        return self._tf_message(links, poses, [(sec, nanosec)] * len(links))

    def _tf_message(self, links, poses, stamps) -> bytes:
        t = self.t
        transforms = []
        for (parent, child), p, (sec, nanosec) in zip(links, np.asarray(poses).tolist(),
                                                      stamps):
            header = t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
                frame_id=parent)
            transforms.append(t['geometry_msgs/msg/TransformStamped'](
                header=header, child_frame_id=child,
                transform=t['geometry_msgs/msg/Transform'](
                    translation=t['geometry_msgs/msg/Vector3'](x=p[0], y=p[1], z=p[2]),
                    rotation=t['geometry_msgs/msg/Quaternion'](x=p[3], y=p[4], z=p[5],
                                                               w=p[6]))))
        return bytes(self.store.serialize_cdr(t[_TF_MESSAGE](transforms=transforms), _TF_MESSAGE))

    def _sphere_list(self, ns_name: str, points: np.ndarray, stamp_ns: int, frame_id: str,
                     text: str = ''):
        """Return the node's SPHERE_LIST marker of a namespace (a DELETE when it has no point)."""
        t = self.t
        marker = t['visualization_msgs/msg/Marker']
        pts = points[np.isfinite(points).all(axis=1)]
        size = SIZES[ns_name] if len(pts) else 0.0
        r, g, b, a = COLOURS[ns_name] if len(pts) else (0.0, 0.0, 0.0, 0.0)
        return marker(
            header=self.header(stamp_ns, frame_id), ns=ns_name, id=0, type=marker.SPHERE_LIST,
            action=marker.ADD if len(pts) else marker.DELETE,
            pose=t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
                orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            scale=t['geometry_msgs/msg/Vector3'](x=size, y=size, z=size),
            color=t['std_msgs/msg/ColorRGBA'](r=r, g=g, b=b, a=a),
            lifetime=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
            points=[t['geometry_msgs/msg/Point'](x=x, y=y, z=z) for x, y, z in pts.tolist()],
            colors=[], texture_resource='',
            texture=t['sensor_msgs/msg/CompressedImage'](
                header=self.header(0), format='', data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[], text=text, mesh_resource='',
            mesh_file=t['visualization_msgs/msg/MeshFile'](
                filename='', data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False)

    def marker_array(self, ns: int, frame_id: str, measured: np.ndarray, estimated: np.ndarray,
                     cors: np.ndarray, error_kind: str) -> bytes:
        markers = [self._sphere_list('measured', measured, ns, frame_id),
                   self._sphere_list('estimated', estimated, ns, frame_id, error_kind),
                   self._sphere_list('cors', cors, ns, frame_id)]
        return self.store.serialize_cdr(self.t[_MARKER_ARRAY](markers=markers), _MARKER_ARRAY)


def _qos(depth: int, transient_local: bool = False):
    """Return the rosbags QoS the node offers: reliable, keep last ``depth``."""
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
    durability = QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE
    default = QosTime(sec=0, nsec=0)  # unspecified: the rmw's default (no deadline etc.)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, durability, default,
               default, QosLiveliness.AUTOMATIC, default, False)


def model_cor_frames(calibration: Calibration, q: np.ndarray) -> np.ndarray:
    """
    Return the CoR frames the node's TF publishes: the URDF's FK at ``q`` (N, 15, 4, 4).

    ``pipeline.model_forward(calibration, q, constant_offsets=True)``, in chunks of
    :data:`CHUNK` frames (the node evaluates the same frames on the URDF's joint tree,
    equal to 1e-10).
    """
    q = np.asarray(q, dtype=float)
    out = np.empty((len(q), len(CORS), 4, 4))
    for start in range(0, len(q), CHUNK):
        out[start:start + CHUNK] = model_forward(calibration, q[start:start + CHUNK],
                                                 constant_offsets=True)[2]
    return out


def write_result_bag(path: PathLike, stamps: np.ndarray, markers: np.ndarray,
                     result: HandResult, calibration: Calibration, settings: BagSettings,
                     progress: Optional[Callable[[int], None]] = None) -> BagCounts:
    """
    Write a processed trial as the bag of what the live node would publish (see the module).

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder to create (it must not exist).
    stamps : ndarray of int, shape (N,)
        The incoming marker stamps (ns; :func:`marker_stamps`).
    markers : ndarray, shape (N, 25, 3)
        The measured markers (m) in the marker frame.
    result : HandResult
        ``HandPipeline.process(markers)`` with ``calibration``.
    calibration : Calibration
        The model (TF CoR frames, ``/tf_static``).
    settings : BagSettings
        Prefix, marker frame, storage, ``~/markers_estimated`` rate.
    progress : callable, optional
        Called with the number of frames written since the last call.

    Returns
    -------
    BagCounts

    Raises
    ------
    FileExistsError
        If ``path`` exists.
    ValueError
        For an unknown storage, stamps or markers of the wrong length, an empty trial.

    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    storage = storage_for(path, settings.storage)
    stamps = np.asarray(stamps, dtype=np.int64).reshape(-1)
    n = result.q.shape[0]
    if len(stamps) != n or len(markers) != n:
        raise ValueError(f'stamps and markers: expected {n} frames, got {len(stamps)} and '
                         f'{len(markers)}')
    if not n:
        raise ValueError('a bag of no frame')
    rate = float(settings.markers_estimated_rate)
    if not math.isfinite(rate) or rate < 0:
        raise ValueError(f'markers_estimated_rate must be >= 0 Hz, got {rate}')
    check_new_bag(path)
    path = Path(path)
    topics = node_topics(settings.namespace)
    prefix = settings.prefix
    names = prefixed_joint_names(prefix)
    bh = prefix + 'bh'
    cor_links = [(bh, f'{prefix}cor_{c}') for c in CORS]
    frame_id = settings.frame_id or DEFAULT_FRAME
    build = _Messages()
    staging = path.parent / f'.{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp'
    os.mkdir(staging)
    try:
        writer = Writer(staging / path.name, version=BAG_VERSION,
                        storage_plugin=getattr(StoragePlugin, storage.upper()))
        counts = dict.fromkeys(topics, 0)
        with writer:
            def connection(topic, msgtype, qos):
                return writer.add_connection(topic, msgtype, typestore=build.store,
                                             offered_qos_profiles=[qos])
            c_joints = connection(topics.joint_states, _JOINT_STATE, _qos(10))
            c_tf = connection(topics.tf, _TF_MESSAGE, _qos(100))
            c_static = connection(topics.tf_static, _TF_MESSAGE, _qos(1, transient_local=True))
            c_est = (connection(topics.markers_estimated, _MARKER_ARRAY, _qos(10))
                     if rate > 0 else None)
            # /tf_static: bh -> bt once, at the first stamp (the node sends it with the model).
            bt2bh = np.asarray(calibration.bt2bh, dtype=float)
            pose = np.concatenate((bt2bh[:3, 3], quaternions_from_matrices(bt2bh[:3, :3])))
            first = int(stamps.min())
            writer.write(c_static, first, build.tf_message(first, [(bh, prefix + 'bt')],
                                                           pose[None]))
            counts[topics.tf_static] += 1
            period = int(round(_NS / rate)) if rate > 0 else 0
            last_estimated = None
            for start in range(0, n, CHUNK):
                stop = min(n, start + CHUNK)
                part = result.frames(start, stop)
                frames = model_cor_frames(calibration, part.q)
                for k in range(stop - start):
                    i = start + k
                    ns = int(stamps[i])
                    if not part.bh_valid[k]:
                        continue  # the node publishes nothing for such a frame
                    mask = valid_joint_mask(part, k)
                    if mask.any():
                        rows = np.flatnonzero(mask)
                        writer.write(c_joints, ns, build.joint_state_fast(
                            ns, [names[j] for j in rows], part.q[k, rows]))
                        counts[topics.joint_states] += 1
                    slots, poses = transform_poses_from_result(part, k, cor2bh=frames)
                    links = [(frame_id, bh)] + [cor_links[c] for c in slots]
                    writer.write(c_tf, ns, build.tf_message_fast(ns, links, poses))
                    counts[topics.tf] += 1
                    if c_est is not None and (last_estimated is None
                                              or ns - last_estimated >= period):
                        last_estimated = ns
                        writer.write(c_est, ns, build.marker_array(
                            ns, frame_id, np.asarray(markers[i], dtype=float),
                            part.markers_hat[k], part.cors[k], settings.error_kind))
                        counts[topics.markers_estimated] += 1
                if progress is not None:
                    progress(stop - start)
        check_new_bag(path)
        os.rename(staging / path.name, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if c_est is None:
        counts.pop(topics.markers_estimated)
    return BagCounts(topics, counts)


__all__ = ['BAG_VERSION', 'BagCounts', 'BagSettings', 'check_new_bag', 'DEFAULT_ESTIMATED_RATE',
           'marker_stamps', 'model_cor_frames', 'stamps_from_seconds', 'storage_for', 'STORAGES',
           'write_result_bag']
