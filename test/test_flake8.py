# Copyright 2026 hand_kinematics contributors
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
