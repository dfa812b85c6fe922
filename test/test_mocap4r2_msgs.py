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
mocap4r2_msgs: the message package in use, the label rule, the conversion at the boundary.

* the ``mocap4r2_msgs`` in use (a distro's, or the stand-in of interfaces/mocap4r2_msgs) has
  upstream's RIHS01 type hashes, as written down in interfaces/mocap4r2_msgs/README.md and
  as ``rosbags`` computes them from the ``.msg`` files; the stand-in is used only without a
  distro; the rosbag2 reader's definitions are the same text;
* :mod:`hand_kinematics.mocap_labels`: index maps, the name-or-index rule;
* ``conversions.parsed_from_mocap4r2``: a Markers message with names and the same with
  indices through a map give the same canonical frame; unknown indices are reported.
"""

import json
import os
from pathlib import Path

from hand_kinematics.io.rosbag import MOCAP4R2_DEFINITIONS
from hand_kinematics.mocap_labels import marker_label, parse_index_map, USE_BOTH, USE_INDEX
from hand_kinematics.model.names import LANDMARKS
from hand_kinematics.simulator import simulate
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
INTERFACE = REPO_ROOT / 'interfaces' / 'mocap4r2_msgs'
#: Upstream's hashes (interfaces/mocap4r2_msgs/README.md says how they were checked).
UPSTREAM_HASHES = {
    'mocap4r2_msgs/msg/Marker':
        'RIHS01_0cadb14b00eb93dfd5d1b774f04f13efc0c2e08a3bee1abbaef9f67f6b10b943',
    'mocap4r2_msgs/msg/Markers':
        'RIHS01_36a59e85fa0dcebed1f0a91d748ca17e259b187f779e725af5c6701e8a03054a',
}


def _share():
    """Return the share folder of the mocap4r2_msgs in use (skip if there is none)."""
    pytest.importorskip('mocap4r2_msgs.msg')
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('mocap4r2_msgs'))


def _is_stand_in():
    try:
        return 'Stand-in' in (_share() / 'package.xml').read_text()
    except Exception:  # noqa: BLE001 - no package at all: not the stand-in either
        return False


# ------------------------------------------------------------------ the message package

def test_type_hashes_match_upstream():
    """The built package's hashes (rosidl) equal upstream's and rosbags' computation."""
    rosbags_typesys = pytest.importorskip('rosbags.typesys')
    share = _share()
    built = {}
    for name in ('Marker', 'Markers'):
        description = json.loads((share / 'msg' / f'{name}.json').read_text())
        built.update({h['type_name']: h['hash_string'] for h in description['type_hashes']})
    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_KILTED)
    types = {}
    for name in ('Marker', 'Markers'):
        types.update(rosbags_typesys.get_types_from_msg(
            (INTERFACE / 'msg' / f'{name}.msg').read_text(), f'mocap4r2_msgs/msg/{name}'))
    store.register(types)
    for name, expected in UPSTREAM_HASHES.items():
        assert built[name] == expected, name
        assert store.hash_rihs01(name) == expected, name


def test_message_fields():
    msg = pytest.importorskip('mocap4r2_msgs.msg')
    assert msg.Markers.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'frame_number': 'uint32',
        'markers': 'sequence<mocap4r2_msgs/Marker>'}
    assert msg.Marker.get_fields_and_field_types() == {
        'id_type': 'int8', 'marker_index': 'int32', 'marker_name': 'string',
        'translation': 'geometry_msgs/Point'}
    assert (msg.Marker.USE_NAME, msg.Marker.USE_INDEX, msg.Marker.USE_BOTH) == (0, 1, 2)


@pytest.mark.skipif(not _is_stand_in(), reason='the real mocap4r2_msgs of a distro is in use')
def test_stand_in_is_used_only_without_a_distro():
    """In the plain-Python venv, mocap4r2_msgs is the stand-in built from interfaces/."""
    import mocap4r2_msgs
    assert (_share() / 'package.xml').read_text() == (INTERFACE / 'package.xml').read_text()
    assert Path(mocap4r2_msgs.__file__).resolve().is_relative_to(Path(os.sys.prefix).resolve())


def test_stand_in_definitions_are_upstream_files_with_their_licence():
    assert sorted(p.name for p in (INTERFACE / 'msg').iterdir()) == ['Marker.msg', 'Markers.msg']
    assert 'Apache License' in (INTERFACE / 'LICENSE').read_text()
    for name, text in MOCAP4R2_DEFINITIONS.items():
        assert (INTERFACE / 'msg' / f'{name.rsplit("/", 1)[1]}.msg').read_text() == text, name


# ------------------------------------------------------------------ the label rule

def test_parse_index_map():
    assert parse_index_map(['0=BH0', ' 17 = RHand:Tip2 ', '']) == {0: 'BH0', 17: 'RHand:Tip2'}
    assert parse_index_map({3: 'BHx'}) == {3: 'BHx'}
    assert parse_index_map(None) == {}
    for bad, match in ((['0:BH0'], 'must read "index=label"'), (['x=BH0'], 'not an integer'),
                       (['1='], 'empty label'), (['1=BH0', '1=BHx'], 'mapped twice'),
                       ([f'{1 << 31}=BH0'], 'outside int32')):
        with pytest.raises(ValueError, match=match):
            parse_index_map(bad)


def test_marker_label_rule():
    index_map = {7: 'BH0'}
    assert marker_label(0, 7, 'Tip2', index_map) == 'Tip2'            # USE_NAME: the name
    assert marker_label(USE_BOTH, 7, 'Tip2', index_map) == 'Tip2'     # both: the name
    assert marker_label(USE_INDEX, 7, 'Tip2', index_map) == 'BH0'     # USE_INDEX: the index
    assert marker_label(0, 7, '  ', index_map) == 'BH0'               # no name: the index
    assert marker_label(USE_INDEX, 8, 'Tip2', index_map) is None      # unknown index


# ------------------------------------------------------------------ the boundary

def _markers_msg(frame, stamp, frame_id, names=None, indices=None):
    """Return a mocap4r2_msgs Markers of one (25, 3) frame, by name or by index."""
    msg_mod = pytest.importorskip('mocap4r2_msgs.msg')
    from geometry_msgs.msg import Point
    msg = msg_mod.Markers()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame_id
    msg.frame_number = 12
    for k, xyz in enumerate(frame):
        marker = msg_mod.Marker(translation=Point(x=xyz[0], y=xyz[1], z=xyz[2]))
        if names is not None:
            marker.id_type, marker.marker_name = msg_mod.Marker.USE_NAME, names[k]
        else:
            marker.id_type, marker.marker_index = msg_mod.Marker.USE_INDEX, indices[k]
        msg.markers.append(marker)
    return msg


def test_names_and_indices_give_the_same_frame():
    conversions = pytest.importorskip('hand_kinematics.ros.conversions')
    frame = simulate('D2', duration=0.1, rate=100.0, seed=2).markers[3]
    rng = np.random.default_rng(2)
    indices = [int(i) for i in rng.permutation(1000)[:len(LANDMARKS)]]
    index_map = parse_index_map([f'{i}=RHand:{name}' for i, name in zip(indices, LANDMARKS)])
    named = conversions.parsed_from_mocap4r2(
        _markers_msg(frame, (5, 250), 'vicon', names=[f'RHand:{n}' for n in LANDMARKS]), {})
    by_index = conversions.parsed_from_mocap4r2(
        _markers_msg(frame, (5, 250), 'vicon', indices=indices), index_map)
    assert named.unknown_indices == by_index.unknown_indices == ()
    out = []
    for mocap in (named, by_index):
        markers, report = conversions.markers_from_parsed(mocap.parsed, 'ns')
        assert report.frame_id == 'vicon' and report.stamp == (5, 250)
        assert not report.unknown and not report.missing
        out.append(markers)
    np.testing.assert_array_equal(out[0], frame)
    np.testing.assert_array_equal(out[1], out[0])


def test_unknown_indices_are_left_out_and_named():
    conversions = pytest.importorskip('hand_kinematics.ros.conversions')
    frame = simulate('S1', duration=0.1, rate=100.0, seed=3).markers[0]
    indices = list(range(100, 100 + len(LANDMARKS)))
    index_map = {i: name for i, name in zip(indices, LANDMARKS) if name != 'Tip5'}
    indices[LANDMARKS.index('Tip4')] = 999  # not in the map either
    mocap = conversions.parsed_from_mocap4r2(
        _markers_msg(frame, (1, 0), 'mocap', indices=indices), index_map)
    assert mocap.unknown_indices == (999, 100 + LANDMARKS.index('Tip5'))
    markers, report = conversions.markers_from_parsed(mocap.parsed, 'ns')
    assert report.missing == ['Tip4', 'Tip5']
    known = [k for k, name in enumerate(LANDMARKS) if name not in ('Tip4', 'Tip5')]
    np.testing.assert_array_equal(markers[known], frame[known])


def test_node_parameters_refuse_bad_values():
    node_parameters = pytest.importorskip('hand_kinematics.ros.node_parameters')
    validate = node_parameters.validate_parameter
    assert validate('input_type', 'mocap4r2_markers') is None
    assert 'input_type' in validate('input_type', 'markers')
    assert validate('marker_index_map', ['']) is None
    assert validate('marker_index_map', ['3=BH0', '4=RHand:BHx']) is None
    assert 'not an integer' in validate('marker_index_map', ['three=BH0'])
