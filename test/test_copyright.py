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
"""Copyright and licence headers: ament_copyright where it exists, and a project check."""

import re

from conftest import repo_files, REPO_ROOT
import pytest

# Folders whose .py / .sh files must carry the header, and files without a suffix.
HEADER_FOLDERS = ('hand_kinematics', 'test', 'scripts', 'launch', 'benchmarks')
EXTRA_FILES = ('.ci/run', 'setup.py')
HEADER_LINES = 25
COPYRIGHT_RE = re.compile(r'Copyright (\(c\) )?\d{4}(-\d{4})? \S')
SPDX_LINE = 'SPDX-License-Identifier: Apache-2.0'
#: The first line of the Apache-2.0 file header that ament_copyright recognises.
APACHE_HEADER = 'Licensed under the Apache License, Version 2.0 (the "License");'


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright(monkeypatch):
    # ament_copyright is not on PyPI; it runs where a ROS 2 distro provides it.
    ament_copyright_main = pytest.importorskip(
        'ament_copyright.main', reason='ament_copyright is not installed (no ROS 2 distro)')
    monkeypatch.chdir(REPO_ROOT)
    rc = ament_copyright_main.main(argv=['.', 'test'])
    assert rc == 0, 'Found errors'


def header_files():
    """Return the files that must carry a copyright and SPDX licence header."""
    files = repo_files(('.py', '.sh'), under=HEADER_FOLDERS)
    files += [REPO_ROOT / f for f in EXTRA_FILES if (REPO_ROOT / f).is_file()]
    return sorted(set(files))


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright_and_spdx_headers():
    files = header_files()
    assert files, 'no source files found: the file discovery is broken'
    missing = []
    for path in files:
        with open(path, encoding='utf-8') as f:
            head = [next(f, '') for _ in range(HEADER_LINES)]
        text = ''.join(head)
        problems = []
        if not COPYRIGHT_RE.search(text):
            problems.append('no "Copyright YYYY <holder>" line')
        if SPDX_LINE not in text:
            problems.append('no "%s" line' % SPDX_LINE)
        if APACHE_HEADER not in text:
            problems.append('no Apache-2.0 header (as ament_copyright expects)')
        if problems:
            missing.append('%s: %s' % (path.relative_to(REPO_ROOT), ', '.join(problems)))
    assert not missing, (
        'Files without a copyright / licence header in their first %d lines:\n  ' % HEADER_LINES
        + '\n  '.join(missing))
