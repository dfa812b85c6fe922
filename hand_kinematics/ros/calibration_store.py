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
Where the node's calibration lives: the file, the URDF next to it, robot_description.

* :meth:`CalibrationStore.load` reads the file at start;
* :func:`write_calibration` writes the calibration and its URDF (``<stem>.urdf``). It touches
  no ROS object and no state, so the identification worker thread runs it: the two fsync'd
  writes never hold up the marker stream;
* :meth:`CalibrationStore.record` (executor thread) takes the outcome: the save status for the
  diagnostics, the log, and the URDF pushed to ONE node's ``robot_description``: parameter
  ``robot_state_publisher_node``, default the ``robot_state_publisher`` in this node's own
  namespace, never every node of that name (a teleoperation graph has the robot hand's
  robot_state_publisher too). The client of that node is made at start, so that discovery
  has happened by the first identification; a push to a node not (yet) discovered is retried
  every :data:`PUSH_RETRY_PERIOD` s for :data:`PUSH_PATIENCE` s, then given up with a warning.
"""

from dataclasses import dataclass
import os
import time
from typing import Dict, Optional, Tuple

from hand_kinematics.calibration import Calibration, CalibrationError, load_calibration
from hand_kinematics.calibration import save_calibration
from hand_kinematics.ros.node_parameters import default_calibration_path
from hand_kinematics.urdf import urdf_from_calibration, write_urdf
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.client import Client
from rclpy.node import Node
from rclpy.task import Future

__all__ = ['CalibrationStore', 'SaveOutcome', 'write_calibration']

#: Clients of robot_description targets kept (one per target name used).
_MAX_CLIENTS = 8
#: How long a robot_description push waits for its target to be discovered, s.
PUSH_PATIENCE = 10.0
#: How often a waiting push looks for its target, s.
PUSH_RETRY_PERIOD = 0.2


@dataclass
class SaveOutcome:
    """
    What :func:`write_calibration` did.

    Attributes
    ----------
    path : str
        The calibration file.
    saved : bool
        The calibration was written.
    error : str or None
        Why it was not.
    urdf_path : str
        The URDF file (``<stem>.urdf``).
    urdf : str or None
        The URDF text written (None if it was not).
    urdf_error : str or None
        Why the URDF was not written.

    """

    path: str
    saved: bool
    error: Optional[str] = None
    urdf_path: str = ''
    urdf: Optional[str] = None
    urdf_error: Optional[str] = None


def write_calibration(cal: Calibration, path: str, prefix: str) -> SaveOutcome:
    """
    Write ``cal`` to ``path`` (atomically) and its URDF next to it; never raise.

    Parameters
    ----------
    cal : Calibration
        The calibration.
    path : str
        The calibration file.
    prefix : str
        Link/joint prefix of the URDF (the node's active prefix).

    Returns
    -------
    SaveOutcome

    """
    urdf_path = os.path.splitext(path)[0] + '.urdf'
    try:
        save_calibration(cal, path)
    except Exception as exc:  # noqa: BLE001 - any failure: keep running, old file intact
        return SaveOutcome(path, False, error=str(exc), urdf_path=urdf_path)
    try:
        text = urdf_from_calibration(cal, prefix)
        write_urdf(urdf_path, text)
    except Exception as exc:  # noqa: BLE001 - the URDF is a by-product
        return SaveOutcome(path, True, urdf_path=urdf_path, urdf_error=str(exc))
    return SaveOutcome(path, True, urdf_path=urdf_path, urdf=text)


class CalibrationStore:
    """
    The calibration file of a node, its URDF and the robot_description push.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (logger, service clients).
    cfg : dict
        The node's parameter values (``calibration_file``, ``robot_state_publisher_node``);
        read, never written.

    """

    def __init__(self, node: Node, cfg: Dict[str, object]) -> None:
        self._node = node
        self._cfg = cfg
        self._clients: Dict[str, Client] = {}
        # The push waiting for its target: (target, urdf, monotonic deadline).
        self._pending: Optional[Tuple[str, str, float]] = None
        self._seen_ready = False
        self._retry_timer = None
        #: Outcome of the last save for the diagnostics ('' before the first).
        self.save_status = ''
        self.target_changed()

    def path(self, side: str) -> str:
        """Return the calibration file (parameter, or the $ROS_HOME default of ``side``)."""
        path = self._cfg['calibration_file']
        if path:
            return os.path.abspath(os.path.expanduser(path))
        return default_calibration_path(side)

    def load(self, side: str) -> Tuple[Optional[Calibration], str]:
        """
        Read the calibration file at start.

        Returns
        -------
        calibration : Calibration or None
            None if there is no file or it is invalid (then left untouched).
        status : str
            For the diagnostics.

        """
        path = self.path(side)
        log = self._node.get_logger()
        if not os.path.exists(path):
            return None, f'none ({path} does not exist): call ~/identify'
        try:
            cal = load_calibration(path)
        except (CalibrationError, OSError, UnicodeDecodeError) as exc:
            log.error(f'calibration file {path} is invalid: {exc}. The file is left untouched; '
                      'running uncalibrated: call ~/identify (the next successful '
                      'identification replaces the file)')
            return None, f'INVALID file {path}: {exc} (file left untouched)'
        log.info(f'loaded calibration {path}: {cal.side} hand, hand length '
                 f'{cal.hand_length * 1e3:.1f} mm, thumb {cal.thumb_dof} DoF, palm arc '
                 f'{cal.palm_arc}, method {cal.method}, created {cal.info.get("created", "?")}, '
                 f'{cal.info.get("reference_frames", "?")} reference and '
                 f'{cal.info.get("dynamic_frames", 0)} dynamic frames')
        if cal.side != side:
            log.warning(f'the calibration is for a {cal.side} hand but side={side!r}; using '
                        'the calibration')
        return cal, f'loaded from {path}'

    def record(self, outcome: SaveOutcome) -> Tuple[bool, str]:
        """
        Take the outcome of a :func:`write_calibration` (executor thread); push the URDF.

        Returns
        -------
        saved : bool
            The calibration was written.
        note : str
            For the service answer.

        """
        log = self._node.get_logger()
        path = outcome.path
        if not outcome.saved:
            self.save_status = f'NOT saved to {path}: {outcome.error}'
            log.error(f'could not write the calibration to {path}: {outcome.error}. Any '
                      'previous file there is unchanged; the new calibration is used in this '
                      'session only')
            return False, (f'the new calibration is in use in this session but was NOT '
                           f'saved: {outcome.error} (any previous {path} is unchanged)')
        self.save_status = f'saved to {path}'
        log.info(f'calibration written to {path}')
        if outcome.urdf is None:
            log.warning(f'could not write the URDF {outcome.urdf_path}: {outcome.urdf_error}')
            return True, f'saved to {path}; URDF NOT written: {outcome.urdf_error}'
        log.info(f'URDF written to {outcome.urdf_path}')
        pushed = self.push_robot_description(outcome.urdf)
        return True, f'saved to {path}; URDF {outcome.urdf_path}{pushed}'

    def robot_state_publisher(self) -> Optional[str]:
        """Return the full name of the node that gets robot_description (None: none)."""
        name = str(self._cfg.get('robot_state_publisher_node') or '')
        if not name:
            return None
        if name.startswith('/'):
            return name
        namespace = self._node.get_namespace().rstrip('/')
        return f'{namespace}/{name}'

    def target_changed(self) -> None:
        """Make the client of the configured target now, so discovery starts before a push."""
        target = self.robot_state_publisher()
        if target is not None:
            self._client(target)

    def push_robot_description(self, urdf: str) -> str:
        """
        Set ``robot_description`` of the configured node to ``urdf`` (asynchronously).

        A target not discovered yet is waited for, up to :data:`PUSH_PATIENCE` s; a newer
        push replaces a waiting one.

        Returns
        -------
        str
            A note for the service answer ('' when there is no target).

        """
        target = self.robot_state_publisher()
        if target is None:
            self._pending = None
            return ''
        client = self._client(target)
        if client.service_is_ready():
            self._pending = None
            self._send(client, target, urdf)
            return f'; robot_description of {target} being updated'
        self._pending = (target, urdf, time.monotonic() + PUSH_PATIENCE)
        self._seen_ready = False
        if self._retry_timer is None:
            self._retry_timer = self._node.create_timer(PUSH_RETRY_PERIOD, self.on_retry)
        else:
            self._retry_timer.reset()
        return (f'; {target} not discovered yet: robot_description is sent when it appears '
                f'(waiting up to {PUSH_PATIENCE:g} s)')

    def on_retry(self) -> None:
        """Send the waiting push once its target is discovered; give up after the patience."""
        if self._pending is None:
            self._retry_timer.cancel()
            return
        target, urdf, deadline = self._pending
        client = self._client(target)
        if client.service_is_ready() and not self._seen_ready:
            # Just discovered: its request reader is matched, its reply writer to this
            # node's client may not be yet (the reply would be lost); send one period later.
            self._seen_ready = True
        elif client.service_is_ready():
            self._pending = None
            self._retry_timer.cancel()
            self._send(client, target, urdf)
        elif time.monotonic() > deadline:
            self._pending = None
            self._retry_timer.cancel()
            self._node.get_logger().warning(
                f'{target}/set_parameters did not appear within {PUSH_PATIENCE:g} s; '
                f'robot_description of {target} not updated (the URDF is in the file next to '
                'the calibration)')

    def _client(self, target: str) -> Client:
        service = f'{target}/set_parameters'
        client = self._clients.get(service)
        if client is None:
            if len(self._clients) >= _MAX_CLIENTS:
                for old in self._clients.values():
                    self._node.destroy_client(old)
                self._clients.clear()
            client = self._node.create_client(SetParameters, service)
            self._clients[service] = client
        return client

    def _send(self, client: Client, target: str, urdf: str) -> None:
        request = SetParameters.Request(parameters=[ParameterMsg(
            name='robot_description', value=ParameterValue(
                type=ParameterType.PARAMETER_STRING, string_value=urdf))])
        future = client.call_async(request)
        future.add_done_callback(lambda f: self.on_robot_description_set(f, target))

    def on_robot_description_set(self, future: Future, target: str) -> None:
        """Log the outcome of setting ``robot_description`` of ``target``."""
        log = self._node.get_logger()
        try:
            results = future.result().results
        except Exception as exc:  # noqa: BLE001 - log any failure
            log.warning(f'{target}: setting robot_description failed: {exc}')
            return
        if results and results[0].successful:
            log.info(f'{target}: robot_description updated')
        else:
            reason = results[0].reason if results else 'no result'
            log.warning(f'{target}: robot_description refused: {reason}')
