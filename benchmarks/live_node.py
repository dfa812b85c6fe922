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
Helpers of the live-node benchmarks (``bench_fuzz.py``, ``bench_soak.py``).

* :func:`start_node` runs ``hand_kinematics_node`` in a process of its own (the same
  ``ChildProcess`` the demo and ``bench_node.py`` use) over loopback DDS;
* :class:`BenchPeer` is this process's ROS node: it publishes serialised MarkerArrays on
  ``markers``, records every ``joint_states`` message raw (receipt time, stamp, bytes), keeps
  the node's ``/diagnostics`` and calls ``~/identify``; its executor spins in a thread;
* :class:`MarkerTemplate` serialises a MarkerArray once and then overwrites only the stamps
  and positions in its bytes (``marker_reader.marker_field_offsets``), so that a Python
  publisher keeps up with 250 Hz and more;
* :func:`rss_kib`, :func:`cpu_seconds`, :func:`load_average` read ``/proc``.

Nothing here asserts a timing. Import with ``import live_node`` from a script in this folder
(Python puts the script's folder on ``sys.path``); call :func:`prepare_environment` before
anything imports rclpy.
"""

import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from hand_kinematics.tools import machine_description
from hand_kinematics.tools.demo import _ensure_loopback_environment, ChildProcess
import numpy as np

NODE_NAME = 'hand_kinematics_node'
#: Status name of the node's own entry in /diagnostics.
NODE_STATUS = 'hand_kinematics: node'

__all__ = ['BenchPeer', 'MarkerSink', 'MarkerTemplate', 'NODE_NAME', 'SINK_NAME',
           'cpu_seconds', 'describe_machine', 'load_average', 'prepare_environment',
           'rss_kib', 'start_node']

#: Name of the control subscriber (MarkerSink).
SINK_NAME = 'hk_bench_markers_sink'
#: The control subscriber's program: a raw MarkerArray subscription that does nothing.
_SINK_PROGRAM = """
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray
rclpy.init()
node = rclpy.create_node(sys.argv[1])
reliability = (ReliabilityPolicy.RELIABLE if sys.argv[3] == 'reliable'
               else ReliabilityPolicy.BEST_EFFORT)
node.create_subscription(MarkerArray, 'markers', lambda data: None,
                         QoSProfile(depth=int(sys.argv[2]), reliability=reliability), raw=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def prepare_environment() -> None:
    """Apply the loopback-only ROS defaults of scripts/ros_env.sh (if not sourced)."""
    _ensure_loopback_environment()


def use_dynamic_reader_history(out_dir: Path) -> Path:
    """
    Give every DDS reader the DYNAMIC history memory policy (for this and child processes).

    rmw_fastrtps gives readers PREALLOCATED_WITH_REALLOC, whose sample buffers grow to the
    largest message received and stay so (``docs/node.md``). This writes a copy of the
    current Fast DDS profile with a default ``data_reader`` profile whose
    ``historyMemoryPolicy`` is ``DYNAMIC`` into ``out_dir``, points
    ``FASTDDS_DEFAULT_PROFILES_FILE`` at it and sets ``RMW_FASTRTPS_USE_QOS_FROM_XML=1`` (both
    are needed). Call it before rclpy is initialised. Returns the profile's path.
    """
    source = Path(os.environ['FASTDDS_DEFAULT_PROFILES_FILE'])
    text = source.read_text(encoding='utf-8')
    reader = ('    <data_reader profile_name="hk_bench_dynamic_reader"'
              ' is_default_profile="true">\n'
              '      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>\n'
              '    </data_reader>\n  </profiles>')
    if '</profiles>' not in text:
        raise ValueError(f'{source}: no </profiles> to add a data_reader profile to')
    path = Path(out_dir) / 'fastdds_dynamic_reader_history.xml'
    path.write_text(text.replace('  </profiles>', reader, 1), encoding='utf-8')
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(path)
    os.environ['RMW_FASTRTPS_USE_QOS_FROM_XML'] = '1'
    return path


def _status_kib(pid: int, key: str) -> Optional[int]:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith(key + ':'):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def rss_kib(pid: int) -> Optional[int]:
    """Return the resident set size (KiB) of a process, or None if it is gone."""
    return _status_kib(pid, 'VmRSS')


def hwm_kib(pid: int) -> Optional[int]:
    """Return the peak resident set size (KiB) of a process, or None if it is gone."""
    return _status_kib(pid, 'VmHWM')


def cpu_seconds(pid: int) -> float:
    """Return utime + stime (s) of a process, from /proc/<pid>/stat (NaN if it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def load_average() -> str:
    """Return the 1, 5 and 15 minute load averages as text."""
    one, five, fifteen = os.getloadavg()
    return f'{one:.2f} {five:.2f} {fifteen:.2f} (1/5/15 min, {os.cpu_count()} cores)'


def describe_machine() -> str:
    """Return the machine line every benchmark prints (machine, stack, load, ROS domain)."""
    env = os.environ
    xml_qos = env.get('RMW_FASTRTPS_USE_QOS_FROM_XML')
    return (f'machine: {machine_description()}\nload average: {load_average()}\n'
            f'ROS_DOMAIN_ID {env.get("ROS_DOMAIN_ID")} (loopback only), '
            f'{env.get("RMW_IMPLEMENTATION")}, Fast DDS profile '
            f'{env.get("FASTDDS_DEFAULT_PROFILES_FILE")}'
            + (f', RMW_FASTRTPS_USE_QOS_FROM_XML={xml_qos}' if xml_qos else ''))


def start_node(params: Dict, log_path: Path) -> ChildProcess:
    """Start ``hand_kinematics_node`` (``python -m hand_kinematics.ros.node``) with ``params``."""
    return ChildProcess(NODE_NAME, 'hand_kinematics.ros.node', params, log_path)


class MarkerSink:
    """
    A control subscriber: a process whose only job is a raw ``markers`` subscription.

    It receives what the node receives, with the same QoS, and does nothing with it: its RSS
    growth is what DDS and rclpy themselves keep (e.g. history buffers grown to the largest
    samples), to be told apart from the node's own.

    Parameters
    ----------
    depth : int
        History depth of the subscription.
    reliability : {'best_effort', 'reliable'}
        Its reliability.

    """

    def __init__(self, depth: int, reliability: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, '-c', _SINK_PROGRAM, SINK_NAME, str(depth), reliability],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)

    @property
    def pid(self) -> int:
        """Return the process id."""
        return self.proc.pid

    def stop(self) -> None:
        """Stop the process (SIGINT, then SIGKILL)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)


class MarkerTemplate:
    """
    A serialised MarkerArray of fixed labels whose stamps and positions are patched in place.

    Parameters
    ----------
    labels : sequence of str
        One SPHERE marker per label (``ns``), in this order.
    frame_id : str
        ``header.frame_id`` of every marker.

    """

    def __init__(self, labels: Sequence[str], frame_id: str = 'mocap') -> None:
        from hand_kinematics.ros.conversions import marker_array_from_positions
        from hand_kinematics.ros.marker_reader import marker_field_offsets
        from rclpy.serialization import serialize_message
        zeros = np.zeros((len(labels), 3))
        data = bytearray(serialize_message(
            marker_array_from_positions(zeros, labels, (0, 0), frame_id)))
        order, stamps, positions = marker_field_offsets(bytes(data))
        self._words = np.ndarray(((len(data) - 4) // 4,), order + 'u4', data, 4)
        self._doubles = np.ndarray(((len(data) - 4) // 8,), order + 'f8', data, 4)
        self._sec = (stamps - 4) // 4
        self._pos = ((positions - 4) // 8)[:, None] + np.arange(3)
        self._data = data

    def fill(self, stamp_ns: int, positions: np.ndarray) -> bytes:
        """Return the message stamped ``stamp_ns`` (ns) with these (K, 3) positions (m)."""
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self._words[self._sec] = sec & 0xFFFFFFFF
        self._words[self._sec + 1] = nanosec
        self._doubles[self._pos] = positions
        return bytes(self._data)


def stamp_of(data: bytes) -> Tuple[int, int]:
    """Return (sec, nanosec) of a serialised message whose first field is a header stamp."""
    return struct.unpack_from('<iI' if data[1] else '>iI', data, 4)


class BenchPeer:
    """
    The benchmark's ROS node (default context, executor in a background thread).

    Parameters
    ----------
    name : str
        Node name.
    markers_qos : rclpy.qos.QoSProfile
        QoS of the ``markers`` publisher.
    keep_payloads : bool
        Keep the bytes of every JointState received (else only receipt time and stamp).

    Attributes
    ----------
    joint_states : list of (int, int, bytes or None)
        (receipt time ns, stamp ns, payload) of every JointState, in arrival order.
    diagnostics : list of dict
        ``{'message': ..., key: value, ...}`` of every node status received.

    """

    def __init__(self, name: str, markers_qos, keep_payloads: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        self._rclpy = rclpy
        self._trigger = Trigger
        self.node = rclpy.create_node(name)
        self._lock = threading.Lock()
        self._keep = keep_payloads
        self.joint_states: List[Tuple[int, int, Optional[bytes]]] = []
        self.diagnostics: List[Dict[str, str]] = []
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(MarkerArray, 'markers', markers_qos)
        self.node.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                      reliable, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      reliable)
        self._clients = {}
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - the context shut down under the executor
            if self._rclpy.ok():
                raise

    def _on_joint_state(self, data: bytes) -> None:
        now = time.time_ns()
        sec, nanosec = stamp_of(data)
        entry = (now, sec * 1_000_000_000 + nanosec, bytes(data) if self._keep else None)
        with self._lock:
            self.joint_states.append(entry)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == NODE_STATUS:
                values = {kv.key: kv.value for kv in status.values}
                values['message'] = status.message
                with self._lock:
                    self.diagnostics.append(values)

    def received(self, since: int = 0) -> List[Tuple[int, int, Optional[bytes]]]:
        """Return the JointStates received so far from index ``since`` on."""
        with self._lock:
            return self.joint_states[since:]

    def count(self) -> int:
        """Return how many JointStates were received so far."""
        with self._lock:
            return len(self.joint_states)

    def diagnostics_since(self, since: int = 0) -> List[Dict[str, str]]:
        """Return the node statuses received from index ``since`` on."""
        with self._lock:
            return self.diagnostics[since:]

    def others(self) -> List[str]:
        """Return the names of nodes on this domain other than the benchmark's two."""
        ours = {self.node.get_name(), NODE_NAME, SINK_NAME}
        return sorted({n for n, _ in self.node.get_node_names_and_namespaces()} - ours)

    def wait_for_node(self, node: ChildProcess, timeout: float = 30.0) -> None:
        """Wait until the node subscribes ``markers`` and offers ``~/identify``."""
        client = self._client('identify')
        deadline = time.monotonic() + timeout
        while not (client.service_is_ready() and self.pub.get_subscription_count() > 0):
            if time.monotonic() > deadline or not node.alive():
                raise RuntimeError(f'{NODE_NAME} did not come up:\n{node.log_tail()}')
            time.sleep(0.05)

    def wait_for_subscribers(self, count: int, timeout: float = 30.0) -> bool:
        """Wait until ``markers`` has ``count`` subscriptions; return whether it has."""
        deadline = time.monotonic() + timeout
        while self.pub.get_subscription_count() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def _client(self, service: str):
        client = self._clients.get(service)
        if client is None:
            client = self.node.create_client(self._trigger, f'/{NODE_NAME}/{service}')
            self._clients[service] = client
        return client

    def call(self, service: str, timeout: float = 30.0) -> Optional[Tuple[bool, str]]:
        """Call the node's ``~/<service>`` (Trigger); return (success, message) or None."""
        client = self._client(service)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return None
            time.sleep(0.05)
        future = client.call_async(self._trigger.Request())
        while not future.done():
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                return None
            time.sleep(0.01)
        response = future.result()
        return bool(response.success), response.message

    def publish(self, payload: bytes) -> None:
        """Publish one serialised MarkerArray."""
        self.pub.publish(payload)

    def publish_paced(self, payload: Callable[[int], bytes], n: int, rate: float,
                      stop: Optional[threading.Event] = None) -> int:
        """
        Publish ``payload(k)`` for k = 0 .. n-1 at ``rate`` Hz; return how many were sent.

        A publisher that falls more than 10 frames behind (a stalled machine) re-anchors its
        schedule instead of bursting, as the mocap simulator does.
        """
        period = 1.0 / rate
        start = time.monotonic()
        j = 0
        for k in range(n):
            if stop is not None and stop.is_set():
                return k
            delay = start + j * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif -delay > 10 * period:
                start, j = time.monotonic(), 0
            self.pub.publish(payload(k))
            j += 1
        return n

    def close(self) -> None:
        """Stop the executor and destroy the node (rclpy stays initialised)."""
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()


def identify(peer: BenchPeer, template: MarkerTemplate, s1_frames: np.ndarray, rate: float,
             stamp0_ns: int, timeout: float = 60.0) -> Optional[Tuple[bool, str]]:
    """
    Stream still S1 frames at ``rate``, then call ``~/identify``; return its answer.

    Stamps are ``stamp0_ns + k / rate``. None if the service did not answer in ``timeout``.
    """
    step = int(round(1e9 / rate))
    peer.publish_paced(lambda k: template.fill(stamp0_ns + k * step, s1_frames[k]),
                       len(s1_frames), rate)
    time.sleep(0.2)  # the node reads the last frames
    return peer.call('identify', timeout)
