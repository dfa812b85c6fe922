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
Shared helpers of the ROS node tests: a node in its own process, and a probe node.

* :class:`NodeProcess` starts ``python -m <module> --ros-args ...`` (default the
  hand_kinematics node) as a subprocess that inherits the loopback-only environment
  (``test/conftest.py``), logs to a file, and stops it (SIGINT, then SIGKILL).
* :class:`Probe` is a node in the test process with its own rclpy Context and an executor
  spinning in a background thread. It publishes marker frames, records what the node under
  test publishes (joint states, TF, static TF, diagnostics, estimated markers) and calls its
  services and parameters. Every wait has a timeout.

Import from a test module with ``from node_helpers import NodeProcess, Probe`` (pytest puts
``test/`` on ``sys.path``).
"""

import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from hand_kinematics.model.names import LANDMARKS
from hand_kinematics.ros.conversions import marker_array_from_positions
import numpy as np
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'hand_kinematics_node'
#: Default wait (s) of every helper.
TIMEOUT = 15.0


def ros_arg_value(value):
    """Return ``value`` written for ``--ros-args -p name:=value`` (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return '"' + value.replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_arg_value(v) for v in value) + ']'
    return repr(value)


class NodeProcess:
    """
    A ROS node in a subprocess of its own.

    Parameters
    ----------
    log_path : path-like
        File that receives the node's stdout and stderr.
    params : dict, optional
        ``-p name:=value`` parameters.
    module : str
        Module run with ``python -m``.
    extra_args : sequence of str
        Appended after the parameters (inside ``--ros-args``).
    env : dict, optional
        Variables added to (or replacing those of) the inherited environment.

    """

    def __init__(self, log_path, params=None, module='hand_kinematics.ros.node',
                 extra_args=(), env=None):
        self.log_path = str(log_path)
        cmd = [sys.executable, '-m', module, '--ros-args']
        for name, value in (params or {}).items():
            cmd += ['-p', f'{name}:={ros_arg_value(value)}']
        cmd += list(extra_args)
        self.cmd = cmd
        self._log = open(self.log_path, 'wb')
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0',
                   **(env or {}))
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=env)

    @property
    def alive(self):
        """Return True while the process runs."""
        return self.proc.poll() is None

    def log_text(self):
        """Return everything the node has logged so far."""
        with open(self.log_path, 'rb') as stream:
            return stream.read().decode('utf-8', 'replace')

    def wait_for_log(self, text, timeout=TIMEOUT):
        """Wait until ``text`` appears in the log; return the log (AssertionError on timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            log = self.log_text()
            if text in log:
                return log
            if not self.alive:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not in the node log within {timeout} s '
                             f'(alive={self.alive}):\n{self.log_text()[-3000:]}')

    def stop(self, timeout=5.0):
        """Stop the node (SIGINT, then SIGKILL); return its exit code."""
        if self.alive:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        self._log.close()
        return self.proc.returncode


def dynamic_reader_history_env(out_dir):
    """
    Return the environment that gives a process's DDS readers the DYNAMIC history policy.

    The setting docs/node.md recommends where untrusted publishers reach the markers topic
    (rmw_fastrtps' default policy grows reader buffers to the largest message received and
    keeps them): the current (loopback) Fast DDS profile plus a default ``data_reader``
    profile, and ``RMW_FASTRTPS_USE_QOS_FROM_XML=1`` (both are needed).
    """
    text = open(os.environ['FASTDDS_DEFAULT_PROFILES_FILE'], encoding='utf-8').read()
    reader = ('    <data_reader profile_name="hk_test_dynamic_reader" is_default_profile="true">\n'
              '      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>\n'
              '    </data_reader>\n  </profiles>')
    assert '  </profiles>' in text
    path = os.path.join(str(out_dir), 'fastdds_dynamic_reader_history.xml')
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text.replace('  </profiles>', reader, 1))
    return {'FASTDDS_DEFAULT_PROFILES_FILE': path, 'RMW_FASTRTPS_USE_QOS_FROM_XML': '1'}


class StampClock:
    """
    Marker stamps that keep increasing across the tests of a module (s).

    ``take(n)`` returns the first stamp of ``n`` frames at ``rate`` and moves on by their
    duration plus half a second, so that no two trials of a module share a stamp.
    """

    def __init__(self, rate, t0=1.0):
        self.rate = float(rate)
        self.t = float(t0)

    def take(self, n_frames):
        """Return the first stamp (s) of ``n_frames`` frames; reserve them."""
        t0 = self.t
        self.t += n_frames / self.rate + 0.5
        return t0


def latest_status(probe, name, predicate=lambda s: True, timeout=10.0):
    """Wait for diagnostics whose status ``name`` satisfies ``predicate``; return it."""
    statuses = probe.wait_for_diagnostics(lambda s: name in s and predicate(s[name]), timeout,
                                          f'diagnostics status {name!r}')
    return statuses[name]


def values(status):
    """Return a status's key/values as a dict."""
    return {kv.key: kv.value for kv in status.values}


def stamp_seconds(stamp):
    """Return a ``builtin_interfaces/Time`` as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class Probe:
    """
    A test-side node (own Context, background executor) that talks to the node under test.

    Parameters
    ----------
    target : str
        Name of the node under test.
    name : str
        Name of the probe node.

    """

    def __init__(self, target=NODE_NAME, name='hk_probe'):
        self.target = target
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self._lock = threading.Lock()
        self.joint_states = []
        #: (monotonic arrival time, stamp in s) of every JointState received.
        self.joint_state_arrivals = []
        self.tf = []
        self.tf_static = []
        self.diagnostics = []
        self.estimated = []
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        n = self.node
        self._subs = [
            n.create_subscription(JointState, 'joint_states', self._on_joint_state, reliable),
            n.create_subscription(TFMessage, '/tf', self._store(self.tf), reliable),
            n.create_subscription(TFMessage, '/tf_static', self._store(self.tf_static),
                                  latched),
            n.create_subscription(DiagnosticArray, '/diagnostics',
                                  self._store(self.diagnostics), reliable),
            n.create_subscription(MarkerArray, f'/{target}/markers_estimated',
                                  self._store(self.estimated), reliable),
        ]
        self.pub = n.create_publisher(MarkerArray, 'markers', reliable)
        self._clients = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - context shut down while spinning
                if not self.context.ok():
                    return
                raise

    def _store(self, target):
        def callback(msg):
            with self._lock:
                target.append(msg)
        return callback

    def _on_joint_state(self, msg):
        with self._lock:
            self.joint_states.append(msg)
            self.joint_state_arrivals.append((time.monotonic(), stamp_seconds(msg.header.stamp)))

    def clear(self):
        """Forget everything received so far (static TF too)."""
        with self._lock:
            for store in (self.joint_states, self.joint_state_arrivals, self.tf, self.tf_static,
                          self.diagnostics, self.estimated):
                store.clear()

    def snapshot(self, what):
        """Return a copy of one of the received-message lists by attribute name."""
        with self._lock:
            return list(getattr(self, what))

    def close(self):
        """Destroy the probe and shut its context down."""
        if self.context.ok():
            rclpy.shutdown(context=self.context)
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()

    # -------------------------------------------------------------- waits

    def wait_until(self, predicate, timeout=TIMEOUT, what='condition'):
        """Wait until ``predicate()`` is truthy; return its value (AssertionError on timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(0.02)
        raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    def wait_for_node(self, timeout=TIMEOUT):
        """Wait until the node under test subscribes ``markers`` and offers ~/identify."""
        self.wait_until(lambda: self.pub.get_subscription_count() > 0, timeout,
                        'the node to subscribe markers')
        client = self._client(Trigger, f'/{self.target}/identify')
        self.wait_until(client.service_is_ready, timeout, 'the ~/identify service')

    def wait_for_tf_stamp(self, t, timeout=TIMEOUT, tol=1e-6):
        """Wait until a /tf message with stamp >= ``t`` (s) arrived."""
        def seen():
            with self._lock:
                return any(m.transforms and stamp_seconds(m.transforms[0].header.stamp) >= t - tol
                           for m in self.tf[-50:])
        return self.wait_until(seen, timeout, f'a /tf message stamped {t:.3f} s')

    def wait_for_diagnostics(self, predicate, timeout=TIMEOUT, what='diagnostics'):
        """Wait for a DiagnosticArray (from the target) whose statuses satisfy ``predicate``."""
        def found():
            with self._lock:
                arrays = list(self.diagnostics)
            for arr in reversed(arrays):
                statuses = {s.name: s for s in arr.status}
                if 'hand_kinematics: node' in statuses and predicate(statuses):
                    return statuses
            return None
        return self.wait_until(found, timeout, what)

    # -------------------------------------------------------------- publishing

    def publish_frames(self, markers, t0=1.0, rate=100.0, frame_id='mocap', labels=LANDMARKS,
                       label_source='ns', pace=True, scale=1.0, speed=1.0, stop=None):
        """
        Publish marker frames as MarkerArrays stamped ``t0 + i / rate``.

        Parameters
        ----------
        markers : ndarray, shape (N, K, 3)
            Positions; NaN positions are published as NaN.
        t0, rate : float
            Stamp of the first frame (s) and frame rate (Hz).
        frame_id : str
            Frame of every marker header.
        labels : sequence of str
            Label of each of the K markers.
        label_source : {'ns', 'text'}
            Field that carries the label.
        pace : bool
            Sleep so that frames go out at ``rate`` (else as fast as possible).
        scale : float
            Factor applied to positions (1000 for millimetres).
        speed : float
            With ``pace``, frames go out at ``speed * rate`` (stamps stay ``1 / rate`` apart).
        stop : threading.Event, optional
            Publishing ends early once it is set.

        Returns
        -------
        float
            Stamp (s) of the last frame published.

        """
        start = time.monotonic()
        t = t0
        for i, frame in enumerate(np.asarray(markers, dtype=float)):
            if stop is not None and stop.is_set():
                break
            t = t0 + i / rate
            self.pub.publish(marker_array_from_positions(frame * scale, labels, t, frame_id,
                                                         label_source))
            if pace:
                delay = start + (i + 1) / (rate * speed) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        return t

    def publish_raw(self, payloads):
        """Publish pre-serialised MarkerArrays (bytes) as fast as possible."""
        for payload in payloads:
            self.pub.publish(payload)

    @staticmethod
    def serialise(markers, t0=1.0, rate=100.0, frame_id='mocap', labels=LANDMARKS):
        """Return the serialised MarkerArrays (bytes) of marker frames (see publish_frames)."""
        return [serialize_message(marker_array_from_positions(f, labels, t0 + i / rate,
                                                              frame_id))
                for i, f in enumerate(np.asarray(markers, dtype=float))]

    # -------------------------------------------------------------- services, parameters

    def _client(self, srv_type, name):
        client = self._clients.get(name)
        if client is None:
            client = self.node.create_client(srv_type, name)
            self._clients[name] = client
        return client

    def _call(self, srv_type, name, request, timeout):
        client = self._client(srv_type, name)
        self.wait_until(client.service_is_ready, timeout, f'service {name}')
        future = client.call_async(request)
        self.wait_until(future.done, timeout, f'the answer of {name}')
        return future.result()

    def call(self, service, timeout=TIMEOUT):
        """Call the target's ``~/<service>`` (std_srvs/Trigger); return the response."""
        return self._call(Trigger, f'/{self.target}/{service}', Trigger.Request(), timeout)

    def call_async(self, service, timeout=TIMEOUT):
        """Send a ``~/<service>`` (std_srvs/Trigger) request; return its Future at once."""
        client = self._client(Trigger, f'/{self.target}/{service}')
        self.wait_until(client.service_is_ready, timeout, f'service {service}')
        return client.call_async(Trigger.Request())

    def set_parameters(self, timeout=TIMEOUT, **values):
        """Set parameters of the target (``offsets.x`` as ``offsets__x``); return results."""
        request = SetParameters.Request()
        for name, value in values.items():
            msg = Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
            request.parameters.append(ParameterMsg(name=msg.name, value=msg.value))
        return self._call(SetParameters, f'/{self.target}/set_parameters', request,
                          timeout).results
