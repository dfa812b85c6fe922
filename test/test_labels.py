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
The one label rule (``hand_kinematics.labels``) of the live node and every file reader.

The first tests are the label cases of ``test_conversions.py`` written against this module's
``LabelResolver`` and ``parse_label_map``: ``ros/conversions.py`` re-exports them.
"""

import subprocess
import sys

from hand_kinematics import labels
from hand_kinematics.labels import (
    absent_by_digit, check_absent, LabelResolver, match_labels, parse_label_map, resolve_label)
from hand_kinematics.model.names import LANDMARKS
import numpy as np
import pytest

MAP = ['IndexTip=Tip2', 'HandOrigin = BH0']


def _resolve_frame(resolver, names):
    """Resolve one frame's labels like ``conversions.markers_from_parsed`` does."""
    hits = {}
    for k, name in enumerate(names):
        index = resolver(name)
        if index >= 0:
            hits.setdefault(index, []).append(k)
    return {LANDMARKS[i]: ks[0] for i, ks in hits.items() if len(ks) == 1}, \
        sorted(LANDMARKS[i] for i, ks in hits.items() if len(ks) > 1)


# ------------------------------------------------- the cases of test_conversions.py

def test_canonical_labels_resolve_to_their_index():
    resolver = LabelResolver()
    assert [resolver(n) for n in LANDMARKS] == list(range(len(LANDMARKS)))
    # An empty label (the unused label field of a marker) is unknown.
    assert resolver('') == -1


def test_prefix_and_map():
    names = ['RHand:' + n for n in LANDMARKS]
    names[LANDMARKS.index('Tip2')] = 'RHand:IndexTip'
    names[LANDMARKS.index('BH0')] = 'HandOrigin'   # mapped by its full label
    order = np.random.default_rng(0).permutation(len(names))
    resolver = LabelResolver(MAP, label_prefix='RHand:')
    found, dupes = _resolve_frame(resolver, [names[i] for i in order])
    assert not dupes
    assert {n: order[k] for n, k in found.items()} == {n: i for i, n in enumerate(LANDMARKS)}


def test_unknown_and_duplicate():
    resolver = LabelResolver()
    found, dupes = _resolve_frame(resolver, list(LANDMARKS) + ['Wand1', 'PIP3'])
    assert resolver('Wand1') == -1
    assert dupes == ['PIP3'] and 'PIP3' not in found and len(found) == 24


@pytest.mark.parametrize('entries', [['Tip2'], ['a='], ['a=NoSuchLabel'], ['a=BH0', 'a=BHx']])
def test_bad_label_map(entries):
    with pytest.raises(ValueError):
        parse_label_map(entries)
    with pytest.raises(ValueError):
        LabelResolver(entries)


def test_label_map_messages_are_kept():
    """The node's messages, moved unchanged."""
    with pytest.raises(ValueError, match='must read "their_label=canonical"'):
        parse_label_map(['Tip2'])
    with pytest.raises(ValueError, match="'a'='' has an empty side"):
        parse_label_map(['a='])
    with pytest.raises(ValueError, match="'NoSuchLabel' is not a canonical label"):
        parse_label_map(['a=NoSuchLabel'])
    with pytest.raises(ValueError, match="label 'a' is mapped twice"):
        parse_label_map(['a=BH0', 'a=BHx'])
    assert parse_label_map([' a = BH0 ', 'b=Tip1']) == {'a': 'BH0', 'b': 'Tip1'}
    assert parse_label_map({'a': 'BH0'}) == {'a': 'BH0'}
    assert parse_label_map(None) == {} and parse_label_map(()) == {}


def test_resolver_cache_is_bounded():
    resolver = LabelResolver()
    for k in range(labels.CACHE_SIZE + 500):
        assert resolver(f'junk{k}') == -1
    assert len(resolver._cache) == labels.CACHE_SIZE
    assert resolver('BH0') == 0 and resolver('junk0') == -1   # still answers past the bound
    assert resolver.label_map == {} and resolver.label_prefix == ''


def test_drop_in_for_markers_from_parsed():
    """``conversions.markers_from_parsed(..., resolver=labels.LabelResolver(...))`` works."""
    cv = pytest.importorskip('hand_kinematics.ros.conversions',
                             reason='ROS message packages are not importable')
    from test_conversions import parsed   # the node tests' own message builder
    names = ['RHand:' + n for n in LANDMARKS]
    names[LANDMARKS.index('Tip2')] = 'RHand:IndexTip'
    names[LANDMARKS.index('BH0')] = 'HandOrigin'
    frame = np.arange(75, dtype=float).reshape(25, 3) * 0.001
    markers, report = cv.markers_from_parsed(
        parsed(names, frame), 'ns', resolver=LabelResolver(MAP, label_prefix='RHand:'))
    np.testing.assert_array_equal(markers, frame)
    assert not report.label_problems


# ------------------------------------------------------------------ the unified rule

@pytest.mark.parametrize('label, prefix, expected', [
    ('PIP2', '', 'PIP2'),
    ('  PIP2 ', '', 'PIP2'),                      # white space is ignored
    ('RHand:PIP2', '', 'PIP2'),                   # no prefix configured: Subject: stripped
    ('Sub01:RHand:PIP2', '', 'PIP2'),             # up to the last ':'
    ('RHand:PIP2', 'RHand:', 'PIP2'),
    ('LHand:PIP2', 'RHand:', None),               # another subject
    ('PIP2', 'RHand:', 'PIP2'),                   # canonical as is
    ('RHand_PIP2', 'RHand_', 'PIP2'),             # any configured prefix
    ('RHand_PIP2', '', None),                     # only ':' is a Subject: prefix
    ('RHand:IndexTip', '', 'Tip2'),               # map on the stripped name
    ('RHand:IndexTip', 'RHand:', 'Tip2'),
    ('HandOrigin', 'RHand:', 'BH0'),              # map on the whole label
    ('RHand:', 'RHand:', None),
    ('', '', None),
    ('Wand', '', None),
])
def test_rule(label, prefix, expected):
    label_map = parse_label_map(MAP)
    assert resolve_label(label, label_map, prefix) == expected
    index = LabelResolver(MAP, prefix)(label)
    assert index == (-1 if expected is None else LANDMARKS.index(expected))


def test_map_order_whole_label_first_and_relabelling():
    label_map = parse_label_map(['RHand:X=Tip1', 'X=Tip2', 'Tip2=Tip3', 'Tip3=Tip2'])
    assert resolve_label('RHand:X', label_map) == 'Tip1'
    assert resolve_label('LHand:X', label_map) == 'Tip2'
    # A map entry for a canonical label re-labels it (two swapped markers undone).
    assert resolve_label('Tip2', label_map) == 'Tip3'
    assert resolve_label('Sub:Tip3', label_map) == 'Tip2'


def test_files_and_live_node_resolve_alike():
    """``match_labels`` (files) gives each label what ``LabelResolver`` (the node) gives it."""
    names = (list(LANDMARKS) + ['RHand:' + n for n in LANDMARKS] + ['LHand:Tip1', 'Wand',
             'RHand:IndexTip', 'HandOrigin', ' BH0 ', 'x:y:MCP3', ''])
    for prefix in ('', 'RHand:', 'LHand:'):
        resolver = LabelResolver(MAP, prefix)
        for name in names:
            match = match_labels([name], MAP, prefix)
            expected = resolver(name)
            got = [k for k, i in enumerate(match.index) if i == 0]
            assert got == ([] if expected < 0 else [expected]), (name, prefix)


def test_match_labels_reports_unknown_duplicates_and_missing():
    names = ['Sub:' + n for n in LANDMARKS if n not in ('PIP2', 'DIP2')] + ['Wand', 'MCP3']
    match = match_labels(names, None)
    assert match.unknown == ('Wand',)
    assert match.duplicates == {'MCP3': ('Sub:MCP3', 'MCP3')}
    assert match.missing == ('PIP2', 'DIP2')
    assert match.absent == ('PIP2', 'DIP2', 'MCP3')   # LANDMARKS order
    assert match.index[LANDMARKS.index('MCP3')] == -1
    assert names[match.index[LANDMARKS.index('Tip5')]] == 'Sub:Tip5'
    # A prefix chooses one subject of two.
    two = ['RHand:' + n for n in LANDMARKS] + ['LHand:' + n for n in LANDMARKS]
    assert set(match_labels(two).duplicates) == set(LANDMARKS)
    right = match_labels(two, label_prefix='RHand:')
    assert [two[i] for i in right.index] == two[:25] and not right.absent
    with pytest.raises(ValueError, match='not a canonical label'):
        match_labels(names, {'Wand': 'Tip9'})


def test_absent_markers_by_digit():
    assert absent_by_digit(['Tip5', 'BTx', 'BH0', 'PIP2']) == {
        'palm': ('BH0',), 'thumb': ('BTx',), 'index': ('PIP2',), 'little': ('Tip5',)}
    lines = check_absent(['PIP2', 'DIP2', 'BTx', 'BTy'], 'trial.c3d', unknown=['Wand'])
    assert lines[0].startswith("trial.c3d: thumb: no point for ['BTx', 'BTy']: those markers "
                               'are NaN (processing does not use them')
    assert lines[1] == ("trial.c3d: index: no point for ['PIP2', 'DIP2']: that digit is "
                        'invalid (NaN) in every frame; the other digits are processed')
    assert "['Wand']" in lines[2]
    assert check_absent([], 'x') == []
    with pytest.raises(ValueError) as err:
        check_absent(['BHx', 'Tip1'], 'trial.c3d', ['A:BH0', 'A:BHy', 'BHx', 'B:BHx'],
                     {'BHx': ('BHx', 'B:BHx')})
    msg = str(err.value)
    assert msg.startswith("trial.c3d: no point for the palm cluster ['BHx']")
    assert "{'BHx': ['BHx', 'B:BHx']}" in msg and "'A:BH0'" in msg and '--label-map' in msg


def test_labels_module_is_ros_free():
    code = ('import sys, hand_kinematics.labels, hand_kinematics.io.c3d, '
            'hand_kinematics.io.markers_csv, hand_kinematics.io.rosbag; '
            "bad = [m for m in sys.modules if m == 'rclpy' or m.split('.')[0].endswith('_msgs')]; "
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
