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
Progress bars of the offline tool (tqdm), on stderr, and only when stderr is a terminal.

A long run (a big trial in ``process``, an identification, a folder of trials) shows a bar;
when stderr is not a terminal (a pipe, a log file, CI, the tests' captured output) nothing
at all is printed, so logs hold the tool's report and nothing else. The bar is removed when
it finishes (``leave=False``): the report that follows is what stays on screen.

tqdm's monitor thread is turned off (``tqdm.monitor_interval = 0``): ``process`` forks
worker processes, and a process that forks should hold no thread it did not need.
"""

import contextlib
import sys
import threading
from typing import Iterator, Optional, TextIO

from tqdm import tqdm

tqdm.monitor_interval = 0

#: Least time between two redraws of a bar (s).
MIN_INTERVAL = 0.2


def is_terminal(stream: Optional[TextIO] = None) -> bool:
    """Return True if ``stream`` (default ``sys.stderr``) is an interactive terminal."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, 'isatty', None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except (ValueError, OSError):  # a closed stream
        return False


def progress_bar(total: Optional[int] = None, desc: str = '', unit: str = 'frame',
                 enabled: Optional[bool] = None) -> tqdm:
    """
    Return a tqdm bar on stderr: shown only when stderr is a terminal.

    Parameters
    ----------
    total : int, optional
        Steps in all (None: a counter without a bar).
    desc : str
        What is being done.
    unit : str
        What one step is.
    enabled : bool, optional
        False: never shown (e.g. in worker processes); None: shown on a terminal only.

    Returns
    -------
    tqdm
        Use ``update(n)``, ``set_description(text)`` and ``close()`` (or ``with``); a
        disabled bar accepts the same calls and prints nothing.

    """
    stream = sys.stderr
    show = is_terminal(stream) if enabled is None else (enabled and is_terminal(stream))
    return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not show,
                leave=False, mininterval=MIN_INTERVAL, dynamic_ncols=True)


@contextlib.contextmanager
def ticking(bar: tqdm, period: float = 0.5) -> Iterator[tqdm]:
    """
    Redraw ``bar`` every ``period`` seconds while the block runs (its clock keeps moving).

    For one long step with no progress of its own to report (an identification): the bar's
    elapsed time shows that the tool is working. Does nothing for a disabled bar.
    """
    if bar.disable:
        yield bar
        return
    stop = threading.Event()

    def tick():
        while not stop.wait(period):
            bar.refresh()

    thread = threading.Thread(target=tick, name='progress-tick', daemon=True)
    thread.start()
    try:
        yield bar
    finally:
        stop.set()
        thread.join()


__all__ = ['is_terminal', 'MIN_INTERVAL', 'progress_bar', 'ticking']
