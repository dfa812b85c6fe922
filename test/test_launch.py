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
Launch files: always byte-compiled; built and checked only where launch_ros exists.

Where launch and launch_ros are installed (a distro, or a venv with them), each launch
description is built, and the set-up functions of ``hand_kinematics.launch.py`` and
``teleop.launch.py`` are run with fake arguments (a made-up robot URDF, a calibration file
that does not exist), without starting anything: the actions they return, their order
(robot_state_publisher before the nodes) and the packages they require are checked.
"""

import importlib.util
import py_compile

import pytest

LAUNCH_FILES = ('hand_kinematics.launch.py', 'demo.launch.py', 'teleop.launch.py')

FAKE_ROBOT_URDF = """<?xml version="1.0"?>
<robot name="fake_hand">
  <link name="fake_palm"/>
  <link name="fake_finger"/>
  <joint name="fake_joint" type="revolute">
    <parent link="fake_palm"/>
    <child link="fake_finger"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def _load_launch_module(repo_root, name):
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'),
                                                  repo_root / 'launch' / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run_set_up(module, arguments, monkeypatch, packages_found=True):
    """
    Build ``module``'s description, apply ``arguments`` and run its OpaqueFunction.

    Returns the actions it returns and the packages it required (recorded; with
    ``packages_found=False`` the launch file's own package check runs instead).
    """
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    required = []
    if packages_found:
        monkeypatch.setattr(module, '_require_packages',
                            lambda packages: required.extend(p for p, _ in packages))
    description = module.generate_launch_description()
    context = LaunchContext()
    context.launch_configurations.update(arguments)
    for entity in description.entities:
        if isinstance(entity, DeclareLaunchArgument):
            entity.execute(context)  # sets the default of every argument not given
    set_up = [e for e in description.entities if isinstance(e, OpaqueFunction)]
    assert len(set_up) == 1
    return set_up[0].execute(context), required


def _started(actions):
    """Return ``(package, executable)`` of every launch_ros Node in ``actions``, in order."""
    from launch_ros.actions import Node

    assert all(isinstance(a, Node) for a in actions), actions
    return [(a.node_package, a.node_executable) for a in actions]


def _launch_imports():
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    pytest.importorskip('ament_index_python')


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_compiles(repo_root, tmp_path, name):
    py_compile.compile(str(repo_root / 'launch' / name), cfile=str(tmp_path / 'out.pyc'),
                       doraise=True)


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_arguments_have_descriptions(repo_root, name):
    _launch_imports()
    from launch.actions import DeclareLaunchArgument

    description = _load_launch_module(repo_root, name).generate_launch_description()
    arguments = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    assert arguments
    names = {argument.name for argument in arguments}
    assert {'use_rviz', 'use_robot_state_publisher'} <= names, name
    assert 'rviz' not in names  # the README's old name: the argument is use_rviz
    for argument in arguments:
        text = (argument.description or '').strip()
        assert text and text != 'no description given', argument.name


def test_readme_uses_the_real_launch_argument_names(repo_root):
    """The README's launch lines name arguments the launch files declare (no ``rviz:=``)."""
    readme = (repo_root / 'README.md').read_text(encoding='utf-8')
    assert 'rviz:=' not in readme.replace('use_rviz:=', '')
    assert 'use_robot_state_publisher:=false' in readme


@pytest.mark.parametrize('use_state_publisher', ['true', 'false'])
def test_main_launch_starts_state_publisher_first(repo_root, tmp_path, monkeypatch,
                                                  use_state_publisher):
    _launch_imports()
    module = _load_launch_module(repo_root, 'hand_kinematics.launch.py')
    actions, required = _run_set_up(module, {
        'calibration_file': str(tmp_path / 'absent.yaml'),
        'use_robot_state_publisher': use_state_publisher,
        'use_rviz': 'true'}, monkeypatch)
    started = _started(actions)
    if use_state_publisher == 'true':
        assert started == [('robot_state_publisher', 'robot_state_publisher'),
                           ('hand_kinematics', 'hand_kinematics_node'), ('rviz2', 'rviz2')]
        assert required == ['robot_state_publisher', 'rviz2']
    else:
        assert started == [('hand_kinematics', 'hand_kinematics_node'), ('rviz2', 'rviz2')]
        assert required == ['rviz2']


def test_main_launch_refuses_before_starting_anything(repo_root, tmp_path, monkeypatch):
    """A missing robot_state_publisher stops the set-up before any action is returned."""
    _launch_imports()
    import ament_index_python.packages as packages

    real = packages.get_package_prefix

    def without_state_publisher(name):
        # robot_state_publisher is missing here, whether or not this machine has it.
        if name == 'robot_state_publisher':
            raise packages.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(packages, 'get_package_prefix', without_state_publisher)
    module = _load_launch_module(repo_root, 'hand_kinematics.launch.py')
    with pytest.raises(RuntimeError, match='robot_state_publisher.*'
                                           'use_robot_state_publisher:=false'):
        _run_set_up(module, {'calibration_file': str(tmp_path / 'absent.yaml')}, monkeypatch,
                    packages_found=False)


def test_teleop_launch_builds_with_fake_arguments(repo_root, tmp_path, monkeypatch):
    _launch_imports()
    robot_urdf = tmp_path / 'fake_hand.urdf'
    robot_urdf.write_text(FAKE_ROBOT_URDF, encoding='utf-8')
    module = _load_launch_module(repo_root, 'teleop.launch.py')
    arguments = {'robot': 'allegro_right', 'robot_urdf': str(robot_urdf),
                 'calibration_file': str(tmp_path / 'absent.yaml'), 'robot_offset': '0.25'}
    actions, required = _run_set_up(module, dict(arguments), monkeypatch)
    started = _started(actions)
    assert started == [
        ('robot_state_publisher', 'robot_state_publisher'),  # the human hand
        ('robot_state_publisher', 'robot_state_publisher'),  # the robot hand, in robot/
        ('tf2_ros', 'static_transform_publisher'),
        ('hand_kinematics', 'hand_kinematics_node'),
        ('hand_kinematics', 'hand_retargeting_node'),
        ('rviz2', 'rviz2'),
    ]
    assert required == ['robot_state_publisher', 'tf2_ros', 'rviz2']
    beside = [''.join(getattr(part, 'text', '') for part in arg) for arg in actions[2].cmd]
    start = beside.index('--x')
    assert beside[start:start + 10] == [
        '--x', '0', '--y', '0.25', '--z', '0', '--frame-id', 'mocap',
        '--child-frame-id', 'robot/fake_palm']  # the fake URDF's root, prefixed

    actions, required = _run_set_up(module, dict(arguments, use_robot_state_publisher='false',
                                                 use_rviz='false'), monkeypatch)
    assert _started(actions) == [
        ('hand_kinematics', 'hand_kinematics_node'),
        ('hand_kinematics', 'hand_retargeting_node')]
    assert required == []
