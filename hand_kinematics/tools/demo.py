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
End-to-end demo: simulated mocap -> hand_kinematics_node -> joint angles, over loopback DDS.

Run through ``bash scripts/demo.sh`` (which builds the venv and sources the loopback
environment), or ``python -m hand_kinematics.tools.demo [--duration-scale F] [--rate HZ]
[--output DIR]`` in an already prepared shell.

What it does:

1. starts ``hand_kinematics_node`` in its own process, with ``calibration_file`` in the
   output folder (so nothing is written to ``~/.ros``), and waits for its services;
2. starts the mocap simulator (``hand_kinematics.ros.simulator_node``) in another process,
   playing S1 (hand still and flat), then D1, D2, D3;
3. once S1 has run for ``reference_window`` plus a margin, calls
   ``/hand_kinematics_node/identify`` and prints the answer;
4. prints one line per second: input rate, latency (marker stamp -> JointState receipt, same
   clock), per-digit marker error from ``/diagnostics``, three joint angles and their error
   against the simulator's truth topic;
5. writes a report folder: ``joint_angles.png`` (estimated vs truth over time),
   ``marker_errors.png`` (mean error per landmark, mm), ``summary.txt``.

Per-landmark marker errors ||X - X-hat|| are recomputed here with the core pipeline from the
markers this process received and the calibration file the node wrote (the same code and
calibration the node uses; ``~/markers_estimated`` carries unlabelled point lists). The
per-digit numbers printed every second are the node's own, from ``/diagnostics``.

Exit codes: 0 success; 2 the node or the simulator did not come up; 3 identification failed;
4 no joint states after identification; 130 interrupted.
"""

import argparse
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings

import numpy as np

#: Joints printed every second (and plotted).
SHOWN_JOINTS = ('index_pip_flex', 'middle_mcp_flex', 'thumb_cmc_flex')
#: Extra joints in the joint-angle figure.
PLOTTED_JOINTS = SHOWN_JOINTS + ('ring_mcp_flex', 'little_pip_flex', 'index_mcp_abd')
NODE_NAME = 'hand_kinematics_node'
SIM_NAME = 'mocap_simulator'
REFERENCE_WINDOW = 1.0  # s
S1_DURATION = 3.0  # s, long enough for the window, the service call and a margin
DYNAMIC = (('D1', 6.0), ('D2', 8.0), ('D3', 8.0))  # s at --duration-scale 1

EXIT_NOT_UP, EXIT_IDENTIFY, EXIT_NO_OUTPUT, EXIT_INTERRUPTED = 2, 3, 4, 130


class DemoError(Exception):
    """A demo failure with its exit code."""

    def __init__(self, message, code):
        super().__init__(message)
        self.code = code


def _ensure_loopback_environment():
    """Apply the loopback-only defaults of scripts/ros_env.sh if the caller did not."""
    env = os.environ
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_STATIC_PEERS'] = ''
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not env.get('FASTDDS_DEFAULT_PROFILES_FILE'):
        for candidate in (Path(__file__).resolve().parents[2] / 'config',
                          Path(sys.prefix) / 'share' / 'hand_kinematics' / 'config'):
            if (candidate / 'fastdds_loopback.xml').is_file():
                env['FASTDDS_DEFAULT_PROFILES_FILE'] = str(candidate / 'fastdds_loopback.xml')
                break
    if not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
    if not env.get('ROS_HOME'):
        env['ROS_HOME'] = tempfile.mkdtemp(prefix='hand_kinematics-ros-')
    env.setdefault('ROS_LOG_DIR', os.path.join(env['ROS_HOME'], 'log'))
    if not env.get('AMENT_PREFIX_PATH') and (Path(sys.prefix) / 'share' / 'ament_index').is_dir():
        env['AMENT_PREFIX_PATH'] = sys.prefix


def _params_file():
    """Return the node's packaged params file, or None."""
    for candidate in (Path(__file__).resolve().parents[2] / 'config',
                      Path(sys.prefix) / 'share' / 'hand_kinematics' / 'config'):
        if (candidate / 'hand_kinematics.yaml').is_file():
            return candidate / 'hand_kinematics.yaml'
    return None


def _ros_args(params):
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, (list, tuple)):
            value = '[' + ','.join(repr(v) if isinstance(v, str) else str(v)
                                   for v in value) + ']'
        elif isinstance(value, bool):
            value = 'true' if value else 'false'
        args += ['-p', f'{name}:={value}']
    return args


class ChildProcess:
    """A ROS node in a process of its own (own session; log to a file; clean stop)."""

    def __init__(self, name, module, params, log_path, params_file=None):
        self.name = name
        self.log_path = Path(log_path)
        argv = [sys.executable, '-u', '-m', module, *_ros_args(params)]
        if params_file is not None:
            argv[argv.index('--ros-args') + 1:argv.index('--ros-args') + 1] = [
                '--params-file', str(params_file)]
        self._log = open(self.log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def log_tail(self, lines=15):
        try:
            text = self.log_path.read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''
        return '\n'.join('    ' + line for line in text.splitlines()[-lines:])

    def stop(self, timeout=5.0):
        """SIGINT (rclpy shuts down cleanly), then SIGTERM, then SIGKILL."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        return self.proc.returncode


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _make_monitor(rclpy_node_cls, msgs):
    """Build the monitor node class (imports deferred until the environment is set)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from hand_kinematics.ros.marker_reader import parse_marker_array
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import MarkerArray

    class DemoMonitor(rclpy_node_cls):
        """Collect markers, joint states, truth, phases and diagnostics (append-only)."""

        def __init__(self):
            super().__init__('hand_kinematics_demo')
            self.markers = []   # (stamp_ns, labels, positions)
            self.joints = []    # (receipt_ns, stamp_ns, names, positions)
            self.truth = {}     # stamp_ns -> positions
            self.truth_names = None
            self.phases = []    # (receipt monotonic, phase)
            self.diagnostics = {}  # digit -> mean marker error (mm), latest
            self.node_status = {}
            self._parse = parse_marker_array
            self.create_subscription(MarkerArray, 'markers', self.on_markers, 1000, raw=True)
            self.create_subscription(JointState, 'joint_states', self.on_joint_state, 1000)
            self.create_subscription(JointState, f'/{SIM_NAME}/truth/joint_states',
                                     self.on_truth, 1000)
            latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, f'/{SIM_NAME}/phase', self.on_phase, latched)
            self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 10)
            self.identify = self.create_client(Trigger, f'/{NODE_NAME}/identify')
            self.trigger_request = Trigger.Request

        def on_markers(self, buf):
            parsed = self._parse(buf)
            self.markers.append((parsed.stamp_sec * 1_000_000_000 + parsed.stamp_nanosec,
                                 parsed.ns, parsed.positions))

        def on_joint_state(self, msg):
            self.joints.append((time.time_ns(), _stamp_ns(msg.header.stamp), list(msg.name),
                                np.array(msg.position, dtype=float)))

        def on_truth(self, msg):
            if self.truth_names is None:
                self.truth_names = list(msg.name)
            self.truth[_stamp_ns(msg.header.stamp)] = np.array(msg.position, dtype=float)

        def on_phase(self, msg):
            self.phases.append((time.monotonic(), msg.data))

        def on_diagnostics(self, msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.name == 'hand_kinematics: node':
                    self.node_status = values
                elif status.name.startswith('hand_kinematics: '):
                    digit = status.name.split(': ', 1)[1]
                    value = values.get('marker error mean (mm)')
                    try:
                        self.diagnostics[digit] = float(value)
                    except (TypeError, ValueError):
                        pass

    return DemoMonitor


def _check_domain_is_ours(monitor):
    """Fail if another process on this ROS domain already runs these nodes or topics."""
    names = [n for n, _ in monitor.get_node_names_and_namespaces()]
    publishers = monitor.count_publishers('/markers')
    if names.count(NODE_NAME) > 1 or SIM_NAME in names or publishers:
        domain = os.environ.get('ROS_DOMAIN_ID')
        raise DemoError(
            f'ROS_DOMAIN_ID {domain} is already used by other processes ({names.count(NODE_NAME)} '
            f'{NODE_NAME}, {publishers} /markers publishers): run again with another domain, '
            f'e.g. ROS_DOMAIN_ID={(int(domain or 0) % 100) + 1} bash scripts/demo.sh',
            EXIT_NOT_UP)


def _wait(predicate, timeout, step=0.05, abort=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        if abort is not None:
            abort()
        time.sleep(step)
    return predicate()


def _joint_errors(monitor, since_ns, names):
    """Return (t_stamp_s, estimated (N, J), truth (N, J)) of JointStates matched to truth."""
    rows_t, rows_e, rows_q = [], [], []
    index = None
    for receipt, stamp, jnames, pos in list(monitor.joints):
        if stamp < since_ns:
            continue
        truth = monitor.truth.get(stamp)
        if truth is None or monitor.truth_names is None:
            continue
        if index is None:
            index = ([jnames.index(n) for n in names],
                     [monitor.truth_names.index(n) for n in names])
        rows_t.append(stamp * 1e-9)
        rows_e.append(pos[index[0]])
        rows_q.append(truth[index[1]])
    if not rows_t:
        return np.empty(0), np.empty((0, len(names))), np.empty((0, len(names)))
    return np.array(rows_t), np.array(rows_e), np.array(rows_q)


def _landmark_errors(markers, calibration_path, since_ns, max_frames=3000):
    """Recompute ||X - X-hat|| per landmark (m) with the core pipeline and the calibration."""
    from hand_kinematics.calibration import load_calibration
    from hand_kinematics.model import LANDMARKS
    from hand_kinematics.pipeline import HandPipeline

    frames = [m for m in markers if m[0] >= since_ns]
    if not frames:
        return None
    step = max(1, len(frames) // max_frames)
    frames = frames[::step]
    X = np.full((len(frames), len(LANDMARKS), 3), np.nan)
    for k, (_, labels, positions) in enumerate(frames):
        for label, p in zip(labels, positions):
            if label in LANDMARKS:
                X[k, LANDMARKS.index(label)] = p
    result = HandPipeline(load_calibration(calibration_path)).process(X)
    return result.errors


def _write_report(out, monitor, t_identified_ns, calibration_path, identify_message,
                  timings, args):
    """Write joint_angles.png, marker_errors.png and summary.txt; return the summary text."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from hand_kinematics.model import DIGITS, JOINTS, LANDMARKS

    prefix = ''
    if monitor.joints:
        first = monitor.joints[0][2][0]
        prefix = first[:-len(JOINTS[0])] if first.endswith(JOINTS[0]) else 'rh_'
    all_names = [prefix + j for j in JOINTS]
    t, est, tru = _joint_errors(monitor, t_identified_ns, all_names)
    t0 = t[0] if len(t) else 0.0

    # Joint angles over time.
    fig, axes = plt.subplots(len(PLOTTED_JOINTS), 1, figsize=(10, 2.0 * len(PLOTTED_JOINTS)),
                             sharex=True)
    for ax, name in zip(axes, PLOTTED_JOINTS):
        j = JOINTS.index(name)
        if len(t):
            ax.plot(t - t0, np.degrees(est[:, j]), 'C1-', lw=0.8, label='estimated')
            ax.plot(t - t0, np.degrees(tru[:, j]), 'k-', lw=1.0, label='truth')
        ax.set_ylabel(f'{name}\n(deg)', fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[0].set_title('hand_kinematics_node joint angles vs simulator truth')
    axes[-1].set_xlabel('time since identification (s)')
    fig.tight_layout()
    fig.savefig(out / 'joint_angles.png', dpi=90)
    plt.close(fig)

    # Marker errors per landmark.
    errors = _landmark_errors(monitor.markers, calibration_path, t_identified_ns)
    with np.errstate(invalid='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)  # all-NaN columns: cluster markers
        mean_err = (np.nanmean(errors, axis=0) * 1e3 if errors is not None
                    else np.full(len(LANDMARKS), np.nan))
        p95_err = (np.nanpercentile(errors, 95, axis=0) * 1e3 if errors is not None
                   else np.full(len(LANDMARKS), np.nan))
    fig, ax = plt.subplots(figsize=(11, 4))
    shown = np.nan_to_num(mean_err)
    ax.bar(range(len(LANDMARKS)), shown, color='C0', label='mean')
    ax.plot(range(len(LANDMARKS)), np.nan_to_num(p95_err), 'k_', ms=12, label='95th pct')
    ax.set_xticks(range(len(LANDMARKS)))
    ax.set_xticklabels(LANDMARKS, rotation=60, fontsize=8)
    ax.set_ylabel('||X - X-hat|| (mm)')
    ax.set_title('marker error per landmark after identification (cluster markers: not '
                 'reconstructed)')
    ax.legend(fontsize=8)
    ax.grid(axis='y', alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / 'marker_errors.png', dpi=90)
    plt.close(fig)

    # Summary.
    lat = np.array([(r - s) * 1e-6 for r, s, _, _ in monitor.joints if s >= t_identified_ns])
    lines = ['hand_kinematics demo summary', '=' * 28, '']
    lines.append(f'rate {args.rate:g} Hz, duration scale {args.duration_scale:g}, '
                 f'ROS_DOMAIN_ID {os.environ.get("ROS_DOMAIN_ID")}')
    lines.append(f'identify: {identify_message}')
    lines.append(f'marker frames received by the demo: {len(monitor.markers)}')
    lines.append(f'joint states received: {len(monitor.joints)} '
                 f'(matched to truth: {len(t)})')
    if len(lat):
        lines.append(f'latency marker stamp -> JointState receipt (ms): p50 '
                     f'{np.percentile(lat, 50):.2f}, p99 {np.percentile(lat, 99):.2f}, max '
                     f'{lat.max():.2f}')
    finite = np.isfinite(mean_err)
    overall = float(np.nanmean(errors) * 1e3) if errors is not None else math.nan
    lines.append(f'identified marker error ||X - X-hat|| (mm): mean {overall:.3f} over '
                 f'{int(finite.sum())} reconstructed landmarks')
    lines.append('marker error per landmark (mm, mean / p95):')
    for name, m, p in zip(LANDMARKS, mean_err, p95_err):
        lines.append(f'  {name:5s} {m:7.3f} / {p:7.3f}' if np.isfinite(m)
                     else f'  {name:5s}     -   (not reconstructed)')
    if monitor.diagnostics:
        lines.append('node /diagnostics marker error mean per digit (mm, last period): '
                     + ', '.join(f'{d} {monitor.diagnostics.get(d, math.nan):.2f}'
                                 for d in DIGITS))
    if len(t):
        err = np.degrees(est - tru)
        with np.errstate(invalid='ignore'):
            rms = np.sqrt(np.nanmean(err ** 2, axis=0))
            mx = np.nanmax(np.abs(err), axis=0)
        lines.append(f'joint angle error vs truth (deg): RMS over all joints '
                     f'{np.sqrt(np.nanmean(err ** 2)):.2f}')
        for j, name in enumerate(JOINTS):
            lines.append(f'  {name:17s} RMS {rms[j]:6.2f}  max {mx[j]:6.2f}')
    lines.append('')
    lines.append('timings (s): ' + ', '.join(f'{k} {v:.1f}' for k, v in timings.items()))
    lines.append(f'files: {out / "joint_angles.png"}, {out / "marker_errors.png"}, '
                 f'{calibration_path}')
    text = '\n'.join(lines) + '\n'
    (out / 'summary.txt').write_text(text, encoding='utf-8')
    return text, overall


def _status_line(monitor, t_elapsed, window_start, n_markers_before, joints_before, names):
    """Return the once-per-second console line."""
    from hand_kinematics.model import DIGITS
    now = time.monotonic()
    rate = (len(monitor.markers) - n_markers_before) / max(now - window_start, 1e-6)
    new = monitor.joints[joints_before:]
    phase = monitor.phases[-1][1] if monitor.phases else '-'
    parts = [f't={t_elapsed:5.1f}s {phase:4s} in {rate:6.1f} Hz']
    if new:
        lat = np.array([(r - s) * 1e-6 for r, s, _, _ in new])
        parts.append(f'lat p50 {np.percentile(lat, 50):5.2f} p99 {np.percentile(lat, 99):5.2f}'
                     ' ms')
    else:
        parts.append('lat    -           ')
    if monitor.diagnostics:
        parts.append('err mm ' + ' '.join(
            f'{d[:2]} {monitor.diagnostics.get(d, math.nan):4.2f}' for d in DIGITS))
    if new:
        receipt, stamp, jnames, pos = new[-1]
        truth = monitor.truth.get(stamp)
        shown = []
        for name in names:
            full = next((n for n in jnames if n.endswith(name)), None)
            if full is None:
                continue
            value = math.degrees(pos[jnames.index(full)])
            if truth is not None and monitor.truth_names and full in monitor.truth_names:
                delta = value - math.degrees(truth[monitor.truth_names.index(full)])
                shown.append(f'{name} {value:6.1f}° (Δ{delta:+5.2f})')
            else:
                shown.append(f'{name} {value:6.1f}°')
        parts.append('  '.join(shown))
    else:
        parts.append('(no joint states yet)')
    return ' | '.join(parts)


def run(args):
    """Run the demo; return the process exit code."""
    out = Path(args.output).resolve()
    out.mkdir(parents=True, exist_ok=True)
    calibration_path = out / 'calibration.yaml'
    for stale in (calibration_path, out / 'calibration.urdf'):
        if stale.exists():
            stale.unlink()  # identify from scratch every run
    _ensure_loopback_environment()
    t_start = time.monotonic()
    timings = {}

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.node import Node

    scale = args.duration_scale
    tasks = ['S1'] + [task for task, _ in DYNAMIC]
    durations = [max(S1_DURATION, REFERENCE_WINDOW + 2.0)] + [d * scale for _, d in DYNAMIC]
    trial_seconds = sum(durations)
    node_params = {'calibration_file': str(calibration_path),
                   'reference_window': REFERENCE_WINDOW,
                   'fast_reader': True}
    sim_params = {'rate': float(args.rate), 'tasks': tasks, 'durations': durations,
                  'noise': 0.0005, 'seed': args.seed,
                  # frame 0 waits for the node's and this monitor's subscriptions
                  'wait_for_subscribers': 2}
    print(f'hand_kinematics demo: ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]} (loopback only), '
          f'{args.rate:g} Hz, trial {"+".join(tasks)} {trial_seconds:.1f} s, report in {out}',
          flush=True)

    children = []
    # No rclpy signal handler: Ctrl-C must raise KeyboardInterrupt here so that the child
    # processes are stopped (rclpy's handler would only shut the context down).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    monitor = _make_monitor(Node, None)()
    executor.add_node(monitor)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        node = ChildProcess(NODE_NAME, 'hand_kinematics.ros.node', node_params,
                            out / 'node.log', params_file=_params_file())
        children.append(node)

        def node_alive():
            if not node.alive():
                raise DemoError(f'{NODE_NAME} exited with code {node.proc.returncode}:\n'
                                f'{node.log_tail()}', EXIT_NOT_UP)

        if not _wait(lambda: monitor.identify.service_is_ready(), 30.0, abort=node_alive):
            raise DemoError(f'{NODE_NAME} did not come up within 30 s (no '
                            f'/{NODE_NAME}/identify service); its log:\n{node.log_tail()}',
                            EXIT_NOT_UP)
        timings['node up'] = time.monotonic() - t_start
        print(f'[demo] {NODE_NAME} is up (pid {node.pid}) after {timings["node up"]:.1f} s',
              flush=True)
        _check_domain_is_ours(monitor)
        sim = ChildProcess(SIM_NAME, 'hand_kinematics.ros.simulator_node', sim_params,
                           out / 'simulator.log')
        children.append(sim)

        def sim_alive():
            node_alive()
            if not sim.alive():
                raise DemoError(f'{SIM_NAME} exited with code {sim.proc.returncode}:\n'
                                f'{sim.log_tail()}', EXIT_NOT_UP)

        if not _wait(lambda: any(p == 'S1' for _, p in monitor.phases) and monitor.markers,
                     30.0, abort=sim_alive):
            raise DemoError(f'no markers from {SIM_NAME} within 30 s; its log:\n'
                            f'{sim.log_tail()}', EXIT_NOT_UP)
        timings['simulator up'] = time.monotonic() - t_start
        print(f'[demo] {SIM_NAME} streaming (pid {sim.pid}); S1 (hand still and flat) for '
              f'{durations[0]:.1f} s', flush=True)

        # Identify once S1 has run for the reference window plus a margin, timed by the
        # marker stamps (frame 0 is the start of S1: the simulator waits for subscribers).
        s1_start = monitor.markers[0][0]
        _wait(lambda: monitor.markers[-1][0] - s1_start >= (REFERENCE_WINDOW + 0.5) * 1e9,
              10.0, abort=sim_alive)
        future = monitor.identify.call_async(monitor.trigger_request())
        if not _wait(future.done, 20.0, abort=node_alive):
            raise DemoError(f'/{NODE_NAME}/identify did not answer within 20 s',
                            EXIT_IDENTIFY)
        answer = future.result()
        print(f'[demo] /{NODE_NAME}/identify -> success={answer.success}: {answer.message}',
              flush=True)
        if not answer.success:
            raise DemoError(f'identification failed: {answer.message}', EXIT_IDENTIFY)
        t_identified_ns = time.time_ns()
        timings['identified'] = time.monotonic() - t_start

        # One line per second until the simulator says 'done'.
        window_start = time.monotonic()
        marks, joints = len(monitor.markers), len(monitor.joints)
        deadline = time.monotonic() + trial_seconds + 30.0
        while time.monotonic() < deadline:
            time.sleep(max(0.0, window_start + 1.0 - time.monotonic()))
            sim_alive_or_done = sim.alive() or monitor.phases[-1][1] == 'done'
            if not sim_alive_or_done:
                sim_alive()
            node_alive()
            print(_status_line(monitor, time.monotonic() - t_start, window_start, marks,
                               joints, SHOWN_JOINTS), flush=True)
            window_start = time.monotonic()
            marks, joints = len(monitor.markers), len(monitor.joints)
            if monitor.phases and monitor.phases[-1][1] == 'done':
                break
        time.sleep(0.3)  # last messages in flight
        timings['trial done'] = time.monotonic() - t_start
        if not any(s >= t_identified_ns - 10**9 for _, s, _, _ in monitor.joints):
            raise DemoError(f'{NODE_NAME} published no joint_states after identification; '
                            f'its log:\n{node.log_tail()}', EXIT_NO_OUTPUT)
        for child in reversed(children):
            child.stop()
        children = []
        timings['total'] = time.monotonic() - t_start
        text, overall = _write_report(out, monitor, t_identified_ns, calibration_path,
                                      answer.message, timings, args)
        print(text, end='')
        print(f'[demo] report written to {out} (joint_angles.png, marker_errors.png, '
              f'summary.txt) in {time.monotonic() - t_start:.1f} s', flush=True)
        return 0
    except DemoError as exc:
        print(f'[demo] FAILED: {exc}', file=sys.stderr, flush=True)
        return exc.code
    except KeyboardInterrupt:
        print('[demo] interrupted; stopping the nodes', file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    finally:
        for child in reversed(children):
            child.stop()
        executor.shutdown(timeout_sec=1.0)
        monitor.destroy_node()
        rclpy.try_shutdown()
        spinner.join(timeout=2.0)


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='python -m hand_kinematics.tools.demo',
        description='Simulated mocap -> hand_kinematics_node -> joint angles, over loopback '
                    'DDS, with a report (PNG figures and summary.txt).')
    parser.add_argument('--duration-scale', type=float, default=1.0, metavar='F',
                        help='scale of the dynamic phases D1-D3 (6, 8, 8 s at 1.0; S1 stays '
                             f'{S1_DURATION:g} s)')
    parser.add_argument('--rate', type=float, default=100.0, metavar='HZ',
                        help='mocap frame rate (Hz, default 100)')
    parser.add_argument('--output', default='demo_report', metavar='DIR',
                        help='report folder (default ./demo_report)')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed (default 0)')
    return parser


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    """Command-line entry point; return the exit code."""
    args = build_parser().parse_args(argv)
    # SIGTERM stops the children as cleanly as Ctrl-C does.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    if not args.duration_scale > 0.0:
        build_parser().error('--duration-scale must be positive')
    if not 1.0 <= args.rate <= 5000.0:
        build_parser().error('--rate must be in [1, 5000] Hz')
    return run(args)


if __name__ == '__main__':
    raise SystemExit(main())
