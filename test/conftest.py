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
Test-session set-up shared by every test: a loopback-only ROS 2 environment.

The same settings as ``scripts/ros_env.sh`` are applied here at import time (before any test
module imports rclpy), so that running ``.venv/bin/python -m pytest test`` directly is as safe
as ``bash scripts/test.sh``:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and no static peers (always enforced);
* a Fast DDS profile that allows only 127.0.0.1 (``config/fastdds_loopback.xml``);
* a ``ROS_DOMAIN_ID`` of this test session (random in 1..100 unless already set);
* ``ROS_HOME`` / ``ROS_LOG_DIR`` in a temporary folder;
* ``XML_CATALOG_FILES`` pointing at the offline package.xml schema (``scripts/xmlcatalog``).
"""

import atexit
import os
from pathlib import Path
import random
import shutil
import subprocess
import sys
import tempfile

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent

# Folders that hold build outputs or third-party code, never linted or scanned.
EXCLUDED_DIRS = frozenset({
    '.venv', 'venv', 'build', 'install', 'log', '.git', '.pytest_cache', '__pycache__',
    'test-results',
})


def _apply_ros_environment():
    """Set the loopback-only ROS 2 environment variables (see the module docstring)."""
    env = os.environ
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_STATIC_PEERS'] = ''
    profile = str(REPO_ROOT / 'config' / 'fastdds_loopback.xml')
    # Fast DDS 3 reads FASTDDS_DEFAULT_PROFILES_FILE (FASTRTPS_... is deprecated: not set).
    env.setdefault('FASTDDS_DEFAULT_PROFILES_FILE', profile)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not env.get('ROS_DOMAIN_ID'):
        # Deliberately not seeded: each session must get a domain of its own.
        env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
    if not env.get('ROS_HOME'):
        ros_home = tempfile.mkdtemp(prefix='hand_kinematics-ros-')
        atexit.register(shutil.rmtree, ros_home, ignore_errors=True)
        env['ROS_HOME'] = ros_home
    env.setdefault('ROS_LOG_DIR', os.path.join(env['ROS_HOME'], 'log'))
    # In the plain-Python venv, the venv is the ament prefix (no distro sourced).
    if not env.get('AMENT_PREFIX_PATH') and (Path(sys.prefix) / 'share' / 'ament_index').is_dir():
        env['AMENT_PREFIX_PATH'] = sys.prefix
    env.setdefault('XML_CATALOG_FILES', str(REPO_ROOT / 'scripts' / 'xmlcatalog' / 'catalog.xml'))


_apply_ros_environment()

#: The ROS domain of this test session, fixed at import time.
SESSION_ROS_DOMAIN_ID = int(os.environ['ROS_DOMAIN_ID'])


def repo_files(suffixes, under=None):
    """
    Return the repository's source files ending in one of ``suffixes``, as sorted Paths.

    Files tracked by git (plus untracked, not ignored ones) when the tree is a git checkout,
    otherwise a walk of the tree that skips EXCLUDED_DIRS. ``under`` restricts the result to
    files below these top-level folders.
    """
    suffixes = tuple(suffixes)
    paths = None
    if (REPO_ROOT / '.git').exists() and shutil.which('git'):
        result = subprocess.run(
            ['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z'],
            cwd=REPO_ROOT, capture_output=True, check=False)
        if result.returncode == 0:
            paths = [REPO_ROOT / p for p in result.stdout.decode().split('\0') if p]
    if paths is None:
        paths = []
        for dirpath, dirnames, filenames in os.walk(REPO_ROOT):
            dirnames[:] = sorted(d for d in dirnames if d not in EXCLUDED_DIRS)
            paths.extend(Path(dirpath) / f for f in filenames)
    selected = []
    for path in paths:
        rel = path.relative_to(REPO_ROOT)
        if any(part in EXCLUDED_DIRS for part in rel.parts):
            continue
        if under is not None and rel.parts[0] not in under:
            continue
        if path.name.endswith(suffixes) and path.is_file():
            selected.append(path)
    return sorted(selected)


@pytest.fixture(scope='session')
def repo_root():
    """Return the repository (package) root."""
    return REPO_ROOT


@pytest.fixture(scope='session')
def ros_domain_id():
    """Return this session's ROS domain id."""
    return SESSION_ROS_DOMAIN_ID


@pytest.fixture
def ros_context():
    """Yield an initialised rclpy Context of its own (shut down afterwards)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)
