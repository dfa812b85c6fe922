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
What the code depends on: a ROS-free core, and a package.xml that declares every import.

* The core (``hand_kinematics/`` outside ``ros/``, the offline tool ``tools/`` included) is
  imported module by module in a fresh interpreter, which must then hold no ROS client
  library and no message package in ``sys.modules`` (no ``rclpy``, no ``*_msgs``, ...).
* Every module that ``hand_kinematics/`` or ``launch/`` imports (at the top or inside a
  function), and every package a launch file starts a node from, has its rosdep key in
  ``package.xml``; the standard library and this package aside, and a short list of
  optional PyPI-only modules that have no rosdep key.
"""

import ast
import json
import os
import re
import subprocess
import sys
import textwrap

from conftest import REPO_ROOT
import pytest

PACKAGE_DIR = REPO_ROOT / 'hand_kinematics'

#: Parts of the package that may use ROS (everything else is the ROS-free core).
ROS_PARTS = ('ros',)

#: Import names whose rosdep key differs from the import name.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'numba': 'python3-numba',
    'llvmlite': 'python3-numba',
    'yaml': 'python3-yaml',
    'lxml': 'python3-lxml',
    'matplotlib': 'python3-matplotlib',
    'mpl_toolkits': 'python3-matplotlib',
    'PIL': 'python3-pil',
    'tqdm': 'python3-tqdm',
    'tf2_ros': 'tf2_ros_py',  # the Python module tf2_ros is the package tf2_ros_py
}

#: Optional modules, imported only where used, with no rosdep key (installed with pip).
OPTIONAL_WITHOUT_ROSDEP_KEY = frozenset({'ezc3d', 'rosbags', 'yourdfpy'})

#: ROS package name patterns (import name = package name) for the ROS-free check.
_ROS_MODULE = re.compile(
    r'^(rclpy|rcl_interfaces|builtin_interfaces|rosidl_\w+|rpyutils|tf2_ros|launch|launch_ros'
    r'|\w+_msgs|\w+_srvs|\w+_interfaces)$')


def core_modules():
    """Return the dotted names of every core module (the package outside ROS_PARTS)."""
    names = []
    for path in sorted(PACKAGE_DIR.rglob('*.py')):
        rel = path.relative_to(REPO_ROOT).with_suffix('')
        if rel.parts[1] in ROS_PARTS or '__pycache__' in rel.parts:
            continue
        parts = rel.parts[:-1] if rel.name == '__init__' else rel.parts
        names.append('.'.join(parts))
    return names


def test_core_module_list_is_complete():
    names = core_modules()
    assert 'hand_kinematics' in names and 'hand_kinematics.pipeline' in names
    assert 'hand_kinematics.tools.cli' in names
    assert not [n for n in names if n.startswith('hand_kinematics.ros')]
    assert len(names) >= 40


def ros_modules_loaded_by(modules):
    """Import ``modules`` in a fresh interpreter; return the ROS modules it then holds."""
    script = textwrap.dedent("""
        import importlib, json, sys
        before = sorted(sys.modules)
        for name in json.loads(sys.argv[1]):
            importlib.import_module(name)
        print(json.dumps([before, sorted(sys.modules)]))
    """)
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
    result = subprocess.run([sys.executable, '-c', script, json.dumps(modules)],
                            capture_output=True, text=True, env=env, cwd=str(REPO_ROOT),
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    before, after = json.loads(result.stdout.strip().splitlines()[-1])
    assert not [m for m in before if _ROS_MODULE.match(m.split('.')[0])]  # a clean start
    return [m for m in after if _ROS_MODULE.match(m.split('.')[0])]


def test_core_does_not_load_ros():
    """Importing every core module in a fresh interpreter loads no ROS module."""
    loaded = ros_modules_loaded_by(core_modules())
    assert loaded == [], 'the ROS-free core loaded ROS modules: %s' % loaded[:20]


def test_the_check_sees_the_ros_layer():
    """The same check does see message packages when the ROS layer is imported."""
    pytest.importorskip('rclpy')
    loaded = ros_modules_loaded_by(['hand_kinematics.ros.conversions'])
    tops = {m.split('.')[0] for m in loaded}
    assert any(top.endswith('_msgs') for top in tops), sorted(tops)


def test_ros_pattern_catches_ros_modules():
    for name in ('rclpy', 'sensor_msgs', 'tf2_msgs', 'std_srvs', 'rcl_interfaces',
                 'builtin_interfaces', 'rosidl_runtime_py', 'tf2_ros', 'launch_ros'):
        assert _ROS_MODULE.match(name), name
    for name in ('numpy', 'hand_kinematics', 'ament_index_python', 'rosbags', 'yaml'):
        assert not _ROS_MODULE.match(name), name


def imported_top_level_modules(paths):
    """Return ``{top-level module: first file importing it}`` of the absolute imports."""
    found = {}
    for path in paths:
        tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], path.relative_to(REPO_ROOT))
    return found


def declared_dependencies():
    """Return the rosdep keys of every ``*depend`` element of package.xml."""
    lxml_etree = pytest.importorskip('lxml.etree')
    root = lxml_etree.parse(str(REPO_ROOT / 'package.xml')).getroot()
    return {
        'exec': {e.text.strip() for e in root if e.tag in ('exec_depend', 'depend')},
        'test': {e.text.strip() for e in root if e.tag in ('test_depend', 'depend')},
    }


def test_package_xml_declares_every_import():
    paths = sorted(PACKAGE_DIR.rglob('*.py')) + sorted((REPO_ROOT / 'launch').glob('*.py'))
    declared = declared_dependencies()['exec']
    missing = []
    for module, where in sorted(imported_top_level_modules(paths).items()):
        if module in sys.stdlib_module_names or module in ('hand_kinematics', '__future__'):
            continue
        if module in OPTIONAL_WITHOUT_ROSDEP_KEY:
            continue
        key = ROSDEP_KEYS.get(module, module)
        if key not in declared:
            missing.append(f'{key} (import {module}, {where})')
    assert not missing, 'package.xml lacks <exec_depend> for: ' + ', '.join(missing)


def test_package_xml_declares_what_the_launch_files_start():
    declared = declared_dependencies()['exec']
    started = set()
    for path in sorted((REPO_ROOT / 'launch').glob('*.launch.py')):
        started.update(re.findall(r"package='([\w]+)'", path.read_text(encoding='utf-8')))
    assert {'hand_kinematics', 'robot_state_publisher', 'rviz2', 'tf2_ros'} <= started
    assert not sorted(started - declared - {'hand_kinematics'})


def test_package_xml_declares_the_test_tools():
    test_deps = declared_dependencies()['test']
    assert {'launch_testing', 'launch_testing_ros', 'python3-pytest',
            'python3-hypothesis'} <= test_deps
    assert {'launch', 'launch_ros', 'ros2launch'} <= declared_dependencies()['exec']
