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
Atomic file writes: the one place every file this package writes goes through.

A temporary file is written in the target's folder, flushed to disk, then renamed over the
target, so a crash or a full disk while writing leaves any previous file intact.
"""

import os
import tempfile


def atomic_write_text(path, text, make_dirs=False):
    """
    Write ``text`` to ``path`` atomically (temporary file in the same folder + rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    text : str
        The whole file content, written as UTF-8 with no newline translation.
    make_dirs : bool
        Create the target's folder if it does not exist (otherwise that is an error).

    Raises
    ------
    FileNotFoundError
        If the target folder does not exist and ``make_dirs`` is False.
    OSError
        If writing fails (the previous file, if any, is left as it was).

    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if make_dirs:
        os.makedirs(folder, exist_ok=True)
    elif not os.path.isdir(folder):
        raise FileNotFoundError(f'output folder does not exist: {folder}')
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', suffix='.tmp',
                               dir=folder)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8', newline='') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
