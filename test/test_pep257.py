# Copyright 2026 hand_kinematics contributors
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
