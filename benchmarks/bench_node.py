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
Throughput and latency of hand_kinematics_node over loopback DDS.

    .venv/bin/python benchmarks/bench_node.py [--rates 100 250 500 1000] [--seconds 20]

For each ``fast_reader`` setting (raw CDR reader, then deserialised messages) and each rate:
``hand_kinematics_node`` runs in its own process, already identified (a calibration file made
here with the core ``identify`` on a simulated S1), and the mocap simulator publishes
MarkerArrays from another process for ``--seconds``. This process subscribes
``joint_states`` only (raw, reading just the stamp: the receiver must not be the bottleneck)
and reports dropped frames (sent - received JointStates), end-to-end
latency (receipt - marker stamp, both the system clock), the node's CPU use (% of one core,
``/proc/<pid>/stat``) and the achieved publish rate (from the simulator's log). Also a
microbenchmark of ``parse_marker_array`` vs ``rclpy.serialization.deserialize_message``.
Before the table, a busy-loop probe reports how long this machine stalls a running thread
(e.g. a VM's vCPU descheduled by its host): stalls longer than the latency target put a floor
under the p99 that no node can beat. Timing results are printed, never asserted. Traffic
stays on loopback (scripts/ros_env.sh defaults are applied if the shell did not source it).
"""

import argparse
import os
from pathlib import Path
import re
import signal
import sys
import tempfile
import threading
import time

from hand_kinematics.tools import machine_description
from hand_kinematics.tools.demo import _ensure_loopback_environment, ChildProcess
import numpy as np

TARGET_RATE = 250.0  # Hz
TARGET_P99 = 5.0  # ms


def cpu_seconds(pid):
    """Return utime + stime (s) of a process, from /proc/<pid>/stat."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def make_calibration(path, seed):
    """Identify a simulated S1 with the core and save it."""
    from hand_kinematics.calibration import save_calibration
    from hand_kinematics.identification import identify
    from hand_kinematics.simulator import simulate
    trial = simulate('S1', duration=1.0, rate=100.0, noise=0.0005, seed=seed)
    save_calibration(identify(trial.markers, trial.hand_length, 'right'), path)


def microbenchmark(n=2000):
    """Return (parse µs, deserialize µs) per 25-marker MarkerArray from the simulator."""
    from hand_kinematics.model import LANDMARKS
    from hand_kinematics.ros.marker_reader import parse_marker_array
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker, MarkerArray
    msg = MarkerArray()
    for i, label in enumerate(LANDMARKS):
        m = Marker(ns=label, text=label, id=i, type=Marker.SPHERE)
        m.header.frame_id = 'mocap'
        m.pose.position.x = 0.01 * i
        msg.markers.append(m)
    buf = serialize_message(msg)
    results = []
    for fn in (lambda: parse_marker_array(buf), lambda: deserialize_message(buf, MarkerArray)):
        fn()
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            for _ in range(n):
                fn()
            best = min(best, (time.perf_counter() - t) / n)
        results.append(best * 1e6)
    return results


def stall_probe(seconds=5.0, threshold=0.0005):
    """
    Busy-loop for ``seconds``; return (stalled fraction, longest stall s, stalls > 5 ms).

    A gap longer than ``threshold`` between two consecutive clock reads of a busy loop is
    time this thread was not running (preempted, or its vCPU descheduled by the host).
    """
    gaps = []
    last = start = time.perf_counter()
    while last - start < seconds:
        now = time.perf_counter()
        if now - last > threshold:
            gaps.append(now - last)
        last = now
    gaps = np.array(gaps)
    return (gaps.sum() / seconds, gaps.max(initial=0.0),
            int((gaps > TARGET_P99 * 1e-3).sum()))


def run_case(monitor, rate, seconds, fast, calibration, out_dir, seed, qos_depth=None):
    """Run one (rate, fast_reader) case; return a dict of results."""
    params = {'calibration_file': str(calibration), 'fast_reader': fast,
              'publish_markers_estimated': False}
    if qos_depth is not None:
        params['qos_depth'] = qos_depth
    node = ChildProcess('hand_kinematics_node', 'hand_kinematics.ros.node', params,
                        out_dir / f'node_{rate:g}_{fast}.log')
    try:
        deadline = time.monotonic() + 30.0
        while not monitor.identify.service_is_ready():
            if time.monotonic() > deadline or not node.alive():
                raise RuntimeError(f'node did not come up:\n{node.log_tail()}')
            time.sleep(0.05)
        monitor.reset()
        sim_log = out_dir / f'sim_{rate:g}_{fast}.log'
        sim = ChildProcess('mocap_simulator', 'hand_kinematics.ros.simulator_node', {
            'rate': float(rate), 'tasks': ['D2', 'D3'],
            'durations': [seconds / 2.0, seconds / 2.0], 'noise': 0.0005, 'seed': seed,
            'wait_for_subscribers': 2}, sim_log)
        try:
            deadline = time.monotonic() + 30.0
            while not monitor.started() and time.monotonic() < deadline and sim.alive():
                time.sleep(0.01)
            t0, c0 = time.monotonic(), cpu_seconds(node.pid)
            deadline = time.monotonic() + seconds * 3 + 30.0
            while not monitor.done() and time.monotonic() < deadline and sim.alive():
                time.sleep(0.05)
            t1, c1 = time.monotonic(), cpu_seconds(node.pid)
            time.sleep(0.5)
        finally:
            sim.stop()
    finally:
        node.stop()
    text = sim_log.read_text(errors='replace')
    match = re.search(r'finished after (\d+) frames in ([0-9.]+) s \(achieved rate ([0-9.]+)',
                      text)
    sent = int(match.group(1)) if match else round(seconds * rate) + 1
    achieved = float(match.group(3)) if match else float('nan')
    lat = monitor.latencies_ms()
    if monitor.foreign or monitor.others():
        print(f'  warning: other ROS processes on this domain ({monitor.others()}, '
              f'{monitor.foreign} foreign JointStates ignored): numbers may be disturbed',
              flush=True)
    return {
        'rate': rate, 'fast': fast, 'sent': sent, 'received': len(lat),
        'dropped': sent - len(lat), 'achieved': achieved,
        'p50': float(np.percentile(lat, 50)) if len(lat) else float('nan'),
        'p99': float(np.percentile(lat, 99)) if len(lat) else float('nan'),
        'cpu': 100.0 * (c1 - c0) / max(t1 - t0, 1e-6),
    }


def make_monitor():
    """Return the benchmark's receiver node (joint_states, the simulator phase)."""
    import struct

    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    class BenchReceiver(Node):
        """Record JointState receipt times and stamps; follow the simulator's phase."""

        def __init__(self):
            super().__init__('hand_kinematics_bench')
            self._lock = threading.Lock()
            self.reset()
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            # Raw: the stamp is the first field (int32 sec, uint32 nanosec after the 4-byte
            # encapsulation header); deserialising the whole JointState in Python is not
            # needed and would load the receiver.
            self.create_subscription(JointState, 'joint_states', self.on_joint_state, qos,
                                     raw=True)
            latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, '/mocap_simulator/phase', self.on_phase, latched)
            self.identify = self.create_client(Trigger, '/hand_kinematics_node/identify')

        def reset(self):
            with self._lock:
                self._lat = []
                self._phases = []
                self.foreign = 0
                self._since = time.time_ns()

        def others(self):
            """Return the names of nodes on this domain that are not the benchmark's."""
            ours = {'hand_kinematics_bench', 'hand_kinematics_node', 'mocap_simulator'}
            return sorted({n for n, _ in self.get_node_names_and_namespaces()} - ours)

        def on_joint_state(self, data):
            now = time.time_ns()
            sec, nanosec = struct.unpack_from('<iI' if data[1] else '>iI', data, 4)
            stamp = sec * 1_000_000_000 + nanosec
            if stamp < self._since or stamp > now:  # not from this case's stream
                self.foreign += 1
                return
            self._lat.append((now - stamp) * 1e-6)

        def on_phase(self, msg):
            self._phases.append(msg.data)

        def started(self):
            return bool(self._phases) and self._phases[-1] != 'done'

        def done(self):
            return 'done' in self._phases

        def latencies_ms(self):
            return np.array(self._lat)

    return BenchReceiver()


def main(argv=None):
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[100, 250, 500, 1000],
                        help='mocap rates (Hz)')
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='streaming time per case (s, default 20)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--qos-depth', type=int, default=None,
                        help="the node's qos_depth (markers queue; default: the node's)")
    parser.add_argument('--logs', default=None, metavar='DIR',
                        help='keep the node and simulator logs in DIR (default: a temporary '
                             'folder, removed)')
    args = parser.parse_args(argv)
    # SIGTERM unwinds like Ctrl-C, so the node and simulator processes are stopped.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    _ensure_loopback_environment()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    print(f'machine: {machine_description()}')
    print(f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]} (loopback only); node qos_depth '
          f'{args.qos_depth if args.qos_depth is not None else "default"}')
    stalled, longest, long_stalls = stall_probe()
    print(f'stall probe (busy loop, 5 s): {stalled * 100:.1f} % of the time stalled, longest '
          f'{longest * 1e3:.1f} ms, {long_stalls} stalls > {TARGET_P99:g} ms', flush=True)
    parse_us, deser_us = microbenchmark()
    print(f'microbenchmark, 25-marker MarkerArray: parse_marker_array {parse_us:.0f} µs, '
          f'deserialize_message {deser_us:.0f} µs ({deser_us / parse_us:.1f}x)')
    # No rclpy signal handler: Ctrl-C must raise KeyboardInterrupt here so that the child
    # processes are stopped (rclpy's handler would only shut the context down).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    monitor = make_monitor()
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)

    def spin():
        try:
            executor.spin()
        except Exception as exc:  # noqa: BLE001 - report, the table would be wrong
            print(f'receiver executor stopped: {exc!r}', file=sys.stderr, flush=True)
            raise

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    time.sleep(1.5)  # discovery
    if monitor.others():
        print(f'warning: ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]} is also used by '
              f'{monitor.others()}; set another ROS_DOMAIN_ID for clean numbers', flush=True)
    results = []
    with tempfile.TemporaryDirectory(prefix='hk-bench-') as tmp:
        out_dir = Path(args.logs or tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        calibration = out_dir / 'calibration.yaml'
        make_calibration(calibration, args.seed)
        header = (f'{"reader":>8} {"rate":>6} {"achieved":>9} {"sent":>6} {"recv":>6} '
                  f'{"dropped":>7} {"p50 ms":>7} {"p99 ms":>7} {"node CPU":>8}')
        print(header)
        try:
            for fast in (True, False):
                for rate in args.rates:
                    r = run_case(monitor, rate, args.seconds, fast, calibration, out_dir,
                                 args.seed, args.qos_depth)
                    results.append(r)
                    print(f'{"raw" if fast else "message":>8} {rate:6g} {r["achieved"]:9.1f} '
                          f'{r["sent"]:6d} {r["received"]:6d} {r["dropped"]:7d} '
                          f'{r["p50"]:7.2f} {r["p99"]:7.2f} {r["cpu"]:7.0f}%', flush=True)
        finally:
            executor.shutdown(timeout_sec=1.0)
            monitor.destroy_node()
            rclpy.try_shutdown()
    for fast in (True, False):
        ok = [r for r in results if r['fast'] == fast and r['rate'] >= TARGET_RATE
              and r['dropped'] == 0 and r['p99'] <= TARGET_P99]
        best = max((r['rate'] for r in ok), default=None)
        verdict = 'met' if best is not None else 'NOT met'
        print(f'target (>= {TARGET_RATE:g} Hz, no drops, p99 <= {TARGET_P99:g} ms), '
              f'{"raw reader" if fast else "messages"}: {verdict}'
              + (f' (up to {best:g} Hz)' if best else ''))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
