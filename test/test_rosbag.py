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
rosbag2 marker trials: real bags written with rosbags' Writer, read back and run end to end.

The bags hold ``visualization_msgs/msg/MarkerArray`` messages built with the rosbags type
store classes (one SPHERE per landmark, ``ns`` = label, frame ``mocap``) from noise-free,
seeded simulator trials; accuracy is checked against the simulator's truth.
"""

import logging

from hand_kinematics.io import MARKER_FORMATS, read_markers
from hand_kinematics.io.results_csv import read_result_csv
from hand_kinematics.io.rosbag import MARKER_ARRAY, read_rosbag
from hand_kinematics.model.names import JOINTS, LANDMARKS
from hand_kinematics.simulator import simulate
from hand_kinematics.tools.cli import main
import numpy as np
import pytest

pytest.importorskip('rosbags', reason='rosbags is not installed (the project venv has it)')
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1000.0
RATE = 50.0
STORAGES = [StoragePlugin.SQLITE3, StoragePlugin.MCAP]
FINGER_FLEX = [j for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]


def _marker(label, xyz, stamp_ns, frame_id='mocap', index=0, text=''):
    """Return one SPHERE Marker built with the type store classes."""
    t = STORE.types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)
    pose = t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    marker = t['visualization_msgs/msg/Marker']
    return marker(
        header=header, ns=label, id=index, type=marker.SPHERE, action=marker.ADD, pose=pose,
        scale=t['geometry_msgs/msg/Vector3'](x=0.01, y=0.01, z=0.01),
        color=t['std_msgs/msg/ColorRGBA'](r=0.1, g=0.5, b=1.0, a=1.0),
        lifetime=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource='',
        texture=t['sensor_msgs/msg/CompressedImage'](
            header=t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
            format='', data=np.zeros(0, dtype=np.uint8)),
        uv_coordinates=[], text=text, mesh_resource='',
        mesh_file=t['visualization_msgs/msg/MeshFile'](
            filename='', data=np.zeros(0, dtype=np.uint8)),
        mesh_use_embedded_materials=False)


def _stamps_ns(n):
    return [round((T0 + i / RATE) * 1e9) for i in range(n)]


def write_bag(path, markers, labels=None, storage=StoragePlugin.SQLITE3,
              topics=('/markers',), scale=1.0):
    """Write one MarkerArray per frame of ``markers`` (N, 25, 3) on each of ``topics``."""
    labels = list(LANDMARKS if labels is None else labels)
    array = STORE.types[MARKER_ARRAY]
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connections = [writer.add_connection(topic, MARKER_ARRAY, typestore=STORE)
                       for topic in topics]
        for frame, stamp in zip(markers, _stamps_ns(len(markers))):
            msg = array(markers=[_marker(label, xyz * scale, stamp, index=k)
                                 for k, (label, xyz) in enumerate(zip(labels, frame))
                                 if np.isfinite(xyz).all()])
            raw = STORE.serialize_cdr(msg, MARKER_ARRAY)
            for connection in connections:
                writer.write(connection, stamp, raw)
    return path


@pytest.fixture(scope='module')
def trials():
    """Noise-free seeded S1 and D2 simulations."""
    s1 = simulate('S1', duration=0.5, rate=RATE, seed=4)
    d2 = simulate('D2', duration=4.0, rate=RATE, seed=4)
    return s1, d2


def test_formats_are_listed():
    assert MARKER_FORMATS['.db3'] == 'rosbag2' and MARKER_FORMATS['.mcap'] == 'rosbag2'


@pytest.mark.parametrize('storage', STORAGES, ids=lambda s: s.name.lower())
def test_read_back_equals_simulation(tmp_path, trials, storage):
    d2 = trials[1]
    bag = write_bag(tmp_path / 'd2_bag', d2.markers, storage=storage)
    time, markers = read_markers(bag)
    assert markers.shape == d2.markers.shape
    np.testing.assert_allclose(time, T0 + d2.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(markers, d2.markers, rtol=0, atol=1e-12)
    # The storage file alone reads the same.
    suffix = '.db3' if storage == StoragePlugin.SQLITE3 else '.mcap'
    (storage_file,) = bag.glob(f'*{suffix}')
    time_file, markers_file = read_markers(storage_file)
    np.testing.assert_array_equal(time_file, time)
    np.testing.assert_array_equal(markers_file, markers)


def test_prefix_label_map_and_millimetres(tmp_path, trials, caplog):
    d2 = trials[1]
    markers = d2.markers[:20]
    labels = [f'Subject:{lab}' for lab in LANDMARKS]
    labels[LANDMARKS.index('Tip2')] = 'Subject:IndexTip'
    bag = write_bag(tmp_path / 'mm_bag', markers, labels=labels, scale=1000.0,
                    storage=StoragePlugin.MCAP)
    with caplog.at_level(logging.WARNING):
        _, got = read_rosbag(bag, unit_scale=0.001)
    assert "index: no point for ['Tip2']" in caplog.text and 'Subject:IndexTip' in caplog.text
    assert np.isnan(got[:, LANDMARKS.index('Tip2')]).all()
    _, got = read_rosbag(bag, label_map={'IndexTip': 'Tip2'}, unit_scale=0.001)
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12)
    # The node's label_prefix and label_map entries give the same.
    _, got = read_rosbag(bag, label_map=['IndexTip=Tip2'], unit_scale=0.001,
                         label_prefix='Subject:')
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12)


def test_missing_digit_is_nan_and_named(tmp_path, trials, caplog):
    """Defect 13: a bag without a digit's labels is read, that digit NaN and named."""
    markers = trials[1].markers[:5].copy()
    gone = [LANDMARKS.index(n) for n in ('DIP3', 'MCP5', 'PIP5', 'DIP5', 'Tip5')]
    markers[:, gone] = np.nan
    bag = write_bag(tmp_path / 'gap_bag', markers)
    with caplog.at_level(logging.WARNING):
        _, got = read_rosbag(bag)
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12, equal_nan=True)
    assert "middle: no point for ['DIP3']" in caplog.text
    assert "little: no point for ['MCP5', 'PIP5', 'DIP5', 'Tip5']" in caplog.text
    markers[:, LANDMARKS.index('BHx')] = np.nan
    bag = write_bag(tmp_path / 'no_palm_bag', markers)
    with pytest.raises(ValueError, match=r"no point for the palm cluster \['BHx'\]") as info:
        read_rosbag(bag)
    assert "'PIP3'" in str(info.value)  # the labels found are listed


def test_bag_resolves_like_the_live_node(tmp_path, trials):
    """A bag of the live topic (two subjects, prefixes) resolves as the node's resolver."""
    from hand_kinematics.labels import LabelResolver
    markers = trials[1].markers[:4]
    labels = [f'RHand:{n}' for n in LANDMARKS] + [f'LHand:{n}' for n in LANDMARKS]
    both = np.concatenate([markers, markers + 1.0], axis=1)
    array = STORE.types[MARKER_ARRAY]
    path = tmp_path / 'two_bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, typestore=STORE)
        for frame, stamp in zip(both, _stamps_ns(len(both))):
            items = [_marker(lab, xyz, stamp) for lab, xyz in zip(labels, frame)]
            writer.write(conn, stamp, STORE.serialize_cdr(array(markers=items), MARKER_ARRAY))
    for prefix, expected in (('RHand:', markers), ('LHand:', markers + 1.0)):
        _, got = read_rosbag(path, label_prefix=prefix)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        resolver = LabelResolver((), prefix)
        live = np.full((25, 3), np.nan)
        for label, xyz in zip(labels, both[0]):
            if resolver(label) >= 0:
                live[resolver(label)] = xyz
        np.testing.assert_array_equal(got[0], live)
    # No prefix: every label is given twice in every frame, the palm cluster too.
    with pytest.raises(ValueError, match=r"ambiguous: {'BH0': \['LHand:BH0', 'RHand:BH0'\]"):
        read_rosbag(path)


def test_gaps_duplicates_and_other_frames(tmp_path, trials, caplog):
    markers = trials[1].markers[:6].copy()
    markers[2, LANDMARKS.index('PIP4')] = np.nan
    array = STORE.types[MARKER_ARRAY]
    path = tmp_path / 'odd_bag'
    stamps = _stamps_ns(len(markers))
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, typestore=STORE)
        # Written in reverse order; frame 0 with a zero stamp (receive time is used).
        for i in reversed(range(len(markers))):
            stamp = 0 if i == 0 else stamps[i]
            items = [_marker(lab, xyz, stamp) for lab, xyz in zip(LANDMARKS, markers[i])
                     if np.isfinite(xyz).all()]
            if i == 3:
                items.append(_marker('MCP2', [9.0, 9.0, 9.0], stamp))
            if i == 4:
                items.append(_marker('BH0', [7.0, 7.0, 7.0], stamp, frame_id='world'))
            writer.write(conn, stamps[i], STORE.serialize_cdr(array(markers=items),
                                                              MARKER_ARRAY))
    with caplog.at_level(logging.WARNING):
        time, got = read_rosbag(path)
    np.testing.assert_allclose(time, T0 + trials[1].time[:6], rtol=0, atol=1e-12)
    expected = markers.copy()
    expected[3, LANDMARKS.index('MCP2')] = np.nan
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    text = caplog.text
    assert '1 label(s) given more than once' in text
    assert "ignored 1 marker(s) not in frame_id 'mocap'" in text


def test_bag_without_message_definitions(tmp_path, trials):
    """Bags of older recorders store no definitions: the packaged type store is used."""
    markers = trials[1].markers[:3]
    array = STORE.types[MARKER_ARRAY]
    path = tmp_path / 'nodef_bag'
    with Writer(path, version=9) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, msgdef='',
                                     rihs01=STORE.hash_rihs01(MARKER_ARRAY))
        for frame, stamp in zip(markers, _stamps_ns(len(markers))):
            items = [_marker(lab, xyz, stamp) for lab, xyz in zip(LANDMARKS, frame)]
            writer.write(conn, stamp, STORE.serialize_cdr(array(markers=items), MARKER_ARRAY))
    _, got = read_rosbag(path)
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12)


def test_label_from_text_field(tmp_path, trials):
    markers = trials[1].markers[:3]
    array = STORE.types[MARKER_ARRAY]
    path = tmp_path / 'text_bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, typestore=STORE)
        for frame, stamp in zip(markers, _stamps_ns(len(markers))):
            items = [_marker('hand', xyz, stamp, text=lab) for lab, xyz in zip(LANDMARKS, frame)]
            writer.write(conn, stamp, STORE.serialize_cdr(array(markers=items), MARKER_ARRAY))
    _, got = read_rosbag(path, label_source='text')
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match='no point for the palm cluster'):
        read_rosbag(path)


def test_topic_choice_and_errors(tmp_path, trials):
    markers = trials[1].markers[:4]
    bag = write_bag(tmp_path / 'two_bag', markers, topics=('/markers', '/hand/markers_est'))
    with pytest.raises(ValueError, match=r"several .*\['/hand/markers_est', '/markers'\]"):
        read_markers(bag)
    _, got = read_markers(bag, topic='/markers')
    np.testing.assert_allclose(got, markers, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="no topic '/nope'"):
        read_rosbag(bag, topic='/nope')
    # A topic of another type.
    other = tmp_path / 'string_bag'
    with Writer(other, version=9) as writer:
        conn = writer.add_connection('/markers', 'std_msgs/msg/String', typestore=STORE)
        writer.write(conn, 1, STORE.serialize_cdr(STORE.types['std_msgs/msg/String'](data='x'),
                                                  'std_msgs/msg/String'))
    with pytest.raises(ValueError, match='std_msgs/msg/String, not visualization_msgs'):
        read_rosbag(other, topic='/markers')
    with pytest.raises(ValueError, match='no marker topic'):
        read_rosbag(other)


def test_not_a_bag_and_truncated(tmp_path, trials):
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ValueError, match='not a rosbag2 folder'):
        read_markers(tmp_path / 'empty')
    (tmp_path / 'junk.db3').write_bytes(b'not sqlite at all' * 10)
    with pytest.raises(ValueError, match='cannot read as rosbag2'):
        read_markers(tmp_path / 'junk.db3')
    with pytest.raises(FileNotFoundError):
        read_markers(tmp_path / 'missing.mcap')
    # A message cut short inside a valid bag.
    path = tmp_path / 'cut_bag'
    array = STORE.types[MARKER_ARRAY]
    frame = trials[1].markers[0]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, typestore=STORE)
        raw = STORE.serialize_cdr(array(markers=[_marker(lab, xyz, 5)
                                                 for lab, xyz in zip(LANDMARKS, frame)]),
                                  MARKER_ARRAY)
        writer.write(conn, 5, bytes(raw)[:len(raw) // 2])
    with pytest.raises(ValueError, match='truncated or corrupt'):
        read_rosbag(path)


def test_identify_and_process_bags_end_to_end(tmp_path, trials, capsys):
    s1, d2 = trials
    s1_bag = write_bag(tmp_path / 's1_bag', s1.markers, storage=StoragePlugin.MCAP)
    d2_bag = write_bag(tmp_path / 'd2_bag', d2.markers, storage=StoragePlugin.SQLITE3)
    cal = tmp_path / 'cal.yaml'
    result_csv = tmp_path / 'result.csv'
    assert main(['identify', '--reference', str(s1_bag), '--hand-length',
                 str(s1.hand_length), '--output', str(cal)]) == 0, capsys.readouterr().err
    assert main(['process', '--calibration', str(cal), '--input', str(d2_bag),
                 '--output', str(result_csv)]) == 0, capsys.readouterr().err
    result = read_result_csv(result_csv)
    idx = [JOINTS.index(j) for j in FINGER_FLEX]
    np.testing.assert_allclose(result['time'], T0 + d2.time, rtol=0, atol=1e-9)
    assert np.degrees(np.ptp(d2.q[:, idx], axis=0)).min() > 10.0  # the check is not trivial
    assert np.degrees(np.abs(result['q'][:, idx] - d2.q[:, idx])).max() < 0.5
