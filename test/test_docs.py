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
"""Every parameter of the three nodes is documented, with its default, in its docs page."""

import pathlib
import re

from hand_kinematics.model.names import CORS
import pytest

pytestmark = pytest.mark.ros

DOCS = pathlib.Path(__file__).resolve().parents[1] / 'docs'
#: A parameter table row: | `name` | default | description |
ROW = re.compile(r'^\| `([^`]+)` \| ([^|]*) \|', re.M)


def documented(page):
    """Return {parameter: default cell} of every parameter row in ``docs/<page>``."""
    text = (DOCS / page).read_text(encoding='utf-8')
    return {name: cell.strip() for name, cell in ROW.findall(text)}


def default_cell_matches(cell, default):
    """Return True if the table's default cell states ``default`` (units may follow)."""
    if cell.startswith('(required)'):
        return default in ('', None)
    value = cell.strip('`').split('`')[0].strip()
    if value in (repr(default), str(default)):
        return True
    number = value.split(' ')[0]  # '0.05 s'
    try:
        return not isinstance(default, (str, bool, list)) and float(number) == float(default)
    except ValueError:
        return False


@pytest.mark.parametrize('module, page', [
    ('hand_kinematics.ros.node_parameters', 'node.md'),
    ('hand_kinematics.ros.simulator_node', 'node.md'),
    ('hand_kinematics.ros.retargeting_node', 'retargeting.md'),
])
def test_every_parameter_is_documented_with_its_default(module, page):
    import importlib
    table = importlib.import_module(module).PARAMETERS
    rows = documented(page)
    # The 15 offsets.<cor> parameters share one row.
    names = {('offsets.<cor>' if p[0] in {f'offsets.{c}' for c in CORS} else p[0]): p[1]
             for p in table}
    missing = sorted(set(names) - set(rows))
    assert not missing, f'docs/{page} has no row for {missing}'
    wrong = {n: (rows[n], d) for n, d in names.items() if not default_cell_matches(rows[n], d)}
    assert not wrong, f'docs/{page}: default cell differs from the code (cell, code): {wrong}'
