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
One job at a time off the executor thread, awaited by a coroutine service callback.

A service callback that must do seconds of work (an identification, fsync'd saves) starts it
with :meth:`BackgroundWorker.start` and ``await``s the returned ``rclpy.task.Future``. The
function runs in a daemon thread on copies of the data; when it ends, the thread sets the
Future and triggers a guard condition, which wakes the executor so that the awaiting
callback resumes at once, in the executor thread, where it installs the result. Meanwhile
the executor keeps running every other callback (marker frames, other service calls, which
see :attr:`BackgroundWorker.busy` and answer "busy").
"""

import threading
import time
from typing import Any, Callable, Optional

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.task import Future

__all__ = ['BackgroundWorker', 'Job']


class Job:
    """
    A job in progress.

    Parameters
    ----------
    what : str
        What it does, for "busy" answers and the diagnostics.

    """

    def __init__(self, what: str) -> None:
        self.what = what
        self.started = time.monotonic()
        self.future: Future = Future()

    def describe(self) -> str:
        """Return what the job does and how long it has run."""
        return f'{self.what}, started {time.monotonic() - self.started:.1f} s ago'


class BackgroundWorker:
    """
    Runs one function at a time in a worker thread (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its guard condition wakes the executor).
    callback_group : rclpy.callback_groups.CallbackGroup
        Group of the guard condition (the services' reentrant group).

    """

    def __init__(self, node: Node, callback_group: CallbackGroup) -> None:
        self._job: Optional[Job] = None
        # Triggered by the worker thread when a job ends: wakes the executor so that the
        # awaiting service callback resumes at once.
        self._wake = node.create_guard_condition(self.on_job_done,
                                                 callback_group=callback_group)

    @property
    def job(self) -> Optional[Job]:
        """Return the job in progress (None when idle)."""
        return self._job

    @property
    def busy(self) -> Optional[str]:
        """Return the "busy" answer while a job runs (None when idle)."""
        job = self._job
        if job is None:
            return None
        return f'busy: {job.describe()}; call again when it has answered'

    def start(self, what: str, function: Callable[..., Any], *args: Any,
              **kwargs: Any) -> Job:
        """
        Run ``function(*args, **kwargs)`` in a daemon thread; return its :class:`Job`.

        Call from the executor thread only, when not :attr:`busy`; the caller awaits
        ``job.future`` and then calls :meth:`finish`.

        Raises
        ------
        RuntimeError
            If a job is running already.

        """
        if self._job is not None:
            raise RuntimeError(self.busy)
        job = Job(what)
        wake = self._wake

        def work():
            try:
                job.future.set_result(function(*args, **kwargs))
            except BaseException as exc:  # noqa: B902 - handed to the awaiting callback
                job.future.set_exception(exc)
            try:
                wake.trigger()
            except Exception:  # noqa: BLE001 - the node was destroyed meanwhile
                pass

        self._job = job
        threading.Thread(target=work, name=f'hand_kinematics: {what}', daemon=True).start()
        return job

    def finish(self, job: Job) -> None:
        """Mark ``job`` as done (the worker is free again)."""
        if self._job is job:
            self._job = None

    def on_job_done(self) -> None:
        """Wake-up from the worker thread: the awaiting service callback resumes."""
