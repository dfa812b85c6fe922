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
"""Docstring style (ament_pep257) on all Python files of the package."""

from ament_pep257.main import main
import pytest

EXCLUDES = ['build', 'install', 'log', 'test-results']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(repo_root, monkeypatch):
    monkeypatch.chdir(repo_root)
    rc = main(argv=['.', 'test', '--exclude', *EXCLUDES])
    assert rc == 0, 'Found code style errors / warnings'
