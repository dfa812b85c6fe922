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
The one ``main()`` of the package's nodes, in the shape of the rclpy examples.

Every node module ends with ``def main(args=None): return run_node(TheNode, args)``;
:func:`run_node` is the examples' body: ``rclpy.init``, make the node, spin it until
stopped, ``except (KeyboardInterrupt, ExternalShutdownException): pass``, destroy the node,
shut down.

One thing differs, on purpose: how a stop is requested. rclpy's own SIGINT/SIGTERM handlers
shut the context down from the signal handler at once, even while a callback runs; that
callback's next ``publish`` then raises ``RCLError`` (publisher's context is invalid), and
the Python SIGINT handler raises ``KeyboardInterrupt`` anywhere, also inside ``finally``.
Under a marker stream the node is nearly always in a callback, so that happened in most
stops (issue 11). Here rclpy is initialised without its signal handlers; SIGINT and SIGTERM
only set a flag (:class:`StopRequest`) that the spin loop checks every :data:`STOP_POLL` s,
between callbacks, so the node is destroyed and the context shut down
after the last callback has returned: no traceback, exit code 0. Further signals, while
stopping and until the process ends, are ignored (after the node is destroyed, with
``SIG_IGN``: Python's finalisation would put back the default action, termination). A
configuration error raised while making the node (one of ``fatal_errors``) is logged as
FATAL with its reason: exit code 1.
"""

import signal
import threading
from types import FrameType
from typing import Callable, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

__all__ = ['events_executor', 'FATAL_ERRORS', 'STOP_POLL', 'StopRequest', 'run_node']

#: Longest wait of one spin step (s): the most a stop request waits for the loop to see it.
STOP_POLL = 0.1
#: Exceptions of a node's constructor that mean "bad configuration" (exit code 1).
FATAL_ERRORS: Tuple[Type[BaseException], ...] = (ParameterException, ValueError)
#: The signals that stop a node.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """
    SIGINT / SIGTERM handlers that only record that a stop was asked for.

    Installed on construction (from the main thread only, as Python requires).
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal_name: Optional[str] = None
        self.install()

    def on_signal(self, signum: int, frame: Optional[FrameType]) -> None:
        """Record the first stop signal; ignore the others."""
        if not self._event.is_set():
            self.signal_name = signal.Signals(signum).name
            self._event.set()

    @property
    def requested(self) -> bool:
        """Return True once a stop signal has arrived."""
        return self._event.is_set()

    def install(self) -> None:
        """Install the handlers of this request."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, self.on_signal)

    @staticmethod
    def ignore() -> None:
        """Ignore the stop signals from now on (the node is stopped)."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def events_executor() -> Executor:
    """
    Return rclpy's EventsExecutor, or a SingleThreadedExecutor where rclpy has none.

    The ``hand_kinematics_node``'s executor (docs/node.md, "Rates and latency"): at 1 kHz of
    MarkerArrays it costs a fraction of the SingleThreadedExecutor's time per message (the
    wait set is not rebuilt in Python for every callback). It is
    ``rclpy.experimental.EventsExecutor`` in rclpy 9 (Kilted); it does not take guard
    conditions, so the node uses none (``worker.BackgroundWorker`` wakes the executor with a
    Future's done callback instead).
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # an rclpy without it (before Kilted)
        return SingleThreadedExecutor()
    return EventsExecutor()


def run_node(make_node: Callable[[], Node], args: Optional[Sequence[str]] = None,
             make_executor: Callable[[], Executor] = SingleThreadedExecutor,
             fatal_errors: Tuple[Type[BaseException], ...] = FATAL_ERRORS) -> int:
    """
    Run one node until SIGINT or SIGTERM (or an external shutdown); return the exit code.

    Parameters
    ----------
    make_node : callable
        Returns the node (e.g. the node class itself); called after ``rclpy.init``.
    args : sequence of str, optional
        Command-line arguments for ``rclpy.init`` (``--ros-args ...``); default ``sys.argv``.
    make_executor : callable
        Returns the executor that spins the node.
    fatal_errors : tuple of exception types
        Errors of ``make_node`` that are configuration errors: logged, exit code 1.

    Returns
    -------
    int
        0 after a stop, 1 after a configuration error.

    """
    stop = StopRequest()
    code = 0
    node = None
    executor = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = make_node()
        except fatal_errors as exc:
            rclpy.logging.get_logger('hand_kinematics').fatal(
                f'{getattr(make_node, "__name__", "node")}: {exc}')
            return 1
        executor = make_executor()
        executor.add_node(node)
        # The executor runs callbacks in its own loop for STOP_POLL s at a time: Python's
        # loop is re-entered ten times a second, not after every callback (at 1 kHz of
        # markers that lowered the p99 latency, docs/node.md "Rates and latency").
        never = Future()
        while not stop.requested and rclpy.ok():
            executor.spin_until_future_complete(never, timeout_sec=STOP_POLL)
        if stop.requested:
            node.get_logger().info(f'{stop.signal_name}: stopping')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        _shutdown()
        # A late signal (ros2 launch repeats SIGINT) must not kill the process or raise
        # KeyboardInterrupt while the interpreter exits: Python's finalisation resets a
        # Python-level handler to the default (terminate), so the signals are ignored now.
        stop.ignore()
    return code


def _shutdown() -> None:
    """Shut the default context down, leaving the signal handlers alone where rclpy can."""
    try:
        rclpy.try_shutdown(uninstall_handlers=False)
    except TypeError:  # an rclpy without that argument
        rclpy.try_shutdown()
