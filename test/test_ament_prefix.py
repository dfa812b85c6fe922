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
The venv is an ament prefix for hand_kinematics, laid out as colcon installs it.

``scripts/ament_prefix.py`` (run by ``scripts/setup_venv.sh``) is checked on a prefix of the
test's own, and the venv running the tests is checked the way the distro tools use it,
without them: ``ament_index_python`` finds the share folder; ros2launch's search (an
``os.walk`` of the share folder, which does not enter folder links) finds every launch file;
ros2run's and launch_ros' search (``<prefix>/lib/<package>/<executable>``) finds every
executable, and one of them runs.
"""

import filecmp
import os
from pathlib import Path
import subprocess
import sys

from conftest import REPO_ROOT
import pytest

SCRIPT = REPO_ROOT / 'scripts' / 'ament_prefix.py'
PACKAGE = 'hand_kinematics'
EXECUTABLES = ('hand_kinematics_node', 'hand_kinematics_tool', 'hand_retargeting_node',
               'mocap_simulator')
LAUNCH_FILES = sorted(p.name for p in (REPO_ROOT / 'launch').glob('*.launch.py'))


def expected_share_files():
    """Return the repository files that belong in share/hand_kinematics (relative paths)."""
    files = [Path('package.xml')]
    for folder in ('launch', 'config', 'urdf'):
        files += sorted(p.relative_to(REPO_ROOT) for p in (REPO_ROOT / folder).rglob('*')
                        if p.is_file() and '__pycache__' not in p.parts)
    return files


def lay_out(prefix):
    """Run scripts/ament_prefix.py into ``prefix``; return the files it reports."""
    result = subprocess.run([sys.executable, str(SCRIPT), str(prefix), '--python',
                             sys.executable], capture_output=True, text=True, timeout=60,
                            check=False)
    assert result.returncode == 0, result.stderr
    return set(result.stdout.split())


def assert_share_files_current(prefix):
    """Assert every share file of ``prefix`` has the repository file's content."""
    share = prefix / 'share' / PACKAGE
    stale = [str(rel) for rel in expected_share_files()
             if not filecmp.cmp(share / rel, REPO_ROOT / rel, shallow=False)]
    assert not stale, (f'{share}: {stale} differ from the repository (edited since the '
                       'set-up): re-run bash scripts/setup_venv.sh')


def assert_prefix_layout(prefix):
    """Assert the colcon-like layout of hand_kinematics in ``prefix`` (real files only)."""
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file() and not marker.is_symlink()
    share = prefix / 'share' / PACKAGE
    for rel in expected_share_files():
        path = share / rel
        assert path.is_file() and not path.is_symlink(), path
    links = [p for p in share.rglob('*') if p.is_symlink()]
    assert links == [], links
    assert not share.is_symlink()
    # ros2launch: an os.walk of the share folder (no followlinks) finds every launch file.
    walked = {name for _, _, files in os.walk(share) for name in files}
    assert set(LAUNCH_FILES) <= walked
    # ros2run / launch_ros: <prefix>/lib/<package>/<executable>, executable.
    lib = prefix / 'lib' / PACKAGE
    for name in EXECUTABLES:
        path = lib / name
        assert path.is_file() and not path.is_symlink() and os.access(path, os.X_OK), path


def test_layout_in_a_fresh_prefix(tmp_path):
    written = lay_out(tmp_path)
    assert_prefix_layout(tmp_path)
    assert_share_files_current(tmp_path)
    assert f'lib/{PACKAGE}/hand_kinematics_node' in written
    assert f'share/{PACKAGE}/launch/teleop.launch.py' in written
    script = (tmp_path / 'lib' / PACKAGE / 'hand_kinematics_node').read_text()
    assert script.startswith(f'#!{sys.executable}\n')
    assert 'from hand_kinematics.ros.node import main' in script


def test_layout_is_idempotent_and_drops_stale_files(tmp_path):
    lay_out(tmp_path)
    stale = tmp_path / 'share' / PACKAGE / 'launch' / 'removed.launch.py'
    stale.write_text('# a launch file since removed from the repository\n')
    (tmp_path / 'lib' / PACKAGE / 'removed_executable').write_text('')
    other = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'other_pkg'
    other.write_text('')
    lay_out(tmp_path)
    assert_prefix_layout(tmp_path)
    assert not stale.exists()
    assert not (tmp_path / 'lib' / PACKAGE / 'removed_executable').exists()
    assert other.exists()  # other packages in the prefix are left alone


def test_layout_replaces_the_old_folder_links_without_following_them(tmp_path):
    """An older set-up linked share/hand_kinematics/<folder> to the repo: never followed."""
    prefix = tmp_path / 'prefix'
    target = tmp_path / 'repo_launch_copy'
    target.mkdir()
    (target / 'keep.launch.py').write_text('# must survive\n')
    share = prefix / 'share' / PACKAGE
    share.mkdir(parents=True)
    (share / 'launch').symlink_to(target, target_is_directory=True)
    (share / 'package.xml').symlink_to(REPO_ROOT / 'package.xml')
    lay_out(prefix)
    assert_prefix_layout(prefix)
    assert (target / 'keep.launch.py').read_text() == '# must survive\n'
    assert (REPO_ROOT / 'package.xml').is_file()


def _installed_prefix():
    """Return the ament prefix hand_kinematics is installed in (ament_index_python)."""
    from ament_index_python.packages import get_package_prefix
    return Path(get_package_prefix(PACKAGE))


#: The tests of the venv's own prefix apply where the venv running them is that prefix (the
#: plain-Python venv); in a colcon workspace the package lives in its install/ instead.
in_venv_prefix = pytest.mark.skipif(
    _installed_prefix().resolve() != Path(sys.prefix).resolve(),
    reason='hand_kinematics is installed in a colcon workspace, not in this venv')


@in_venv_prefix
def test_venv_is_an_ament_prefix_for_hand_kinematics():
    from ament_index_python.packages import get_package_share_directory, get_resources

    prefix = _installed_prefix()
    assert_prefix_layout(prefix)
    assert Path(get_package_share_directory(PACKAGE)) == prefix / 'share' / PACKAGE
    assert PACKAGE in get_resources('packages')
    for name in LAUNCH_FILES:
        assert (Path(get_package_share_directory(PACKAGE)) / 'launch' / name).is_file()


@in_venv_prefix
def test_venv_share_files_are_current():
    """The venv's copies match the repository (scripts/test.sh refreshes them first)."""
    assert_share_files_current(_installed_prefix())


@in_venv_prefix
def test_venv_executable_runs():
    prefix = _installed_prefix()
    tool = prefix / 'lib' / PACKAGE / 'hand_kinematics_tool'
    result = subprocess.run([str(tool), '--help'], capture_output=True, text=True, timeout=60,
                            cwd=str(prefix), check=False)
    assert result.returncode == 0, result.stderr
    assert 'usage: hand_kinematics_tool' in result.stdout
