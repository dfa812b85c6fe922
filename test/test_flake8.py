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
"""flake8 (ament_flake8's ROS 2 configuration: 99 columns, single quotes, ...) on all code."""

from ament_flake8.main import main_with_errors
import pytest

# Build outputs; folders starting with '.' or '_' (e.g. .venv) are skipped by ament_flake8.
EXCLUDES = ['build', 'install', 'log', 'test-results']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)
    rc, errors = main_with_errors(argv=['.', '--exclude', *EXCLUDES])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + '\n'.join(errors)
