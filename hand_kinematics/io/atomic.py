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

A temporary file is written in the target's folder, flushed to disk (``fsync``), then
renamed over the target, and the folder is flushed, so a crash or a full disk while writing
leaves any previous file intact.

- **Temporary names** are recognisable: ``.<target name>.<pid>.<random>.tmp`` (plus a
  suffix some writers need, e.g. ``.c3d``), in the target's folder.
- **No orphans.** A process killed between writing and renaming (``kill -9``, a power cut)
  cannot remove its temporary file; the next save of the same target does
  (``remove_stale_temps``): a temporary file of that target is stale when the process that
  wrote it no longer runs, or when it is older than ``STALE_SECONDS`` (a reused pid, another
  host). A save in progress in another live process, or in another thread of this one, is
  left alone.
- **Permissions** are those of any new file: ``0o666`` less the umask, and the previous
  file's mode when the target already exists (as when a file is overwritten in place), not
  ``tempfile.mkstemp``'s 0600.
- **Errors name the target.** A failed save raises the ``OSError`` of the failure (same
  errno and class) with ``filename`` the target, never the temporary file, which is removed.
"""

import contextlib
import errno as errno_codes
import os
import re
import secrets
import stat
import time
from typing import Iterator, Optional, Tuple

#: A temporary file whose writer still runs is stale anyway after this long (s).
STALE_SECONDS = 3600.0

#: The end of every temporary file name (before any writer's suffix).
TEMP_MARK = '.tmp'

_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, 'O_CLOEXEC', 0)


def _temp_pattern(basename: str) -> 're.Pattern':
    """Return the pattern of the temporary names of target ``basename`` (pid in group 1)."""
    return re.compile(r'\.' + re.escape(basename) + r'\.(\d+)\.[0-9a-f]+'
                      + re.escape(TEMP_MARK) + r'(\.[A-Za-z0-9]+)?')


def _pid_running(pid: int) -> bool:
    """Return True if process ``pid`` exists on this host (always True off POSIX)."""
    if os.name != 'posix':  # pragma: no cover - os.kill(pid, 0) would terminate it on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except OSError:
        return True
    return True


def remove_stale_temps(path) -> int:
    """
    Remove the stale temporary files of target ``path`` (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The target file (not a temporary name).

    Returns
    -------
    int
        How many were removed.

    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    pattern = _temp_pattern(os.path.basename(path))
    try:
        names = os.listdir(folder)
    except OSError:
        return 0
    removed = 0
    now = time.time()
    for name in names:
        match = pattern.fullmatch(name)
        if match is None:
            continue
        pid = int(match.group(1))
        full = os.path.join(folder, name)
        try:
            age = now - os.lstat(full).st_mtime
        except OSError:
            continue
        if pid == os.getpid() and age < STALE_SECONDS:
            continue  # another thread of this process may be writing it
        if pid != os.getpid() and age < STALE_SECONDS and _pid_running(pid):
            continue
        try:
            os.unlink(full)
            removed += 1
        except OSError:
            pass  # removed by another process meanwhile, or not ours to remove
    return removed


def _prepare(path, make_dirs: bool) -> Tuple[str, str, Optional[int]]:
    """Check the target's folder; return (path, folder, mode to give the new file or None)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if make_dirs:
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as exc:
            raise _naming(exc, path) from None
    elif not os.path.isdir(folder):
        raise FileNotFoundError(f'output folder does not exist: {folder}')
    try:
        info = os.stat(path)
        mode = stat.S_IMODE(info.st_mode) if stat.S_ISREG(info.st_mode) else None
    except OSError:
        mode = None
    remove_stale_temps(path)
    return path, folder, mode


def _create_temp(path: str, folder: str, suffix: str) -> Tuple[int, str]:
    """Create a new temporary file for ``path`` (mode 0o666 less the umask); return fd, name."""
    base = f'.{os.path.basename(path)}.{os.getpid()}.'
    for _ in range(100):
        tmp = os.path.join(folder, f'{base}{secrets.token_hex(4)}{TEMP_MARK}{suffix}')
        try:
            return os.open(tmp, _CREATE_FLAGS, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno_codes.EEXIST, 'no free temporary name', path)  # pragma: no cover


def _naming(exc: OSError, path: str) -> OSError:
    """Return ``exc`` as an OSError of the same class and errno whose filename is ``path``."""
    if exc.errno is None:
        return OSError(f'{path}: {exc}')
    return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), path)


def _fsync_folder(folder: str) -> None:
    """Flush a folder's entries (the rename) to disk; best effort (not every OS can)."""
    flags = os.O_RDONLY | getattr(os, 'O_DIRECTORY', 0)
    try:
        fd = os.open(folder, flags)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


def _commit(tmp: str, path: str, folder: str, mode: Optional[int]) -> None:
    """Give the temporary file its mode, rename it over the target, flush the folder."""
    if mode is not None:
        os.chmod(tmp, mode)
    os.replace(tmp, path)
    _fsync_folder(folder)


def _discard(tmp: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_target(path, make_dirs: bool = False, suffix: str = '') -> Iterator[str]:
    """
    Yield a temporary file name to write in full; on success it replaces ``path``.

    For writers that take a file name (e.g. ezc3d). The temporary file exists, empty, when
    the name is yielded; the writer overwrites it. On leaving the block normally the file is
    flushed to disk and renamed over ``path``; on an exception it is removed and the
    exception propagates (an ``OSError`` renamed to the target, see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    make_dirs : bool
        Create the target's folder if it does not exist (otherwise that is an error).
    suffix : str
        Ending of the temporary name after ``.tmp`` (e.g. ``'.c3d'`` for a writer that wants
        it).

    Raises
    ------
    FileNotFoundError
        If the target folder does not exist and ``make_dirs`` is False.
    OSError
        If writing fails (the previous file, if any, is left as it was).

    """
    path, folder, mode = _prepare(path, make_dirs)
    try:
        fd, tmp = _create_temp(path, folder, suffix)
    except OSError as exc:
        raise _naming(exc, path) from None
    os.close(fd)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, path, folder, mode)
    except OSError as exc:
        _discard(tmp)
        raise _naming(exc, path) from exc
    except BaseException:
        _discard(tmp)
        raise


def atomic_write_text(path, text: str, make_dirs: bool = False) -> None:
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
        If writing fails (the previous file, if any, is left as it was); its ``filename``
        is ``path``.

    """
    path, folder, mode = _prepare(path, make_dirs)
    data = text.encode('utf-8')
    try:
        fd, tmp = _create_temp(path, folder, '')
    except OSError as exc:
        raise _naming(exc, path) from None
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, path, folder, mode)
    except OSError as exc:
        _discard(tmp)
        raise _naming(exc, path) from exc
    except BaseException:
        _discard(tmp)
        raise


__all__ = ['STALE_SECONDS', 'TEMP_MARK', 'atomic_target', 'atomic_write_text',
           'remove_stale_temps']
