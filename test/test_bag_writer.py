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
``process --bag``: the rosbag2 bag of what the live node publishes, read back with rosbags.

A seeded simulated trial is recorded as a MarkerArray bag with epoch stamps (nanoseconds
that a float of seconds cannot hold), processed to ``result.csv`` and a bag; the bag is read
back and compared with ``result.csv``, with the simulator's truth, and with the messages the
node's own message layer (``hand_kinematics.ros.conversions``, ``ResultPublisher``'s URDF
forward kinematics) builds for the same frames.
"""

from pathlib import Path

from hand_kinematics.calibration import load_calibration
from hand_kinematics.io.bag_writer import (
    check_new_bag, marker_stamps, stamps_from_seconds, storage_for)
from hand_kinematics.io.results_csv import read_result_csv
from hand_kinematics.io.rosbag import MARKER_ARRAY
from hand_kinematics.model.names import CORS, JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.published import marker_error_kind, NODE_NAME, node_topics
from hand_kinematics.ros import conversions
from hand_kinematics.ros.node_parameters import PARAMETERS
from hand_kinematics.ros.urdf_fk import UrdfForwardKinematics
from hand_kinematics.simulator import simulate
from hand_kinematics.tools.cli import main
from hand_kinematics.urdf import bone_link_name, urdf_from_calibration
import numpy as np
import pytest

from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: I100
from rosbags.typesys import get_typestore, Stores
from test_rosbag import _marker  # noqa: I100 - the MarkerArray builder of the reader's tests
from tool_helpers import run_tool

STORE = get_typestore(Stores.ROS2_KILTED)
RATE = 50.0
#: First stamp: epoch seconds plus nanoseconds a float64 of seconds rounds away.
T0_NS = 1_765_432_100_123_456_789
PERIOD_NS = 20_000_003
FRAME = 'mocap'
TOPICS = node_topics()
FINGER_FLEX = [j for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]


def write_marker_bag(path, markers, stamps_ns, storage=StoragePlugin.SQLITE3):
    """Record ``markers`` (N, 25, 3) as MarkerArray messages stamped ``stamps_ns``."""
    array = STORE.types[MARKER_ARRAY]
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conn = writer.add_connection('/markers', MARKER_ARRAY, typestore=STORE)
        for frame, stamp in zip(markers, stamps_ns):
            msg = array(markers=[_marker(label, xyz, stamp, frame_id=FRAME, index=k)
                                 for k, (label, xyz) in enumerate(zip(LANDMARKS, frame))
                                 if np.isfinite(xyz).all()])
            writer.write(conn, int(stamp), STORE.serialize_cdr(msg, MARKER_ARRAY))
    return path


def read_bag(path):
    """Return ``{topic: [(bag time ns, message)]}``, the storage id and the topic types."""
    out = {}
    with Reader(path) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
        for connection, t, raw in reader.messages():
            msg = STORE.deserialize_cdr(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((t, msg))
    import yaml
    info = yaml.safe_load((Path(path) / 'metadata.yaml').read_text())
    return out, info['rosbag2_bagfile_information']['storage_identifier'], types


def ns_of(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """Return a calibration and a D2 trial recorded as a marker bag (frame 7 lacks the ring)."""
    d = tmp_path_factory.mktemp('bag')
    s1 = simulate('S1', duration=0.5, rate=RATE, seed=4)
    d2 = simulate('D2', duration=2.0, rate=RATE, seed=4)
    assert main(['simulate', '--task', 'S1', '--duration', '0.5', '--rate', '50', '--seed', '4',
                 '--output', str(d / 's1.csv')]) == 0
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length',
                 str(s1.hand_length), '--output', str(d / 'cal.yaml')]) == 0
    markers = d2.markers.copy()
    markers[7, LANDMARKS.index('Tip4')] = np.nan      # the ring digit invalid in frame 7
    stamps = T0_NS + PERIOD_NS * np.arange(len(markers), dtype=np.int64)
    write_marker_bag(d / 'd2_markers', markers, stamps)
    return d, d2, markers, stamps


@pytest.fixture(scope='module')
def processed(work, tmp_path_factory):
    """``process --bag`` of the marker bag: (result, bag messages, storage, types, stdout)."""
    d, _, _, _ = work
    out = tmp_path_factory.mktemp('bag_out')
    status = main(['process', '--calibration', str(d / 'cal.yaml'), '--input',
                   str(d / 'd2_markers'), '--output', str(out / 'result.csv'),
                   '--bag', str(out / 'd2_result')])
    assert status == 0
    messages, storage, types = read_bag(out / 'd2_result')
    return read_result_csv(out / 'result.csv'), messages, storage, types


def test_topics_types_and_storage(processed):
    _, messages, storage, types = processed
    assert storage == 'sqlite3'
    assert types == {'/joint_states': 'sensor_msgs/msg/JointState',
                     '/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
                     f'/{NODE_NAME}/markers_estimated': 'visualization_msgs/msg/MarkerArray'}
    assert TOPICS.markers_estimated == '/hand_kinematics_node/markers_estimated'


def test_joint_states_are_result_csv_and_stamped_as_the_input(work, processed):
    _, d2, markers, stamps = work
    result, messages, _, _ = processed
    joint_states = messages[TOPICS.joint_states]
    assert len(joint_states) == len(stamps)      # every frame has a valid digit
    names = prefixed_joint_names('rh_')
    ring = [k for k, j in enumerate(JOINTS) if j.startswith('ring')]
    for i, (t, msg) in enumerate(joint_states):
        assert t == ns_of(msg.header.stamp) == stamps[i]
        rows = [k for k in range(len(JOINTS)) if i != 7 or k not in ring]
        assert list(msg.name) == [names[k] for k in rows]
        np.testing.assert_allclose(msg.position, result['q'][i, rows], rtol=0, atol=1e-9)
    # The bag is right, not only equal to the CSV: the simulator's truth.
    idx = [JOINTS.index(j) for j in FINGER_FLEX]
    q = np.array([msg.position for _, msg in joint_states if len(msg.position) == 26])
    truth = np.delete(d2.q, 7, axis=0)[:, idx]
    assert np.degrees(np.abs(q[:, idx] - truth)).max() < 0.5
    assert np.degrees(np.ptp(truth, axis=0)).min() > 10.0


def test_tf_is_the_nodes_tf_at_each_stamp(work, processed):
    """Every /tf message equals what the node's ResultPublisher sends for that frame."""
    d, _, markers, stamps = work
    _, messages, _, _ = processed
    cal = load_calibration(d / 'cal.yaml')
    result = HandPipeline(cal, refine_steps=10).process(markers)
    names = prefixed_joint_names('rh_')
    # ResultPublisher.model_frames: the URDF's own joint tree at the published angles.
    fk = UrdfForwardKinematics(urdf_from_calibration(cal, 'rh_'), names,
                               [bone_link_name(c, 'rh_') for c in CORS])
    cor2bh = np.stack([fk(q) for q in result.q])
    tf = messages[TOPICS.tf]
    assert [t for t, _ in tf] == list(stamps)
    for i, (t, msg) in enumerate(tf):
        frame = conversions.transforms_from_result(
            result, (int(stamps[i] // 10**9), int(stamps[i] % 10**9)), FRAME, 'rh_', index=i,
            cor2bh=cor2bh)
        assert [(m.header.frame_id, m.child_frame_id) for m in msg.transforms] == \
            [(m.header.frame_id, m.child_frame_id) for m in frame]
        assert all(ns_of(m.header.stamp) == stamps[i] for m in msg.transforms)
        ours = np.array([[m.transform.translation.x, m.transform.translation.y,
                          m.transform.translation.z, m.transform.rotation.x,
                          m.transform.rotation.y, m.transform.rotation.z,
                          m.transform.rotation.w] for m in msg.transforms])
        node = np.array([[m.transform.translation.x, m.transform.translation.y,
                          m.transform.translation.z, m.transform.rotation.x,
                          m.transform.rotation.y, m.transform.rotation.z,
                          m.transform.rotation.w] for m in frame])
        np.testing.assert_allclose(ours, node, rtol=0, atol=1e-9)
    # Frame 7 lacks the ring digit: its CoR frames are left out, as the node does.
    children = {m.child_frame_id for m in tf[7][1].transforms}
    assert 'rh_cor_ring_dip' not in children and 'rh_cor_index_dip' in children


def test_tf_static_once_with_bh_to_bt(work, processed):
    d, _, _, stamps = work
    _, messages, _, _ = processed
    (t, msg), = messages[TOPICS.tf_static]
    assert t == stamps[0]
    (transform,) = msg.transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ('rh_bh', 'rh_bt')
    cal = load_calibration(d / 'cal.yaml')
    expected = conversions.transform_from_matrix(cal.bt2bh, (0, 0), 'rh_bh', 'rh_bt')
    for field in ('x', 'y', 'z'):
        assert getattr(transform.transform.translation, field) == pytest.approx(
            getattr(expected.transform.translation, field), abs=1e-12)
    for field in ('x', 'y', 'z', 'w'):
        assert getattr(transform.transform.rotation, field) == pytest.approx(
            getattr(expected.transform.rotation, field), abs=1e-12)


def test_markers_estimated_throttled_as_the_node(work, processed):
    _, _, markers, stamps = work
    _, messages, _, _ = processed
    estimated = messages[TOPICS.markers_estimated]
    rate = {p[0]: p[1] for p in PARAMETERS}['markers_estimated_rate']
    # 30 Hz of a 50 Hz stream: every other frame.
    assert [t for t, _ in estimated] == list(stamps[::2])
    assert (np.diff([t for t, _ in estimated]) >= 1e9 / rate).all()
    t, msg = estimated[0]
    assert [m.ns for m in msg.markers] == ['measured', 'estimated', 'cors']
    assert all(m.header.frame_id == FRAME and ns_of(m.header.stamp) == t for m in msg.markers)
    assert msg.markers[1].text == marker_error_kind(10)
    measured = np.array([(p.x, p.y, p.z) for p in msg.markers[0].points])
    np.testing.assert_allclose(measured, markers[0], rtol=0, atol=1e-12)
    node = conversions.marker_array_from_result(
        HandPipeline(load_calibration(work[0] / 'cal.yaml'), refine_steps=10).process(
            markers[:1]), markers[0], (0, 0), FRAME)
    for ours, theirs in zip(msg.markers, node.markers):
        assert (ours.type, ours.action, ours.scale.x) == (theirs.type, theirs.action,
                                                          theirs.scale.x)
        assert (ours.color.r, ours.color.g, ours.color.b) == pytest.approx(
            (theirs.color.r, theirs.color.g, theirs.color.b))
        np.testing.assert_allclose([(p.x, p.y, p.z) for p in ours.points],
                                   [(p.x, p.y, p.z) for p in theirs.points], atol=1e-9)


def test_the_node_defaults_are_the_tools():
    from hand_kinematics.io.bag_writer import DEFAULT_ESTIMATED_RATE
    from hand_kinematics.ros.marker_input import DEFAULT_FRAME
    from hand_kinematics.ros.node import NODE_NAME as node_name
    defaults = {p[0]: p[1] for p in PARAMETERS}
    assert defaults['markers_estimated_rate'] == DEFAULT_ESTIMATED_RATE
    assert node_name == NODE_NAME and DEFAULT_FRAME == 'world'
    assert node_topics('/lab').joint_states == '/lab/joint_states'
    assert node_topics('/lab').markers_estimated == '/lab/hand_kinematics_node/markers_estimated'


def test_exact_stamps_from_a_marker_bag(work):
    d, _, _, stamps = work
    from hand_kinematics.io import read_markers
    time, _ = read_markers(d / 'd2_markers')
    assert (stamps_from_seconds(time) != stamps).any()   # a float of seconds loses them
    exact, frame = marker_stamps(d / 'd2_markers', time)
    assert frame == FRAME
    np.testing.assert_array_equal(exact, stamps)
    rounded, frame = marker_stamps(d / 's1.csv', np.array([0.0, 0.01, 1.5]))
    assert frame is None
    np.testing.assert_array_equal(rounded, [0, 10_000_000, 1_500_000_000])


def test_mcap_by_name_and_by_option(work, tmp_path, capsys):
    d = work[0]
    for bag, extra in (('out.mcap', ()), ('out_bag', ('--bag-storage', 'mcap'))):
        status, out, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml',
                                    '--input', d / 's1.csv', '--output',
                                    tmp_path / f'{bag}.csv', '--bag', tmp_path / bag, *extra)
        assert status == 0, err
        messages, storage, _ = read_bag(tmp_path / bag)
        assert storage == 'mcap'
        # A CSV input has no frame: the node's default, stamps from its times.
        tf = messages[TOPICS.tf]
        assert tf[0][1].transforms[0].header.frame_id == 'world'
        assert [t for t, _ in tf[:3]] == [0, 20_000_000, 40_000_000]
    assert storage_for('x.MCAP') == 'mcap' and storage_for('x') == 'sqlite3'


def test_an_existing_bag_is_refused_and_kept(work, tmp_path, capsys):
    d = work[0]
    bag = tmp_path / 'old_bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('mine\n')
    status, out, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                                d / 's1.csv', '--output', tmp_path / 'r.csv', '--bag', bag)
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and 'exists already' in err and str(bag) in err
    assert (bag / 'metadata.yaml').read_text() == 'mine\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['old_bag']   # nothing written
    with pytest.raises(FileExistsError):
        check_new_bag(bag)


def test_unknown_storage_is_refused(work, tmp_path, capsys):
    d = work[0]
    status, out, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                                d / 's1.csv', '--output', tmp_path / 'r.csv', '--bag',
                                tmp_path / 'b', '--bag-storage', 'rosbag1')
    assert status == 2 and "invalid choice: 'rosbag1'" in err
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="unknown bag storage 'zip'"):
        storage_for(Path('b'), 'zip')


def test_message_templates_are_the_serialised_messages():
    """The patched templates give the bytes rosbags serialises for the same message."""
    from hand_kinematics.io.bag_writer import _Messages
    build = _Messages()
    rng = np.random.default_rng(3)
    names = prefixed_joint_names('lh_')
    links = [('mocap', 'lh_bh'), ('lh_bh', 'lh_cor_thumb_cmc'), ('lh_bh', 'lh_cor_index_mcp')]
    for ns in (0, 1, T0_NS, 2**31 * 10**9 - 1):
        for count in (26, 3):
            q = rng.normal(size=count)
            assert build.joint_state_fast(ns, names[:count], q) == build.joint_state(
                ns, names[:count], q)
        poses = rng.normal(size=(len(links), 7))
        assert build.tf_message_fast(ns, links, poses) == build.tf_message(ns, links, poses)
        assert build.tf_message_fast(ns, links[:1], poses[:1]) == build.tf_message(
            ns, links[:1], poses[:1])


def test_rclpy_reads_the_bag_with_the_installed_messages(processed, tmp_path_factory, work):
    """
    Check the bag's types against the installed ROS messages (type hashes, rclpy).

    The same type hashes, and rclpy deserialises every message with its own classes (the
    bytes ros2 bag play hands to DDS).
    """
    import json

    from ament_index_python.packages import get_package_share_directory
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray
    import yaml
    classes = {'sensor_msgs/msg/JointState': JointState, 'tf2_msgs/msg/TFMessage': TFMessage,
               'visualization_msgs/msg/MarkerArray': MarkerArray}
    d = work[0]
    out = tmp_path_factory.mktemp('rclpy')
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 's1.csv'),
                 '--output', str(out / 'r.csv'), '--bag', str(out / 'b')]) == 0
    info = yaml.safe_load((out / 'b' / 'metadata.yaml').read_text())
    for topic in info['rosbag2_bagfile_information']['topics_with_message_count']:
        meta = topic['topic_metadata']
        package, _, name = meta['type'].split('/')
        with open(Path(get_package_share_directory(package)) / 'msg' / f'{name}.json') as f:
            hashes = [h['hash_string'] for h in json.load(f)['type_hashes']
                      if h['type_name'] == meta['type']]
        assert meta['type_description_hash'] == hashes[0], meta['name']
    with Reader(out / 'b') as reader:
        for connection, t, raw in reader.messages():
            msg = deserialize_message(bytes(raw), classes[connection.msgtype])
            if connection.topic == TOPICS.joint_states:
                assert list(msg.name) == list(prefixed_joint_names('rh_'))
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
            elif connection.topic == TOPICS.tf:
                assert msg.transforms[0].header.frame_id == 'world'
                assert msg.transforms[0].child_frame_id == 'rh_bh'


@pytest.mark.parametrize('option, value, words', [
    ('--namespace', 'lab', 'must start with /'), ('--prefix', 'r h', 'letters, digits')])
def test_bad_bag_options_are_refused_before_any_work(work, tmp_path, capsys, option, value,
                                                     words):
    d = work[0]
    status, out, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                                d / 's1.csv', '--output', tmp_path / 'r.csv', '--bag',
                                tmp_path / 'b', option, value)
    assert status == 2 and option in err and words in err and len(err.splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_namespace_and_prefix_name_the_topics_and_frames(work, tmp_path, capsys):
    d = work[0]
    status, out, err = run_tool(capsys, 'process', '--calibration', d / 'cal.yaml', '--input',
                                d / 's1.csv', '--output', tmp_path / 'r.csv', '--bag',
                                tmp_path / 'b', '--namespace', '/lab', '--prefix', 'p_',
                                '--frame-id', 'vicon', '--markers-estimated-rate', '0')
    assert status == 0, err
    messages, _, types = read_bag(tmp_path / 'b')
    assert sorted(types) == ['/lab/joint_states', '/tf', '/tf_static']
    assert list(messages['/lab/joint_states'][0][1].name) == list(prefixed_joint_names('p_'))
    first = messages['/tf'][0][1].transforms
    assert (first[0].header.frame_id, first[0].child_frame_id) == ('vicon', 'p_bh')
    assert messages['/tf_static'][0][1].transforms[0].child_frame_id == 'p_bt'
