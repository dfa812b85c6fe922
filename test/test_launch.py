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
"""Launch files: always byte-compiled; built and checked only where launch_ros exists."""

import importlib.util
import py_compile

import pytest

LAUNCH_FILES = ('hand_kinematics.launch.py', 'demo.launch.py')


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_compiles(repo_root, tmp_path, name):
    py_compile.compile(str(repo_root / 'launch' / name), cfile=str(tmp_path / 'out.pyc'),
                       doraise=True)


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_arguments_have_descriptions(repo_root, name):
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    pytest.importorskip('ament_index_python')
    from launch.actions import DeclareLaunchArgument

    spec = importlib.util.spec_from_file_location(name.replace('.', '_'),
                                                  repo_root / 'launch' / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    arguments = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    assert arguments
    for argument in arguments:
        text = (argument.description or '').strip()
        assert text and text != 'no description given', argument.name
