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
rosbag2 bags of ``mocap4r2_msgs/msg/Markers``, written here with rosbags' Writer, read back.

The messages are built with rosbags' type store classes (the mocap4r2 definitions registered
from :data:`hand_kinematics.io.rosbag.MOCAP4R2_DEFINITIONS`) from noise-free, seeded
simulator trials, by name or by index; accuracy is checked against the simulator's truth. A
bag without a marker topic is refused in one line naming the topics and types it has.
"""

import logging

from hand_kinematics.io import read_markers
from hand_kinematics.io.results_csv import read_result_csv
from hand_kinematics.io.rosbag import MOCAP4R2_MARKERS, read_rosbag, register_mocap4r2
from hand_kinematics.model.names import JOINTS, LANDMARKS
from hand_kinematics.simulator import simulate
from hand_kinematics.tools.cli import main
import numpy as np
import pytest

pytest.importorskip('rosbags', reason='rosbags is not installed (the project venv has it)')
from rosbags import typesys  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

STORE = typesys.get_typestore(typesys.Stores.ROS2_KILTED)
register_mocap4r2(typesys, STORE)
T0 = 200.0
RATE = 50.0
SEED = 8
#: The driver's marker indices of the 25 landmarks (seeded).
INDICES = [int(i) for i in np.random.default_rng(SEED).permutation(500)[:len(LANDMARKS)]]
INDEX_MAP = dict(zip(INDICES, LANDMARKS))


@pytest.fixture(scope='module')
def trials():
    """Noise-free seeded S1 and D2 simulations."""
    return (simulate('S1', duration=0.5, rate=RATE, seed=SEED),
            simulate('D2', duration=2.0, rate=RATE, seed=SEED))


def _markers_msg(frame, stamp_ns, by='name', frame_id='qualisys'):
    """Return one Markers message (rosbags class) of a (25, 3) frame."""
    t = STORE.types
    marker = t['mocap4r2_msgs/msg/Marker']
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    items = []
    for name, index, xyz in zip(LANDMARKS, INDICES, frame):
        if not np.isfinite(xyz).all():
            continue
        point = t['geometry_msgs/msg/Point'](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
        if by == 'name':
            items.append(marker(id_type=marker.USE_NAME, marker_index=0,
                                marker_name=f'Subject1:{name}', translation=point))
        else:
            items.append(marker(id_type=marker.USE_INDEX, marker_index=index, marker_name='',
                                translation=point))
    header = t['std_msgs/msg/Header'](
        stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)
    return t[MOCAP4R2_MARKERS](header=header, frame_number=0, markers=items)


def _stamps_ns(n):
    return [round((T0 + i / RATE) * 1e9) for i in range(n)]


def write_bag(path, markers, by='name', storage=StoragePlugin.SQLITE3, msgdef=True,
              edit=None):
    """Write one Markers message per frame of ``markers`` (N, 25, 3) on ``/markers``."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        if msgdef:
            conn = writer.add_connection('/markers', MOCAP4R2_MARKERS, typestore=STORE)
        else:  # as older recorders write: no definition in the bag
            conn = writer.add_connection('/markers', MOCAP4R2_MARKERS, msgdef='',
                                         rihs01=STORE.hash_rihs01(MOCAP4R2_MARKERS))
        for frame, stamp in zip(markers, _stamps_ns(len(markers))):
            msg = _markers_msg(frame, stamp, by)
            if edit is not None:
                edit(msg)
            writer.write(conn, stamp, STORE.serialize_cdr(msg, MOCAP4R2_MARKERS))
    return path


@pytest.mark.parametrize('storage', [StoragePlugin.SQLITE3, StoragePlugin.MCAP],
                         ids=lambda s: s.name.lower())
def test_named_bag_reads_back_the_simulation(tmp_path, trials, storage):
    d2 = trials[1]
    bag = write_bag(tmp_path / 'named', d2.markers, storage=storage)
    time, markers = read_markers(bag)
    np.testing.assert_allclose(time, T0 + d2.time, rtol=0, atol=1e-9)
    np.testing.assert_allclose(markers, d2.markers, rtol=0, atol=1e-12)


def test_indexed_bag_through_the_map_equals_names(tmp_path, trials):
    d2 = trials[1]
    named = read_rosbag(write_bag(tmp_path / 'named', d2.markers))
    # Without stored definitions too: the reader registers the mocap4r2 types itself.
    bag = write_bag(tmp_path / 'indexed', d2.markers, by='index', msgdef=False)
    indexed = read_rosbag(bag, index_map=[f'{i}={n}' for i, n in INDEX_MAP.items()])
    np.testing.assert_array_equal(indexed[0], named[0])
    np.testing.assert_array_equal(indexed[1], named[1])
    with pytest.raises(ValueError, match=r'no marker has a label: marker_index 17, 20, '):
        read_rosbag(bag)  # no map: no marker has a label


def test_unknown_indices_are_logged_and_ignored(tmp_path, trials, caplog):
    d2 = trials[1]
    tip2 = LANDMARKS.index('Tip2')

    def unmap_tip2(msg):
        msg.markers[tip2].marker_index = 9999

    bag = write_bag(tmp_path / 'unknown', d2.markers, by='index', edit=unmap_tip2)
    with caplog.at_level(logging.WARNING):
        _, markers = read_rosbag(bag, index_map=INDEX_MAP)
    assert 'ignored 101 marker(s) with a marker_index not in the index map' in caplog.text
    assert 'no marker_name: indices 9999\n' in caplog.text
    assert np.isnan(markers[:, tip2]).all()
    known = [k for k in range(len(LANDMARKS)) if k != tip2]
    np.testing.assert_allclose(markers[:, known], d2.markers[:, known], rtol=0, atol=1e-12)


def test_bag_without_a_marker_topic_is_one_clear_line(tmp_path, capsys):
    path = tmp_path / 'no_markers'
    state = STORE.types['sensor_msgs/msg/JointState']
    header = STORE.types['std_msgs/msg/Header'](
        stamp=STORE.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='')
    with Writer(path, version=9) as writer:
        conn = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                     typestore=STORE)
        writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=STORE)
        msg = state(header=header, name=['a'], position=np.zeros(1), velocity=np.zeros(0),
                    effort=np.zeros(0))
        writer.write(conn, 1, STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    with pytest.raises(ValueError) as info:
        read_rosbag(path)
    message = str(info.value)
    assert '\n' not in message
    assert 'no marker topic' in message and MOCAP4R2_MARKERS in message
    assert '/chatter (std_msgs/msg/String), /joint_states (sensor_msgs/msg/JointState)' \
        in message
    # The tool says the same in one line and exits 2, writing nothing.
    output = tmp_path / 'result.csv'
    cal = tmp_path / 'cal.yaml'
    cal.write_text('not used')
    assert main(['process', '--calibration', str(cal), '--input', str(path), '--output',
                 str(output)]) == 2
    assert not output.exists()
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1


def test_identify_and_process_markers_bags_end_to_end(tmp_path, trials, capsys):
    """Identify from a named bag, process an indexed one with the node's parameter file."""
    s1, d2 = trials
    cal = tmp_path / 'cal.yaml'
    result_csv = tmp_path / 'result.csv'
    s1_bag = write_bag(tmp_path / 's1', s1.markers, storage=StoragePlugin.MCAP)
    d2_bag = write_bag(tmp_path / 'd2', d2.markers, by='index')
    # The node's parameter file gives the index map to the tool too.
    params = tmp_path / 'labels.yaml'
    entries = ', '.join(f"'{i}={name}'" for i, name in INDEX_MAP.items())
    params.write_text(f'/**:\n  ros__parameters:\n    marker_index_map: [{entries}]\n')
    assert main(['identify', '--reference', str(s1_bag), '--hand-length',
                 str(s1.hand_length), '--output', str(cal)]) == 0, capsys.readouterr().err
    assert main(['process', '--calibration', str(cal), '--input', str(d2_bag),
                 '--label-map', str(params), '--output', str(result_csv)]) == 0, \
        capsys.readouterr().err
    result = read_result_csv(result_csv)
    idx = [j for j, name in enumerate(JOINTS) if name.endswith(('_pip_flex', '_dip_flex'))]
    assert np.degrees(np.ptp(d2.q[:, idx], axis=0)).min() > 10.0  # the check is not trivial
    assert np.degrees(np.abs(result['q'][:, idx] - d2.q[:, idx])).max() < 0.5
