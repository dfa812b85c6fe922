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
Atomic writes (issue 11, defect 6): no orphans after kill -9, umask modes, target errors.

The kill tests kill real subprocesses with SIGKILL: once exactly between the write and the
rename, and several times at random moments while large files are being saved.
"""

import errno
import os
from pathlib import Path
import signal
import stat
import subprocess
import sys
import textwrap
import time

from hand_kinematics.io import atomic
from hand_kinematics.io.atomic import atomic_target, atomic_write_text, remove_stale_temps
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _python(code, **kwargs):
    """Start ``code`` in a fresh interpreter that imports this checkout."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    return subprocess.Popen([sys.executable, '-c', textwrap.dedent(code)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kwargs)


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask():
    """Set the process umask for one test; restore it afterwards."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda value: os.umask(value)
    os.umask(old)


def test_new_files_follow_the_umask(tmp_path, umask):
    for mask, expected in ((0o027, 0o640), (0o002, 0o664), (0o022, 0o644)):
        path = tmp_path / f'new_{mask:o}.yaml'
        umask(mask)
        atomic_write_text(path, 'a: 1\n')
        assert _mode(path) == expected, oct(_mode(path))
        with atomic_target(tmp_path / f'target_{mask:o}.bin') as tmp:
            Path(tmp).write_bytes(b'x')
        assert _mode(tmp_path / f'target_{mask:o}.bin') == expected


def test_an_existing_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    path = tmp_path / 'cal.yaml'
    path.write_text('old\n')
    os.chmod(path, 0o600)
    atomic_write_text(path, 'new\n')
    assert path.read_text() == 'new\n' and _mode(path) == 0o600
    os.chmod(path, 0o664)
    atomic_write_text(path, 'newer\n')
    assert _mode(path) == 0o664


def test_c3d_files_follow_the_umask(tmp_path, umask):
    pytest.importorskip('ezc3d', reason='ezc3d is not installed')
    import numpy as np

    from hand_kinematics.io.c3d import read_c3d, write_c3d
    from hand_kinematics.model.names import LANDMARKS
    umask(0o007)
    path = tmp_path / 'trial.c3d'
    markers = np.random.default_rng(0).uniform(-0.1, 0.1, (3, len(LANDMARKS), 3))
    write_c3d(path, [0.0, 0.01, 0.02], markers)
    assert _mode(path) == 0o660
    assert os.listdir(tmp_path) == ['trial.c3d']
    np.testing.assert_allclose(read_c3d(path)[1], markers, atol=1e-6)


def test_kill_9_between_write_and_rename_leaves_no_orphan(tmp_path):
    """A process killed after writing its temporary file: the next save removes it."""
    path = tmp_path / 'cal.yaml'
    path.write_text('old\n')
    proc = _python(f"""
        import os, signal
        from hand_kinematics.io import atomic
        def crash(*args):
            os.kill(os.getpid(), signal.SIGKILL)   # between the write and the rename
        atomic.os.replace = crash
        atomic.atomic_write_text({str(path)!r}, 'new\\n')
        """)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    orphans = [n for n in os.listdir(tmp_path) if n != 'cal.yaml']
    assert len(orphans) == 1 and orphans[0].startswith(f'.cal.yaml.{proc.pid}.')
    assert orphans[0].endswith('.tmp')
    assert (tmp_path / orphans[0]).read_text() == 'new\n'   # the write was complete
    assert path.read_text() == 'old\n'                        # the target untouched
    atomic_write_text(path, 'newer\n')
    assert os.listdir(tmp_path) == ['cal.yaml'] and path.read_text() == 'newer\n'


def test_kill_9_at_random_moments_while_saving(tmp_path):
    """Real kills mid-save: the target is always one whole version, no temp survives."""
    path = tmp_path / 'big.csv'
    size = 4_000_000
    atomic_write_text(path, 'v' * size)
    orphaned = 0
    for attempt in range(30):
        if attempt >= 5 and orphaned >= 2:
            break
        proc = _python(f"""
            from hand_kinematics.io.atomic import atomic_write_text
            print('ready', flush=True)
            for k in range(1000):
                atomic_write_text({str(path)!r}, 'abcdefghij'[k % 10] * {size})
            """)
        assert proc.stdout.readline().strip() == b'ready'
        time.sleep(0.05 + 0.07 * (attempt % 5))
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        assert proc.returncode == -signal.SIGKILL
        text = path.read_text()
        assert len(text) == size and len(set(text)) == 1    # never a partial file
        temps = [n for n in os.listdir(tmp_path) if n != 'big.csv']
        assert all(n.startswith(f'.big.csv.{proc.pid}.') for n in temps), temps
        orphaned += len(temps)                   # at most one: the older ones were removed
        assert len(temps) <= 1
    assert orphaned, 'no kill landed inside a save: the test did not test anything'
    atomic_write_text(path, 'done')
    assert os.listdir(tmp_path) == ['big.csv'] and path.read_text() == 'done'


def test_which_temporary_files_are_stale(tmp_path):
    target = tmp_path / 'cal.yaml'
    target.write_text('x')
    live = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])
    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    try:
        names = {
            'live': f'.cal.yaml.{live.pid}.0123abcd.tmp',          # a save in progress
            'mine': f'.cal.yaml.{os.getpid()}.0123abcd.tmp',       # another thread's
            'dead': f'.cal.yaml.{gone.pid}.0123abcd.tmp',          # its writer was killed
            'dead_c3d': f'.cal.yaml.{gone.pid}.0123abcd.tmp.c3d',
            'old_live': f'.cal.yaml.{live.pid}.4567abcd.tmp',       # older than STALE_SECONDS
            'other_target': f'.other.yaml.{gone.pid}.0123abcd.tmp',
            'not_a_temp': '.cal.yaml.bak',
            'user_file': f'cal.yaml.{gone.pid}.0123abcd.tmp',
        }
        for name in names.values():
            (tmp_path / name).write_text('partial')
        old = time.time() - atomic.STALE_SECONDS - 10
        os.utime(tmp_path / names['old_live'], (old, old))
        assert remove_stale_temps(target) == 3
        left = set(os.listdir(tmp_path))
        assert left == {'cal.yaml'} | {names[k] for k in (
            'live', 'mine', 'other_target', 'not_a_temp', 'user_file')}
    finally:
        live.kill()
        live.wait()


def test_a_failed_save_names_the_target(tmp_path, monkeypatch):
    # A real failure: the target is a folder.
    folder_target = tmp_path / 'result.csv'
    folder_target.mkdir()
    with pytest.raises(IsADirectoryError) as err:
        atomic_write_text(folder_target, 'x')
    assert err.value.filename == str(folder_target) and err.value.filename2 is None
    assert '.tmp' not in str(err.value) and str(folder_target) in str(err.value)
    assert os.listdir(tmp_path) == ['result.csv']
    # A full disk while flushing, and a refused rename: same class and errno, the target.
    path = tmp_path / 'cal.yaml'
    path.write_text('old\n')

    def full(fd):
        raise OSError(errno.ENOSPC, 'No space left on device')
    with monkeypatch.context() as patch:
        patch.setattr(atomic.os, 'fsync', full)
        with pytest.raises(OSError) as err:
            atomic_write_text(path, 'new\n')
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(path)

    def refused(src, dst):
        raise PermissionError(errno.EACCES, 'Permission denied', src, dst)
    with monkeypatch.context() as patch:
        patch.setattr(atomic.os, 'replace', refused)
        with pytest.raises(PermissionError) as err:
            atomic_write_text(path, 'new\n')
        assert err.value.filename == str(path) and '.tmp' not in str(err.value)
        with pytest.raises(PermissionError) as err:
            with atomic_target(path, suffix='.c3d') as tmp:
                Path(tmp).write_text('new\n')
        assert err.value.filename == str(path)
    assert path.read_text() == 'old\n' and sorted(os.listdir(tmp_path)) == [
        'cal.yaml', 'result.csv']
    # A writer's own exception propagates unchanged, and its temporary file goes.
    with pytest.raises(RuntimeError, match='writer failed'):
        with atomic_target(path):
            raise RuntimeError('writer failed')
    assert sorted(os.listdir(tmp_path)) == ['cal.yaml', 'result.csv']


@pytest.mark.skipif(os.name != 'posix' or os.geteuid() == 0,
                    reason='root writes into read-only folders')
def test_a_read_only_folder_names_the_target(tmp_path):
    folder = tmp_path / 'ro'
    folder.mkdir()
    os.chmod(folder, 0o500)
    try:
        with pytest.raises(PermissionError) as err:
            atomic_write_text(folder / 'cal.yaml', 'x')
        assert err.value.filename == str(folder / 'cal.yaml')
    finally:
        os.chmod(folder, 0o700)


def test_the_tool_reports_the_target(tmp_path, capsys):
    from hand_kinematics.tools.cli import main
    target = tmp_path / 'd2.csv'
    target.mkdir()
    status = main(['simulate', '--task', 'S1', '--duration', '0.1', '--output', str(target)])
    err = capsys.readouterr().err
    assert status == 2 and str(target) in err and '.tmp' not in err, err
