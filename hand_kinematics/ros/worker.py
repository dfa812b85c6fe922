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
Future. The Future belongs to the node's executor and has a done callback, so setting it
hands that callback to the executor (``Executor.create_task``, which wakes the executor's
wait): the awaiting callback resumes at once, in the executor thread, where it installs the
result. This works with every rclpy executor, also ``rclpy.experimental.EventsExecutor``,
which the node uses and which refuses guard conditions (a guard condition was the wake-up
before). Meanwhile the executor keeps running every other callback (marker frames, other
service calls, which see :attr:`BackgroundWorker.busy` and answer "busy").
"""

import threading
import time
from typing import Any, Callable, Optional

from rclpy.callback_groups import CallbackGroup
from rclpy.executors import Executor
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
    executor : rclpy.executors.Executor, optional
        The executor that runs the Future's done callbacks (the node's).

    """

    def __init__(self, what: str, executor: Optional[Executor] = None) -> None:
        self.what = what
        self.started = time.monotonic()
        self.future: Future = Future(executor=executor)

    def describe(self) -> str:
        """Return what the job does and how long it has run."""
        return f'{self.what}, started {time.monotonic() - self.started:.1f} s ago'


class BackgroundWorker:
    """
    Runs one function at a time in a worker thread (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its executor is woken when a job ends).
    callback_group : rclpy.callback_groups.CallbackGroup, optional
        Kept for the callers' sake (the services' reentrant group); nothing is created in it.

    """

    def __init__(self, node: Node, callback_group: Optional[CallbackGroup] = None) -> None:
        self._node = node
        self._job: Optional[Job] = None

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
        job = Job(what, self._node.executor)
        # Setting the Future from the worker thread hands this callback to the executor
        # (create_task), which wakes it: the awaiting service callback resumes at once.
        job.future.add_done_callback(self.on_job_done)

        def work():
            try:
                job.future.set_result(function(*args, **kwargs))
            except BaseException as exc:  # noqa: B902 - handed to the awaiting callback
                job.future.set_exception(exc)

        self._job = job
        threading.Thread(target=work, name=f'hand_kinematics: {what}', daemon=True).start()
        return job

    def finish(self, job: Job) -> None:
        """Mark ``job`` as done (the worker is free again)."""
        if self._job is job:
            self._job = None

    def on_job_done(self, future: Future) -> None:
        """Run by the executor when a job's Future is set: the awaiting callback resumes."""
