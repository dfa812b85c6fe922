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
The ``hand_retargeting_node``: human ``joint_states`` in, robot hand commands out.

Subscribes the human hand's ``joint_states`` (sensor_msgs/JointState of the
``hand_kinematics_node``), computes the human keypoints with the subject's calibration
(``calibration_file``, the same file the hand node writes; reloaded when its modification
time changes) through ``pipeline.model_forward``, retargets them to the robot
(``hand_kinematics.retargeting``) and publishes the command, by parameter ``output``:

* ``joint_state``: sensor_msgs/JointState on ``~/joint_command`` (default topic);
* ``float64_multi_array``: std_msgs/Float64MultiArray on
  ``/forward_position_controller/commands`` (a ros2_control forward position controller;
  ``data`` in the order of the robot's independent URDF joints, logged at start);
* ``joint_trajectory``: trajectory_msgs/JointTrajectory with one point reached after
  ``time_from_start`` s, on ``/joint_trajectory_controller/joint_trajectory``.

Safety: nothing is published until ``~/enable`` (std_srvs/SetBool) is called with true;
commands are clamped to the URDF position limits and to a velocity limit (the smaller of
``max_velocity`` and the URDF's), never NaN; when the human input is older than ``timeout``
the node keeps publishing (at ``hold_rate``) the last command and says so on /diagnostics;
robot fingers whose human digit is missing from the input hold their last command. See
docs/retargeting.md.
"""

import math
import os
import time
from typing import Any, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hand_kinematics.calibration import CalibrationError, load_calibration
from hand_kinematics.identification import default_calibration
from hand_kinematics.model.names import JOINTS
from hand_kinematics.retargeting import (
    ConfigError, load_robot_hand, make_retargeter, METHODS)
from hand_kinematics.retargeting.smoothing import HumanSmoother
from hand_kinematics.ros.main import run_node
from hand_kinematics.ros.parameters import (
    choice_reason, declare_table, validated_update, value_range)
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

NODE_NAME = 'hand_retargeting_node'

OUTPUTS = ('joint_state', 'float64_multi_array', 'joint_trajectory')
#: Default command topic per output mode (parameter ``command_topic`` = '').
DEFAULT_TOPICS = {
    'joint_state': '~/joint_command',
    'float64_multi_array': '/forward_position_controller/commands',
    'joint_trajectory': '/joint_trajectory_controller/joint_trajectory',
}
#: Longest time step (s) the velocity limit grants (after a pause the robot still ramps).
MAX_DT = 0.1


_RO = {'read_only': True}

#: (name, default, description, extra descriptor fields).
PARAMETERS = [
    ('robot', 'allegro_right', 'Retargeting configuration: a shipped name (allegro_right, '
     'allegro_left, leap_right, leap_left, svh_right, svh_left) or a YAML path. Read-only.',
     _RO),
    ('robot_urdf', '', "The robot hand's URDF file (required; the package ships none). "
     'Read-only.', _RO),
    ('method', 'task_space', "'task_space' (fingertip vectors through the robot's FK) or "
     "'joint_mapping' (linear joint map). Read-only.", _RO),
    ('calibration_file', '', "Subject calibration YAML (the hand node's); reloaded when its "
     "modification time changes. '' = $ROS_HOME/hand_kinematics/calibration_<side>.yaml; a "
     'missing file means the default hand (WARN in diagnostics).', {}),
    ('human_prefix', '', "Prefix of the human joint names; '' = 'rh_' for a right robot, "
     "'lh_' for a left one.", {}),
    ('output', 'joint_state', "Command message: 'joint_state' (sensor_msgs/JointState), "
     "'float64_multi_array' (std_msgs/Float64MultiArray) or 'joint_trajectory' "
     '(trajectory_msgs/JointTrajectory). Read-only.', _RO),
    ('command_topic', '', "Command topic; '' = ~/joint_command, "
     '/forward_position_controller/commands or /joint_trajectory_controller/joint_trajectory '
     'by output. Read-only.', _RO),
    ('time_from_start', 0.05, 'time_from_start of the trajectory point (s), [0, 10].',
     value_range(0.0, 10.0)),
    ('max_velocity', 3.0, 'Largest commanded joint speed (rad/s), [0.01, 100]; the URDF '
     'velocity limit applies too when smaller.', value_range(0.01, 100.0)),
    ('timeout', 0.5, 'Human input older than this (s) is stale: the last command is held, '
     '[0.01, 60].', value_range(0.01, 60.0)),
    ('hold_rate', 10.0, 'Rate (Hz) at which a held command is re-published, [0.1, 1000].',
     value_range(0.1, 1000.0)),
    ('diagnostics_period', 1.0, 'Period of /diagnostics (s), [0.1, 60].',
     value_range(0.1, 60.0)),
]

_CHOICES = {'method': METHODS, 'output': OUTPUTS}


def validate_parameter(name: str, value: Any) -> Optional[str]:
    """Return None if ``value`` is acceptable for parameter ``name``, else the reason."""
    reason = choice_reason(name, value, _CHOICES)
    if reason is not None:
        return reason
    if name == 'human_prefix' and value and not all(c.isalnum() or c in '_/' for c in value):
        return f'human_prefix {value!r} may hold only letters, digits, "_" and "/"'
    return None


def default_calibration_path(side: str) -> str:
    """Return ``$ROS_HOME/hand_kinematics/calibration_<side>.yaml`` (ROS_HOME: ~/.ros)."""
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'hand_kinematics', f'calibration_{side}.yaml')


class HandRetargetingNode(Node):
    """
    Human joint states -> robot hand joint commands (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (e.g. ``context``, ``parameter_overrides``).

    Raises
    ------
    ValueError
        At start: an unknown robot, a missing or unfitting URDF, a bad parameter.

    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._cfg = {}
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self._cfg.update(declare_table(self, PARAMETERS))
        for name in _CHOICES:
            reason = validate_parameter(name, self._cfg[name])
            if reason:
                raise ValueError(reason)
        if not self._cfg['robot_urdf']:
            raise ValueError("parameter robot_urdf is required: the robot hand's URDF file")
        try:
            self._robot = load_robot_hand(self._cfg['robot'],
                                          os.path.expanduser(self._cfg['robot_urdf']))
        except (ConfigError, FileNotFoundError) as exc:
            raise ValueError(str(exc)) from None
        self._side = self._robot.config.side
        self._names = list(self._robot.joint_names)
        model = self._robot.model
        self._lower, self._upper = model.lower, model.upper
        # State
        self._enabled = False
        self._cal = None
        self._cal_mtime = None
        self._cal_status = ''
        self._retargeter = None
        self._command = None            # last published command (n,), rad
        self._command_time = None       # monotonic s
        self._last_input = None         # monotonic s
        self._held_fingers = []
        self._frames = 0
        self._rejected = {}
        self._solve_ms = []
        self._load_calibration()
        # Interfaces
        output = self._cfg['output']
        topic = self._cfg['command_topic'] or DEFAULT_TOPICS[output]
        if output == 'joint_state':
            msg_type = JointState
        elif output == 'float64_multi_array':
            msg_type = Float64MultiArray
        else:
            try:
                from trajectory_msgs.msg import JointTrajectory
            except ImportError:
                raise ValueError("output 'joint_trajectory' needs the trajectory_msgs package "
                                 '(not installed)') from None
            msg_type = JointTrajectory
        self._pub = self.create_publisher(msg_type, topic, 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._sub = self.create_subscription(JointState, 'joint_states', self.on_joint_states,
                                             10)
        self._srv_enable = self.create_service(SetBool, '~/enable', self.on_enable)
        self._hold_timer = self.create_timer(1.0 / self._cfg['hold_rate'], self.on_hold_timer)
        self._diag_timer = self.create_timer(self._cfg['diagnostics_period'],
                                             self.on_diagnostics_timer)
        self.get_logger().info(
            f'{self._robot.config.name} ({self._cfg["method"]}), URDF {model.source}: '
            f'commands {output} on {self._pub.topic_name}, joints {self._names}; '
            f'calibration: {self._cal_status}; waiting for ~/enable')

    # ----------------------------------------------------------------- parameters

    def on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Validate parameter changes; apply them if all are acceptable."""
        result = validated_update(params, validate_parameter, self._cfg)
        if not result.successful:
            return result
        names = {p.name for p in params}
        if hasattr(self, '_hold_timer'):
            if 'hold_rate' in names:
                self.destroy_timer(self._hold_timer)
                self._hold_timer = self.create_timer(1.0 / self._cfg['hold_rate'],
                                                     self.on_hold_timer)
            if 'diagnostics_period' in names:
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(self._cfg['diagnostics_period'],
                                                     self.on_diagnostics_timer)
            if 'calibration_file' in names:
                self._cal_mtime = None
                self._load_calibration()
        return result

    def _prefix(self):
        return self._cfg['human_prefix'] or ('rh_' if self._side == 'right' else 'lh_')

    # ----------------------------------------------------------------- calibration

    def _calibration_path(self):
        path = self._cfg['calibration_file']
        return (os.path.abspath(os.path.expanduser(path)) if path
                else default_calibration_path(self._side))

    def _load_calibration(self):
        """(Re)load the calibration when its file appeared or changed; rebuild the solver."""
        path = self._calibration_path()
        try:
            mtime = os.stat(path).st_mtime_ns
        except OSError:
            mtime = 'missing'
        if mtime == self._cal_mtime:
            return
        self._cal_mtime = mtime
        cal, status = None, ''
        if mtime != 'missing':
            try:
                cal = load_calibration(path)
                status = f'{path}'
                if cal.side != self._side:
                    status = (f'INVALID {path}: a {cal.side} hand for a {self._side} robot; '
                              'using the default hand')
                    cal = None
            except (CalibrationError, OSError, UnicodeDecodeError) as exc:
                status = f'INVALID {path}: {exc}; using the default hand'
        else:
            status = f'default hand ({path} does not exist)'
        if cal is None:
            cal = default_calibration(side=self._side)
        self._cal, self._cal_status = cal, status
        self._retargeter = make_retargeter(self._robot, self._cfg['method'], cal)
        # The configuration's input smoothing (One-Euro on the human angles; None = off).
        self._smoother = HumanSmoother(cal, self._robot.config.smoothing)
        if self._command is not None:
            self._retargeter.q = self._command.copy()
        self.get_logger().info(f'calibration: {status}')

    # ----------------------------------------------------------------- callbacks

    def on_enable(self, request: SetBool.Request,
                  response: SetBool.Response) -> SetBool.Response:
        """Enable (true) or disable (false) the commands."""
        was = self._enabled
        self._enabled = bool(request.data)
        if self._enabled and not was:
            self._retargeter.reset()
            self._smoother.reset()
            self._command = None
        response.success = True
        response.message = ('enabled: commands follow the human hand' if self._enabled
                            else 'disabled: no commands are published')
        self.get_logger().info(response.message)
        return response

    def on_joint_states(self, msg: JointState) -> None:
        """Retarget one human JointState and publish the robot command (when enabled)."""
        now = time.monotonic()
        q = np.full(len(JOINTS), np.nan)
        prefix = self._prefix()
        index = {prefix + j: i for i, j in enumerate(JOINTS)}
        if len(msg.position) != len(msg.name):
            self._reject('position and name lengths differ')
            return
        for name, value in zip(msg.name, msg.position):
            i = index.get(name)
            if i is not None:
                q[i] = value
        if not np.isfinite(q).any():
            self._reject(f'no joint named {prefix}<joint>')
            return
        self._last_input = now
        self._frames += 1
        if not self._enabled:
            return
        stamp = msg.header.stamp
        human = self._smoother(q, stamp.sec + stamp.nanosec * 1e-9)
        t0 = time.perf_counter()
        target = self._retargeter.retarget(human)
        self._solve_ms.append((time.perf_counter() - t0) * 1e3)
        valid = self._retargeter.valid_fingers(human.valid[0])
        self._held_fingers = [f for f, ok in valid.items() if not ok]
        self._publish(self._limit(target, now), now)

    def on_hold_timer(self) -> None:
        """Re-publish the last command while the human input is stale."""
        if self._enabled and self._command is not None and self._stale():
            self._publish(self._command, time.monotonic())

    def on_diagnostics_timer(self) -> None:
        """Publish the node's status on /diagnostics."""
        self._load_calibration()
        level, message = DiagnosticStatus.OK, 'following the human hand'
        if not self._enabled:
            message = 'disabled: waiting for ~/enable (publishing nothing)'
        elif self._last_input is None:
            level, message = DiagnosticStatus.WARN, (
                f'no human input on {self._sub.topic_name}: holding'
                + ('' if self._command is not None else ' (nothing to hold yet)'))
        elif self._stale():
            age = time.monotonic() - self._last_input
            level, message = DiagnosticStatus.WARN, (
                f'human input stale ({age:.2f} s > timeout {self._cfg["timeout"]} s): '
                'holding the last command')
        elif self._held_fingers:
            level, message = DiagnosticStatus.WARN, (
                f'holding fingers {self._held_fingers} (their human digits are missing)')
        if self._cal_status.startswith(('INVALID', 'default')):
            level = max(level, DiagnosticStatus.WARN)
            message += f'; calibration: {self._cal_status}'
        solve = np.array(self._solve_ms) if self._solve_ms else np.array([math.nan])
        values = {
            'robot': self._robot.config.name, 'method': self._cfg['method'],
            'urdf': self._robot.model.source, 'calibration': self._cal_status,
            'enabled': str(self._enabled), 'frames': str(self._frames),
            'held fingers': ', '.join(self._held_fingers),
            'solve median (ms)': f'{np.median(solve):.3f}',
            'solve max (ms)': f'{np.max(solve):.3f}',
            'rejected': ', '.join(f'{k} ({v})' for k, v in self._rejected.items()),
        }
        status = DiagnosticStatus(level=level, name=f'{NODE_NAME}: {self._robot.config.name}',
                                  message=message, hardware_id=self._robot.config.name)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._pub_diag.publish(msg)
        self._frames = 0
        self._solve_ms = []
        self._rejected = {}

    # ----------------------------------------------------------------- helpers

    def _reject(self, reason):
        self._rejected[reason] = self._rejected.get(reason, 0) + 1

    def _stale(self):
        return (self._last_input is None
                or time.monotonic() - self._last_input > self._cfg['timeout'])

    def _limit(self, target, now):
        """Clamp to the position limits and the velocity limit; never NaN."""
        target = np.where(np.isfinite(target),
                          target, self._command if self._command is not None else 0.0)
        target = np.clip(target, self._lower, self._upper)
        if self._command is not None:
            dt = min(max(now - self._command_time, 0.0), MAX_DT)
            vmax = np.minimum(self._cfg['max_velocity'], self._robot.model.velocity)
            step = vmax * dt
            target = np.clip(target, self._command - step, self._command + step)
        target = np.clip(np.nan_to_num(target), self._lower, self._upper)
        self._retargeter.q = target.copy()   # the warm start follows what was commanded
        return target

    def _publish(self, command, now):
        self._command = np.array(command, dtype=float)
        self._command_time = now
        values = [float(v) for v in self._command]
        output = self._cfg['output']
        if output == 'joint_state':
            msg = JointState()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.name = self._names
            msg.position = values
        elif output == 'float64_multi_array':
            msg = Float64MultiArray()
            msg.data = values
        else:
            from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
            msg = JointTrajectory()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.joint_names = self._names
            point = JointTrajectoryPoint()
            point.positions = values
            point.time_from_start = Duration(seconds=self._cfg['time_from_start']).to_msg()
            msg.points = [point]
        self._pub.publish(msg)

    @property
    def joint_names(self) -> List[str]:
        """Return the commanded robot joints (the order of Float64MultiArray ``data``)."""
        return list(self._names)


def main(args: Optional[List[str]] = None) -> int:
    """Run the node until Ctrl-C or SIGTERM (console script ``hand_retargeting_node``)."""
    return run_node(HandRetargetingNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
