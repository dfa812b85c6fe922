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
End-to-end demo: a simulated subject -> mocap -> hand_kinematics_node, over loopback DDS.

Run through ``bash scripts/demo.sh`` (which builds the venv and sources the loopback
environment), or ``python -m hand_kinematics.tools.demo [options]`` in an already prepared
shell (``--help`` lists the options).

The simulated subject is by default a ``simulator.random_subject`` (seeded by ``--seed``):
every bone deviates from the anthropometric table (6 % standard deviation) and every skin
offset from the packaged default, as a real person's do. The node is given the true hand
length plus a ruler error (``--ruler-error``, +2 mm). ``--subject table`` plays the hand
that matches the tables instead.

What it does:

1. starts ``hand_kinematics_node`` in its own process, with ``calibration_file`` in the
   output folder (so nothing is written to ``~/.ros``), and waits for its services;
2. starts the mocap simulator (``hand_kinematics.ros.simulator_node``) in another process
   with the whole session as one trial; its ``HOLD`` phases keep the hand still and flat until
   this demo calls the simulator's ``~/advance``, so every service call lands where it
   belongs:

   - ``S1`` (still, flat), then ``~/identify`` (table-based calibration);
   - judging phase ``D2`` + ``ROM`` with the table-based calibration;
   - ``~/start_recording``, the calibration protocol ``MCP CURL SPREAD THUMB``, then
     ``~/stop_recording``: the node identifies the subject from motion (bundle adjustment in
     its worker thread) while the hand rests and the stream keeps flowing;
   - the same judging phase with the motion-identified calibration;
   - with ``--refine-steps N`` (default the refinement's default), ``refine_steps := N`` on
     the node and the judging phase once more;

3. prints one line per second: phase, calibration in use, input rate, latency (marker stamp
   -> JointState receipt, same clock), the node's per-digit marker error from
   ``/diagnostics``, and the CoR and joint-angle errors against the simulator's truth;
4. prints and writes a report folder: ``summary.txt`` (with the comparison table of the
   calibrations, judged on the same kind of motion), ``joint_angles.png`` (estimated vs
   truth over time), ``marker_errors.png`` and ``cor_errors.png`` (per landmark and per CoR,
   per calibration), the calibrations (``calibration_table.yaml``, ``calibration.yaml`` =
   the motion-identified one) and the node's URDF.

Everything judged is the node's own output, received over DDS: joint angles from
``joint_states``, CoRs from ``/tf`` (``{marker frame} -> {prefix}bh -> {prefix}cor_*``),
marker errors ``||X - X-hat||`` from ``~/markers_estimated`` (at most
``markers_estimated_rate`` Hz); the truth is the simulator's ``~/truth/joint_states``,
``~/truth/cors`` and ``~/truth/subject``.

Exit codes: 0 success; 2 the node or the simulator did not come up (or refused a request);
3 an identification failed; 4 no joint states after identification; 130 interrupted.
"""

import argparse
import math
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import List, Optional, Sequence
import warnings

import numpy as np

#: Joint shown every second (with its value and error).
SHOWN_JOINT = 'index_pip_flex'
#: Joints of the joint-angle figure.
PLOTTED_JOINTS = ('index_pip_flex', 'middle_mcp_flex', 'thumb_cmc_flex', 'little_pip_flex')
#: The finger PIP and DIP flexions (the "PIP/DIP" error).
PIP_DIP_JOINTS = tuple(f'{f}_{j}_flex' for f in ('index', 'middle', 'ring', 'little')
                       for j in ('pip', 'dip'))
#: Landmarks the model reconstructs (X-hat); the others are {BH}/{BT} cluster markers. The
#: node's ``~/markers_estimated`` lists the finite X-hat points in ``LANDMARKS`` order.
CLUSTER_ONLY = ('BH0', 'BHx', 'BHy', 'BTx', 'BTy')
NODE_NAME = 'hand_kinematics_node'
SIM_NAME = 'mocap_simulator'
PREFIX = 'rh_'
REFERENCE_WINDOW = 1.0  # s
DIAGNOSTICS_PERIOD = 1.0  # s, the node's /diagnostics period
S1_DURATION = 2.0  # s: the reference window plus a margin; the HOLD after it keeps S1
HOLD_DURATION = 0.3  # s, the least hold
#: The judging phase: (task, duration at --duration-scale 1 (s), shortest duration (s)).
JUDGING = (('D2', 8.0, 2.0), ('ROM', 15.0, 3.0))
#: The calibration protocol (simulator.PROTOCOL_TASKS) with its durations at scale 1 (s).
PROTOCOL = (('MCP', 16.0), ('CURL', 16.0), ('SPREAD', 8.0), ('THUMB', 12.0))
DEFAULT_DURATION_SCALE = 0.6
#: Bone deviation of the random subject (relative standard deviation per bone).
BONE_SD = 0.06
#: Default ruler error of the hand length given to the node (mm).
RULER_ERROR_MM = 2.0
#: Longest wait for the identification from motion (s).
MOTION_TIMEOUT = 900.0
#: The node process gets this BLAS thread count (1) unless the environment sets it: on a
#: small machine, OpenBLAS threads spinning against the simulator, the monitor and the node's
#: own stream slow the bundle adjustment several times and stall the stream.
BLAS_THREADS_VARIABLE = 'OPENBLAS_NUM_THREADS'

#: Calibration groups of the comparison: key -> label.
GROUP_LABELS = {'table': 'table-based (~/identify)',
                'motion': 'motion-identified (~/stop_recording)',
                'refined': 'motion + refine_steps {n}'}

EXIT_NOT_UP, EXIT_IDENTIFY, EXIT_NO_OUTPUT, EXIT_INTERRUPTED = 2, 3, 4, 130


class DemoError(Exception):
    """A demo failure with its exit code."""

    def __init__(self, message, code):
        super().__init__(message)
        self.code = code


class Phase:
    """
    One phase of the simulated session.

    Parameters
    ----------
    task : str
        Simulator task (``S1``, ``D2``, ..., ``HOLD``).
    duration : float
        Duration (s); for ``HOLD`` the least hold.
    group : str or None
        Calibration group judged in this phase (a key of ``GROUP_LABELS``), or None.
    action : str or None
        What the demo does while a ``HOLD`` holds: ``identify``, ``start``, ``stop`` or
        ``refine``; the demo then calls the simulator's ``~/advance``.
    role : str
        What the phase is, for the console.

    """

    def __init__(self, task, duration, group=None, action=None, role=''):
        self.task = task
        self.duration = float(duration)
        self.group = group
        self.action = action
        self.role = role


def session_plan(duration_scale: float, refine_steps: int) -> List[Phase]:
    """
    Return the phases of the demo session.

    Parameters
    ----------
    duration_scale : float
        Scale of the judging and protocol durations (the judging tasks have a floor).
    refine_steps : int
        Refinement steps of the last judging phase; 0 leaves that phase out.

    Returns
    -------
    list of Phase

    """
    def judging(group):
        return [Phase(task, max(floor, d * duration_scale), group=group,
                      role=f'judging, {group}') for task, d, floor in JUDGING]

    plan = [Phase('S1', S1_DURATION, role='reference posture, still and flat'),
            Phase('HOLD', HOLD_DURATION, action='identify', role='hand still and flat')]
    plan += judging('table')
    plan.append(Phase('HOLD', HOLD_DURATION, action='start', role='hand still and flat'))
    plan += [Phase(task, d * duration_scale, role='calibration protocol, recorded')
             for task, d in PROTOCOL]
    plan.append(Phase('HOLD', HOLD_DURATION, action='stop', role='hand still and flat'))
    plan += judging('motion')
    if refine_steps:
        plan.append(Phase('HOLD', HOLD_DURATION, action='refine', role='hand still and flat'))
        plan += judging('refined')
    return plan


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

    def __init__(self, name, module, params, log_path, params_file=None, env=None):
        self.name = name
        self.log_path = Path(log_path)
        argv = [sys.executable, '-u', '-m', module, *_ros_args(params)]
        if params_file is not None:
            argv[argv.index('--ros-args') + 1:argv.index('--ros-args') + 1] = [
                '--params-file', str(params_file)]
        self._log = open(self.log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     env=env)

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


def _node_environment():
    """Return the node process's environment and what it says about BLAS threads."""
    env = dict(os.environ)
    if env.get(BLAS_THREADS_VARIABLE):
        return env, f'{BLAS_THREADS_VARIABLE}={env[BLAS_THREADS_VARIABLE]} (from the environment)'
    env[BLAS_THREADS_VARIABLE] = '1'
    return env, (f'{BLAS_THREADS_VARIABLE}=1 (the bundle adjustment and the stream share the '
                 'cores with the simulator and this monitor; set it to override)')


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _rotate(quaternions, vectors):
    """Rotate ``vectors`` (..., 3) by unit ``quaternions`` (..., 4), ROS order x, y, z, w."""
    u = quaternions[..., :3]
    w = quaternions[..., 3:4]
    t = 2.0 * np.cross(u, vectors)
    return vectors + w * t + np.cross(u, t)


def _make_monitor(rclpy_node_cls):
    """Build the monitor node class (imports deferred until the environment is set)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from hand_kinematics.model import CORS, LANDMARKS
    from hand_kinematics.ros.marker_reader import parse_marker_array
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    cor_children = {f'{PREFIX}cor_{c}': k for k, c in enumerate(CORS)}
    bh_child = f'{PREFIX}bh'
    reconstructed = [LANDMARKS.index(n) for n in LANDMARKS if n not in CLUSTER_ONLY]

    class DemoMonitor(rclpy_node_cls):
        """Collect the node's outputs and the simulator's truth (append-only)."""

        def __init__(self):
            super().__init__('hand_kinematics_demo')
            self.markers = []      # stamp_ns of every marker frame
            self.joints = []       # (receipt_ns, stamp_ns, names, positions)
            self.truth = {}        # stamp_ns -> joint positions (26,)
            self.truth_names = None
            self.truth_cors = {}   # stamp_ns -> (15, 3)
            self.tf = []           # (stamp_ns, bh pose (7,), CoR poses (15, 7), NaN if absent)
            self.estimated = []    # (stamp_ns, ||X - X-hat|| (25,), NaN if not reconstructed)
            self.estimated_bad = 0  # ~/markers_estimated messages that could not be matched
            self.phases = []       # (receipt_ns, phase)
            self.subject = None    # YAML text of ~/truth/subject
            self.diagnostics = {}  # digit -> mean marker error (mm), latest period
            self.node_status = {}
            self.node_history = []  # (receipt_ns, node status values) of every period
            self._parse = parse_marker_array
            self.create_subscription(MarkerArray, 'markers', self.on_markers, 1000, raw=True)
            self.create_subscription(JointState, 'joint_states', self.on_joint_state, 1000)
            self.create_subscription(JointState, f'/{SIM_NAME}/truth/joint_states',
                                     self.on_truth, 1000)
            self.create_subscription(MarkerArray, f'/{SIM_NAME}/truth/cors',
                                     self.on_truth_cors, 1000, raw=True)
            self.create_subscription(TFMessage, '/tf', self.on_tf, 1000)
            self.create_subscription(MarkerArray, f'/{NODE_NAME}/markers_estimated',
                                     self.on_estimated, 100)
            latched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, f'/{SIM_NAME}/phase', self.on_phase, latched)
            self.create_subscription(String, f'/{SIM_NAME}/truth/subject', self.on_subject,
                                     latched)
            self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 10)
            self.node_services = {
                name: self.create_client(Trigger, f'/{NODE_NAME}/{name}')
                for name in ('identify', 'start_recording', 'stop_recording')}
            self.advance = self.create_client(Trigger, f'/{SIM_NAME}/advance')
            self.set_parameters = self.create_client(SetParameters,
                                                     f'/{NODE_NAME}/set_parameters')
            self.trigger_request = Trigger.Request
            self.set_parameters_request = SetParameters.Request

        def on_markers(self, buf):
            parsed = self._parse(buf)
            self.markers.append(parsed.stamp_sec * 1_000_000_000 + parsed.stamp_nanosec)

        def on_joint_state(self, msg):
            self.joints.append((time.time_ns(), _stamp_ns(msg.header.stamp), tuple(msg.name),
                                np.array(msg.position, dtype=float)))

        def on_truth(self, msg):
            if self.truth_names is None:
                self.truth_names = list(msg.name)
            self.truth[_stamp_ns(msg.header.stamp)] = np.array(msg.position, dtype=float)

        def on_truth_cors(self, buf):
            parsed = self._parse(buf)
            stamp = parsed.stamp_sec * 1_000_000_000 + parsed.stamp_nanosec
            self.truth_cors[stamp] = parsed.positions

        def on_tf(self, msg):
            bh, cors, stamp = None, None, None
            for tf in msg.transforms:
                child = tf.child_frame_id
                t, r = tf.transform.translation, tf.transform.rotation
                if child == bh_child:
                    bh = np.array((t.x, t.y, t.z, r.x, r.y, r.z, r.w))
                    stamp = _stamp_ns(tf.header.stamp)
                elif child in cor_children:
                    if cors is None:
                        cors = np.full((len(CORS), 7), np.nan)
                    cors[cor_children[child]] = (t.x, t.y, t.z, r.x, r.y, r.z, r.w)
            if bh is not None and cors is not None:
                self.tf.append((stamp, bh, cors))

        def on_estimated(self, msg):
            points = {m.ns: np.array([(p.x, p.y, p.z) for p in m.points]).reshape(-1, 3)
                      for m in msg.markers}
            measured, estimated = points.get('measured'), points.get('estimated')
            if (measured is None or estimated is None or len(measured) != len(LANDMARKS)
                    or len(estimated) != len(reconstructed)):
                self.estimated_bad += 1  # some markers missing: not matched by position
                return
            errors = np.full(len(LANDMARKS), np.nan)
            errors[reconstructed] = np.linalg.norm(measured[reconstructed] - estimated,
                                                   axis=1)
            self.estimated.append((_stamp_ns(msg.markers[0].header.stamp), errors))

        def on_phase(self, msg):
            self.phases.append((time.time_ns(), msg.data))

        def on_subject(self, msg):
            self.subject = msg.data

        def on_diagnostics(self, msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if status.name == 'hand_kinematics: node':
                    self.node_status = values
                    self.node_history.append((time.time_ns(), values))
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


class Judged:
    """
    Errors of the node's outputs against the simulator's truth over some frames.

    Attributes
    ----------
    joints : ndarray, shape (N, 26)
        Joint angle errors (deg), ``JOINTS`` order; NaN where the node sent no angle.
    joint_t : ndarray, shape (N,)
        Stamps (s) of those JointStates.
    cors : ndarray, shape (M, 15)
        CoR position errors ``||x - x_true||`` (mm), ``CORS`` order; NaN where absent.
    cor_t : ndarray, shape (M,)
        Stamps (s) of those TF messages.
    markers : ndarray, shape (K, 25)
        ``||X - X-hat||`` (mm) from ``~/markers_estimated``; NaN where not reconstructed.
    latency : ndarray, shape (N,)
        Marker stamp -> JointState receipt (ms).
    sent : int
        Marker frames the simulator sent over the same stamps (as this demo received them).

    """

    def __init__(self, joints, joint_t, cors, cor_t, markers, latency, sent):
        self.joints = joints
        self.joint_t = joint_t
        self.cors = cors
        self.cor_t = cor_t
        self.markers = markers
        self.latency = latency
        self.sent = sent

    def output_fraction(self):
        """Return the fraction of the marker frames sent that got a JointState (judged)."""
        return len(self.joints) / self.sent if self.sent else math.nan

    def latency_percentile(self, q):
        """Return the ``q``-th percentile of the latency (ms), NaN without JointStates."""
        return float(np.percentile(self.latency, q)) if len(self.latency) else math.nan

    @staticmethod
    def _rms(values):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            return float(np.sqrt(np.nanmean(values ** 2))) if values.size else math.nan

    def joint_rms(self, names=None):
        """Return the RMS joint angle error (deg) over ``names`` (default all joints)."""
        from hand_kinematics.model import JOINTS
        cols = [JOINTS.index(n) for n in names] if names else slice(None)
        return self._rms(self.joints[:, cols])

    def cor_rms(self):
        """Return the RMS CoR error (mm) over every CoR and frame."""
        return self._rms(self.cors)

    def marker_rms(self):
        """Return the RMS marker error ``||X - X-hat||`` (mm) over reconstructed markers."""
        return self._rms(self.markers)


def _in_windows(stamp, windows):
    return windows is None or any(a <= stamp < b for a, b in windows)


def judge(monitor, windows=None, since=(0, 0, 0, 0)):
    """
    Return the Judged errors of the frames whose stamps fall in ``windows``.

    Parameters
    ----------
    monitor : DemoMonitor
        What the demo received.
    windows : sequence of (int, int) or None
        ``[start, end)`` stamp intervals (ns); None = every frame.
    since : tuple of int
        Start indices into ``monitor.joints``, ``monitor.tf``, ``monitor.estimated`` and
        ``monitor.markers``.

    Returns
    -------
    Judged

    """
    from hand_kinematics.model import JOINTS
    rows, stamps, latency = [], [], []
    truth_names = monitor.truth_names
    columns = {}
    for receipt, stamp, names, positions in monitor.joints[since[0]:]:
        truth = monitor.truth.get(stamp)
        if truth is None or truth_names is None or not _in_windows(stamp, windows):
            continue
        if names not in columns:
            est = [i for i, n in enumerate(names) if n[len(PREFIX):] in JOINTS]
            columns[names] = (est, [JOINTS.index(names[i][len(PREFIX):]) for i in est],
                              [truth_names.index(names[i]) for i in est])
        est, out, tru = columns[names]
        row = np.full(len(JOINTS), np.nan)
        row[out] = np.degrees(positions[est] - truth[tru])
        rows.append(row)
        stamps.append(stamp * 1e-9)
        latency.append((receipt - stamp) * 1e-6)
    cor_rows, cor_t = [], []
    for stamp, bh, cors in monitor.tf[since[1]:]:
        truth = monitor.truth_cors.get(stamp)
        if truth is None or not _in_windows(stamp, windows):
            continue
        world = bh[:3] + _rotate(bh[3:], cors[:, :3])
        cor_rows.append(np.linalg.norm(world - truth, axis=1) * 1e3)
        cor_t.append(stamp * 1e-9)
    marker_rows = [errors * 1e3 for stamp, errors in monitor.estimated[since[2]:]
                   if _in_windows(stamp, windows)]
    sent = sum(1 for stamp in monitor.markers[since[3]:] if _in_windows(stamp, windows))
    n_joints, n_cors = len(JOINTS), 15
    return Judged(np.array(rows).reshape(-1, n_joints), np.array(stamps),
                  np.array(cor_rows).reshape(-1, n_cors), np.array(cor_t),
                  np.array(marker_rows).reshape(-1, 25), np.array(latency), sent)


def _phase_windows(monitor, plan):
    """Return ``[(phase index, start ns, end ns)]`` of the phases received so far."""
    received = [(t, p) for t, p in monitor.phases]
    out = []
    for i, (t, _) in enumerate(received):
        if i >= len(plan):
            break
        end = received[i + 1][0] if i + 1 < len(received) else time.time_ns()
        out.append((i, t, end))
    return out


def _group_windows(monitor, plan, group):
    return [(a, b) for i, a, b in _phase_windows(monitor, plan) if plan[i].group == group]


def _node_processing(monitor, plan, results):
    """Return ``{group: median of the node's per-period processing p50 (ms)}``."""
    out = {}
    for group in results:
        windows = _group_windows(monitor, plan, group)
        values = []
        for receipt, status in monitor.node_history:
            # A period's status arrives at its end: keep the periods inside a window.
            if any(a + DIAGNOSTICS_PERIOD * 1e9 <= receipt <= b for a, b in windows):
                try:
                    values.append(float(status.get('latency p50 (ms)')))
                except (TypeError, ValueError):
                    pass
        values = [v for v in values if math.isfinite(v)]
        if values:
            out[group] = float(np.median(values))
    return out


def subject_summary(subject_yaml, node_hand_length):
    """
    Return a one-paragraph description of the simulated subject against the tables.

    Parameters
    ----------
    subject_yaml : str
        The simulator's ``~/truth/subject``.
    node_hand_length : float
        The hand length given to the node (m).

    Returns
    -------
    str

    """
    import yaml
    from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
    from hand_kinematics.model.offsets import default_offsets
    truth = yaml.safe_load(subject_yaml)
    hl = float(truth['hand_length'])
    table = bone_lengths_from_hand_length(hl)
    dev = np.array([truth['bone_lengths'][d][b] / table[d][b] - 1.0
                    for d in table for b in table[d]])
    defaults = default_offsets()
    doff = np.array([truth['offsets'][c] - defaults[c] for c in defaults])
    tilts = truth.get('axis_tilts') or {}
    tilt = (f'; joint axes tilted (largest {np.degrees(np.abs(list(tilts.values())).max()):.1f}'
            ' deg)' if tilts else '; ideal joint axes')
    kind = truth['subject']
    who = (f'random subject (seed {truth["subject_seed"]})' if kind == 'random'
           else 'the hand of the anthropometric table')
    return (f'simulated subject: {who}: bones differ from the table by RMS '
            f'{np.sqrt(np.mean(dev ** 2)) * 100:.1f} % (largest {np.abs(dev).max() * 100:.1f} '
            f'%), skin offsets from the defaults by RMS {np.sqrt(np.mean(doff ** 2)) * 1e3:.2f}'
            f' mm{tilt}; true hand length {hl * 1e3:.1f} mm, given to the node as '
            f'{node_hand_length * 1e3:.1f} mm (ruler error {(node_hand_length - hl) * 1e3:+.1f}'
            ' mm)')


def comparison_table(results, refine_steps):
    """
    Return the comparison of the calibrations as text lines.

    Parameters
    ----------
    results : dict
        ``{group: Judged}`` in the order to print.
    refine_steps : int
        Steps of the refined group (for its label).

    Returns
    -------
    list of str

    """
    lines = [f'{"calibration":38s} {"frames":>7s} {"CoR RMS":>8s} {"PIP/DIP RMS":>12s} '
             f'{"joints RMS":>11s} {"marker RMS":>11s} {"output":>7s} {"latency p50/p99":>16s}',
             f'{"":38s} {"":>7s} {"(mm)":>8s} {"(deg)":>12s} {"(deg)":>11s} {"(mm)":>11s} '
             f'{"":>7s} {"(ms)":>16s}']
    for group, judged in results.items():
        label = GROUP_LABELS[group].format(n=refine_steps)
        note = ' (marker: fitted residual)' if group == 'refined' else ''
        latency = (f'{judged.latency_percentile(50):.1f} / '
                   f'{judged.latency_percentile(99):.1f}')
        lines.append(f'{label:38s} {len(judged.joints):7d} {judged.cor_rms():8.2f} '
                     f'{judged.joint_rms(PIP_DIP_JOINTS):12.2f} {judged.joint_rms():11.2f} '
                     f'{judged.marker_rms():11.2f} {judged.output_fraction() * 100:6.0f}% '
                     f'{latency:>16s}{note}')
    return lines


_GROUP_COLOURS = {'table': 'C3', 'motion': 'C0', 'refined': 'C2'}


def _write_report(out, monitor, plan, results, session, timings, args):
    """Write the figures and summary.txt; return the summary text."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from hand_kinematics.model import CORS, DIGITS, JOINTS, LANDMARKS

    refine = args.refine_steps
    labels = {g: GROUP_LABELS[g].format(n=refine) for g in results}
    everything = judge(monitor)
    t0 = monitor.markers[0] * 1e-9 if monitor.markers else 0.0

    # Joint angles over time (estimated vs truth), then the errors in 1 s bins; the judging
    # phases shaded by calibration.
    est_t, est, tru = [], [], []
    truth_names = monitor.truth_names or []
    for _, stamp, names, positions in monitor.joints:
        truth = monitor.truth.get(stamp)
        if truth is None:
            continue
        est_t.append(stamp * 1e-9 - t0)
        est.append([positions[names.index(PREFIX + j)] if PREFIX + j in names else np.nan
                    for j in PLOTTED_JOINTS])
        tru.append([truth[truth_names.index(PREFIX + j)] for j in PLOTTED_JOINTS])
    est_t = np.array(est_t)
    est = np.degrees(np.array(est).reshape(-1, len(PLOTTED_JOINTS)))
    tru = np.degrees(np.array(tru).reshape(-1, len(PLOTTED_JOINTS)))
    windows = _phase_windows(monitor, plan)
    n_panels = len(PLOTTED_JOINTS) + 2
    fig, axes = plt.subplots(n_panels, 1, figsize=(12, 1.8 * n_panels), sharex=True)
    for j, name in enumerate(PLOTTED_JOINTS):
        ax = axes[j]
        if len(est_t):
            ax.plot(est_t, tru[:, j], 'k--', lw=0.8, label='truth')
            ax.plot(est_t, est[:, j], 'C1', lw=0.8, label='node')
        ax.set_ylabel(f'{name}\n(deg)', fontsize=8)
    for ax, (t, values, ylabel) in zip(axes[len(PLOTTED_JOINTS):], (
            (everything.cor_t, everything.cors, 'CoR error\nRMS (mm)'),
            (everything.joint_t, everything.joints[:, [JOINTS.index(n)
                                                       for n in PIP_DIP_JOINTS]],
             'PIP/DIP error\nRMS (deg)'))):
        if len(t):
            bins = np.floor(t - t0).astype(int)
            centres, rms = [], []
            with warnings.catch_warnings():
                warnings.simplefilter('ignore', RuntimeWarning)
                for k in np.unique(bins):
                    centres.append(k + 0.5)
                    rms.append(np.sqrt(np.nanmean(values[bins == k] ** 2)))
            ax.plot(centres, rms, 'C0.-', lw=0.8, ms=3)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.set_ylim(bottom=0.0)
    for ax in axes:
        ax.grid(alpha=0.3)
        for i, a, b in windows:
            if plan[i].group:
                ax.axvspan(a * 1e-9 - t0, b * 1e-9 - t0, color=_GROUP_COLOURS[plan[i].group],
                           alpha=0.08, lw=0)
    for i, a, b in windows:
        if plan[i].task != 'HOLD':
            axes[0].text(a * 1e-9 - t0, 1.03, plan[i].task, fontsize=7, rotation=30,
                         transform=axes[0].get_xaxis_transform())
    axes[0].legend(loc='upper right', fontsize=7)
    axes[-1].set_xlabel('time since the first marker frame (s); shaded: judging phases '
                        '(red table-based, blue motion-identified, green refined)')
    fig.tight_layout()
    fig.savefig(out / 'joint_angles.png', dpi=80)
    plt.close(fig)

    # Marker and CoR errors per landmark / CoR, per calibration.
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        marker_mean = {g: np.nanmean(r.markers, axis=0) if len(r.markers)
                       else np.full(len(LANDMARKS), np.nan) for g, r in results.items()}
        cor_rms = {g: np.sqrt(np.nanmean(r.cors ** 2, axis=0)) if len(r.cors)
                   else np.full(len(CORS), np.nan) for g, r in results.items()}
    shown = [i for i, n in enumerate(LANDMARKS) if n not in CLUSTER_ONLY]
    for name, values, ticks, ylabel, title in (
            ('marker_errors.png', {g: v[shown] for g, v in marker_mean.items()},
             [LANDMARKS[i] for i in shown], 'mean ||X - X-hat|| (mm)',
             'marker error per landmark on the judging phases (cluster markers are not '
             'reconstructed; refined: a fitted residual)'),
            ('cor_errors.png', cor_rms, list(CORS), 'RMS CoR error (mm)',
             'CoR error against the truth per CoR on the judging phases')):
        fig, ax = plt.subplots(figsize=(12, 4))
        width = 0.8 / max(1, len(values))
        for k, (group, v) in enumerate(values.items()):
            ax.bar(np.arange(len(ticks)) + (k - (len(values) - 1) / 2) * width,
                   np.nan_to_num(v), width, color=_GROUP_COLOURS[group], label=labels[group])
        ax.set_xticks(range(len(ticks)))
        ax.set_xticklabels(ticks, rotation=60, fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
        ax.grid(axis='y', alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / name, dpi=80)
        plt.close(fig)

    # Summary.
    lines = ['hand_kinematics demo summary', '=' * 28, '']
    lines.append(f'rate {args.rate:g} Hz, duration scale {args.duration_scale:g}, seed '
                 f'{args.seed}, subject {args.subject}, ROS_DOMAIN_ID '
                 f'{os.environ.get("ROS_DOMAIN_ID")}')
    lines.append(session['subject'])
    lines.append('session: ' + ' '.join(p.task for p in plan))
    for name, message in session['answers']:
        lines.append(f'{name}: {message}')
    lines.append('')
    judged_on = ' + '.join(task for task, _, _ in JUDGING)
    lines.append(f'comparison on the judging phases ({judged_on}, the same kind of motion '
                 "for every calibration), errors against the simulator's truth:")
    lines += ['  ' + line for line in comparison_table(results, refine)]
    lines.append('  (frames: JointStates judged; CoR: all 15 CoRs from /tf; PIP/DIP: the 8 '
                 'finger PIP and DIP flexions; joints: all 26; marker: ||X - X-hat|| from '
                 '~/markers_estimated; output: marker frames sent that got a JointState; '
                 'latency: marker stamp -> JointState receipt)')
    processing = _node_processing(monitor, plan, results)
    if processing:
        period = 1e3 / args.rate
        lines.append(f'  node processing time per frame (its /diagnostics latency p50, median '
                     f'over the periods; frame period {period:.1f} ms): ' + ', '.join(
                         f'{labels[g]} {v:.2f} ms' for g, v in processing.items()))
        slow = [g for g, v in processing.items() if v > period]
        for g in slow:
            lines.append(f'  note: {labels[g]}: the node needs more than the frame period per '
                         'frame, so its input queue (qos_depth frames) fills: outputs lag and '
                         'frames are dropped (see output and latency)')
    lines.append('')
    lines.append(f'marker frames received by the demo: {len(monitor.markers)}; joint states: '
                 f'{len(monitor.joints)} (matched to truth: {len(everything.joints)}); TF '
                 f'frames: {len(monitor.tf)}; ~/markers_estimated: {len(monitor.estimated)}')
    lat = everything.latency
    if len(lat):
        lines.append(f'latency marker stamp -> JointState receipt (ms), whole session: p50 '
                     f'{np.percentile(lat, 50):.2f}, p99 {np.percentile(lat, 99):.2f}, max '
                     f'{lat.max():.2f}')
    busy = session.get('motion_window')
    if busy:
        during = judge(monitor, [busy])
        n = sum(1 for s in monitor.markers if busy[0] <= s < busy[1])
        seconds = (busy[1] - busy[0]) * 1e-9
        if len(during.latency):
            lines.append(f'while the node identified from motion ({seconds:.1f} s): input '
                         f'{n / max(seconds, 1e-9):.1f} Hz, {len(during.latency)} joint states, '
                         f'latency p50 {np.percentile(during.latency, 50):.2f}, p99 '
                         f'{np.percentile(during.latency, 99):.2f}, max '
                         f'{during.latency.max():.2f} ms')
    if monitor.diagnostics:
        lines.append('node /diagnostics marker error mean per digit (mm, last period): '
                     + ', '.join(f'{d} {monitor.diagnostics.get(d, math.nan):.2f}'
                                 for d in DIGITS))
    lines.append('')
    lines.append('joint angle error RMS per joint (deg): ' + ', '.join(
        labels[g] for g in results))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        per_joint = {g: np.sqrt(np.nanmean(r.joints ** 2, axis=0)) if len(r.joints)
                     else np.full(len(JOINTS), np.nan) for g, r in results.items()}
    for j, name in enumerate(JOINTS):
        lines.append(f'  {name:17s} ' + ' '.join(f'{per_joint[g][j]:7.2f}' for g in results))
    lines.append('CoR error RMS per CoR (mm): ' + ', '.join(labels[g] for g in results))
    for c, name in enumerate(CORS):
        lines.append(f'  {name:17s} ' + ' '.join(f'{cor_rms[g][c]:7.2f}' for g in results))
    lines.append('')
    lines.append('timings (s): ' + ', '.join(f'{k} {v:.1f}' for k, v in timings.items()))
    files = ['joint_angles.png', 'marker_errors.png', 'cor_errors.png', 'summary.txt']
    files += [p.name for p in session['calibrations']]
    lines.append(f'files in {out}: ' + ', '.join(files))
    text = '\n'.join(lines) + '\n'
    (out / 'summary.txt').write_text(text, encoding='utf-8')
    return text


def _status_line(monitor, t_elapsed, phase, calibration, window_start, since, extra=''):
    """Return the once-per-second console line (``since``: indices at the last line)."""
    from hand_kinematics.model import DIGITS
    now = time.monotonic()
    rate = (len(monitor.markers) - since[3]) / max(now - window_start, 1e-6)
    judged = judge(monitor, since=since)
    parts = [f't={t_elapsed:5.1f}s {phase:6s} {calibration:7s} in {rate:6.1f} Hz']
    if len(judged.latency):
        lat = judged.latency
        parts.append(f'lat p50 {np.percentile(lat, 50):5.2f} p99 {np.percentile(lat, 99):5.2f}'
                     ' ms')
    else:
        parts.append('lat    -                ')
    if any(math.isfinite(v) for v in monitor.diagnostics.values()):
        parts.append('X-X̂ mm ' + ' '.join(
            f'{d[:2]} {monitor.diagnostics.get(d, math.nan):4.2f}' for d in DIGITS))
    if len(judged.joints):
        parts.append(f'CoR {judged.cor_rms():5.2f} mm | q {judged.joint_rms():5.2f}° '
                     f'PIP/DIP {judged.joint_rms(PIP_DIP_JOINTS):5.2f}°')
        receipt, stamp, names, positions = monitor.joints[-1]
        truth = monitor.truth.get(stamp)
        full = PREFIX + SHOWN_JOINT
        if full in names:
            value = math.degrees(positions[names.index(full)])
            text = f'{SHOWN_JOINT} {value:6.1f}°'
            if truth is not None and monitor.truth_names and full in monitor.truth_names:
                delta = value - math.degrees(truth[monitor.truth_names.index(full)])
                text += f' (Δ{delta:+5.2f})'
            parts.append(text)
    else:
        parts.append('(no joint states yet)')
    line = ' | '.join(parts)
    return line + (f' | {extra}' if extra else '')


#: What the console says about the calibration in use.
CALIBRATION_TEXT = {
    'none': 'none (not identified yet: no joint states)',
    'table': 'table-based (~/identify: bones from the anthropometric table and the given hand '
             'length, default skin offsets)',
    'motion': 'motion-identified (~/stop_recording: bones, skin offsets, joint centres and '
              'axis tilts of this subject)',
    'refined': 'motion-identified + refine_steps {n} (per-frame Gauss-Newton refinement)',
}


class _Request:
    """A service request in flight: what it is, its future, when it started, its timeout."""

    def __init__(self, kind, future, timeout):
        self.kind = kind
        self.future = future
        self.started = time.monotonic()
        self.started_ns = time.time_ns()
        self.timeout = timeout


def run(args):
    """Run the demo; return the process exit code."""
    from hand_kinematics.simulator import DEFAULT_HAND_LENGTH

    out = Path(args.output).resolve()
    out.mkdir(parents=True, exist_ok=True)
    calibration_path = out / 'calibration.yaml'
    table_path = out / 'calibration_table.yaml'
    for stale in (calibration_path, calibration_path.with_suffix('.urdf'), table_path,
                  table_path.with_suffix('.urdf')):
        if stale.exists():
            stale.unlink()  # identify from scratch every run
    _ensure_loopback_environment()
    t_start = time.monotonic()
    timings = {}

    import rclpy
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.node import Node

    plan = session_plan(args.duration_scale, args.refine_steps)
    true_length = DEFAULT_HAND_LENGTH
    node_length = true_length + args.ruler_error * 1e-3
    protocol_seconds = sum(p.duration for p in plan if p.role.startswith('calibration'))
    motion_seconds = sum(p.duration for p in plan)
    node_params = {'calibration_file': str(calibration_path),
                   'reference_window': REFERENCE_WINDOW,
                   'fast_reader': True,
                   'hand_length': node_length,
                   'identification_method': 'motion',
                   'refine_steps': 0,
                   'diagnostics_period': DIAGNOSTICS_PERIOD,
                   'max_recording_seconds': min(600.0, protocol_seconds + 30.0)}
    sim_params = {'rate': float(args.rate), 'tasks': [p.task for p in plan],
                  'durations': [p.duration for p in plan], 'noise': 0.0005, 'seed': args.seed,
                  'subject': args.subject, 'subject_seed': args.seed, 'bone_sd': BONE_SD,
                  'oblique': bool(args.oblique), 'hand_length': true_length,
                  # frame 0 waits for the node's and this monitor's subscriptions
                  'wait_for_subscribers': 2}
    print(f'hand_kinematics demo: ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]} (loopback only), '
          f'{args.rate:g} Hz, {args.subject} subject (seed {args.seed}), session '
          f'{" ".join(p.task for p in plan)} ({motion_seconds:.0f} s of motion, plus the '
          f'identification from motion), report in {out}', flush=True)

    children = []
    # No rclpy signal handler: Ctrl-C must raise KeyboardInterrupt here so that the child
    # processes are stopped (rclpy's handler would only shut the context down).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    monitor = _make_monitor(Node)()
    executor.add_node(monitor)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        node_env, blas_note = _node_environment()
        node = ChildProcess(NODE_NAME, 'hand_kinematics.ros.node', node_params,
                            out / 'node.log', params_file=_params_file(), env=node_env)
        children.append(node)

        def node_alive():
            if not node.alive():
                raise DemoError(f'{NODE_NAME} exited with code {node.proc.returncode}:\n'
                                f'{node.log_tail()}', EXIT_NOT_UP)

        ready = [monitor.set_parameters, *monitor.node_services.values()]
        if not _wait(lambda: all(c.service_is_ready() for c in ready), 30.0, abort=node_alive):
            raise DemoError(f'{NODE_NAME} did not come up within 30 s (no '
                            f'/{NODE_NAME}/identify service); its log:\n{node.log_tail()}',
                            EXIT_NOT_UP)
        timings['node up'] = time.monotonic() - t_start
        print(f'[demo] {NODE_NAME} is up (pid {node.pid}) after {timings["node up"]:.1f} s; '
              f'hand_length {node_length:.4f} m; {blas_note}', flush=True)
        _check_domain_is_ours(monitor)
        sim = ChildProcess(SIM_NAME, 'hand_kinematics.ros.simulator_node', sim_params,
                           out / 'simulator.log')
        children.append(sim)
        done = []

        def sim_alive():
            node_alive()
            if not sim.alive() and not done:
                raise DemoError(f'{SIM_NAME} exited with code {sim.proc.returncode}:\n'
                                f'{sim.log_tail()}', EXIT_NOT_UP)

        if not _wait(lambda: monitor.phases and monitor.markers and monitor.subject
                     and monitor.advance.service_is_ready(), 30.0, abort=sim_alive):
            raise DemoError(f'no markers from {SIM_NAME} within 30 s; its log:\n'
                            f'{sim.log_tail()}', EXIT_NOT_UP)
        timings['simulator up'] = time.monotonic() - t_start
        subject_text = subject_summary(monitor.subject, node_length)
        print(f'[demo] {SIM_NAME} streaming (pid {sim.pid}); {subject_text}', flush=True)

        session = {'answers': [], 'calibrations': [], 'subject': subject_text,
                   'motion_window': None}
        state = {'calibration': 'none', 'handled': 0, 'request': None}
        refine_text = CALIBRATION_TEXT['refined'].format(n=args.refine_steps)

        def start(kind):
            if kind == 'identify':
                future, timeout = monitor.node_services['identify'].call_async(
                    monitor.trigger_request()), 20.0
            elif kind == 'start':
                future, timeout = monitor.node_services['start_recording'].call_async(
                    monitor.trigger_request()), 20.0
            elif kind == 'stop':
                future, timeout = monitor.node_services['stop_recording'].call_async(
                    monitor.trigger_request()), MOTION_TIMEOUT
                print(f'[demo] /{NODE_NAME}/stop_recording called: the node identifies the '
                      'subject from motion (bundle adjustment in its worker thread); the hand '
                      'rests and the stream keeps flowing with the table-based calibration',
                      flush=True)
            elif kind == 'refine':
                value = ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                       integer_value=int(args.refine_steps))
                request = monitor.set_parameters_request(
                    parameters=[ParameterMsg(name='refine_steps', value=value)])
                future, timeout = monitor.set_parameters.call_async(request), 20.0
            else:
                future, timeout = monitor.advance.call_async(monitor.trigger_request()), 20.0
            state['request'] = _Request(kind, future, timeout)

        def finish(request):
            answer = request.future.result()
            kind = request.kind
            if kind == 'advance':
                if not answer.success:
                    raise DemoError(f'/{SIM_NAME}/advance refused: {answer.message}',
                                    EXIT_NOT_UP)
                state['request'] = None
                return
            if kind == 'refine':
                result = answer.results[0]
                if not result.successful:
                    raise DemoError(f'{NODE_NAME} refused refine_steps {args.refine_steps}: '
                                    f'{result.reason}', EXIT_NOT_UP)
                state['calibration'] = 'refined'
                message = (f'refine_steps := {args.refine_steps} on {NODE_NAME} (the '
                           f"refinement's default): at most {args.refine_steps} Gauss-Newton "
                           'steps per frame on the marker residual; angles, CoRs and X-hat are '
                           'then fitted to the markers, so the marker error is a fitted '
                           'residual, not an independent validation')
                print(f'[demo] {message}', flush=True)
                session['answers'].append(('refine', message))
            else:
                service = {'identify': 'identify', 'start': 'start_recording',
                           'stop': 'stop_recording'}[kind]
                print(f'[demo] /{NODE_NAME}/{service} -> success={answer.success}: '
                      f'{answer.message}', flush=True)
                session['answers'].append((service, answer.message))
                if kind == 'stop':
                    session['motion_window'] = (request.started_ns, time.time_ns())
                    timings['identification from motion'] = time.monotonic() - request.started
                if not answer.success:
                    raise DemoError(f'{service} failed: {answer.message}', EXIT_IDENTIFY)
                if kind == 'identify':
                    timings['identified'] = time.monotonic() - t_start
                    state['calibration'] = 'table'
                    shutil.copyfile(calibration_path, table_path)
                    urdf = calibration_path.with_suffix('.urdf')
                    if urdf.is_file():
                        shutil.copyfile(urdf, table_path.with_suffix('.urdf'))
                    session['calibrations'].append(table_path)
                elif kind == 'stop':
                    state['calibration'] = 'motion'
                    session['calibrations'].append(calibration_path)
            start('advance')

        def on_new_phases():
            while state['handled'] < len(monitor.phases):
                name = monitor.phases[state['handled']][1]
                if name == 'done':
                    done.append(True)
                    return
                index = state['handled']
                if index >= len(plan) or plan[index].task != name:
                    expected = plan[index].task if index < len(plan) else 'done'
                    raise DemoError(f'{SIM_NAME} sent phase {name!r} where {expected!r} was '
                                    'expected', EXIT_NOT_UP)
                state['handled'] += 1
                phase = plan[index]
                text = (refine_text if state['calibration'] == 'refined'
                        else CALIBRATION_TEXT[state['calibration']])
                print(f'[demo] phase {name} ({phase.role}); calibration in use: {text}',
                      flush=True)
                if phase.action:
                    start(phase.action)

        # One line per second until the simulator says 'done'; service calls in between.
        window_start = time.monotonic()
        since = (len(monitor.joints), len(monitor.tf), len(monitor.estimated),
                 len(monitor.markers))
        deadline = time.monotonic() + motion_seconds + MOTION_TIMEOUT + 120.0
        while not done:
            if time.monotonic() > deadline:
                raise DemoError('the session did not end in time', EXIT_NOT_UP)
            sim_alive()
            on_new_phases()
            request = state['request']
            if request is not None:
                if request.future.done():
                    finish(request)
                elif time.monotonic() - request.started > request.timeout:
                    raise DemoError(f'{request.kind} did not answer within '
                                    f'{request.timeout:g} s', EXIT_IDENTIFY
                                    if request.kind in ('identify', 'stop') else EXIT_NOT_UP)
            now = time.monotonic()
            if now >= window_start + 1.0:
                request = state['request']
                extra = (f'identifying from motion ({now - request.started:.0f} s)'
                         if request is not None and request.kind == 'stop' else '')
                phase = monitor.phases[-1][1] if monitor.phases else '-'
                print(_status_line(monitor, now - t_start, phase, state['calibration'],
                                   window_start, since, extra), flush=True)
                window_start = now
                since = (len(monitor.joints), len(monitor.tf), len(monitor.estimated),
                         len(monitor.markers))
            time.sleep(0.02)
        # Let the node finish the frames it has queued (it may lag, e.g. when refining).
        drain_end = time.monotonic() + 5.0
        count = len(monitor.joints)
        while time.monotonic() < drain_end:
            time.sleep(0.3)
            if len(monitor.joints) == count:
                break
            count = len(monitor.joints)
        timings['session done'] = time.monotonic() - t_start
        for child in reversed(children):
            child.stop()
        children = []
        groups = [g for g in GROUP_LABELS if any(p.group == g for p in plan)]
        results = {g: judge(monitor, _group_windows(monitor, plan, g)) for g in groups}
        if not len(results['table'].joints):
            raise DemoError(f'{NODE_NAME} published no joint_states after identification; '
                            f'its log:\n{node.log_tail()}', EXIT_NO_OUTPUT)
        timings['total'] = time.monotonic() - t_start
        text = _write_report(out, monitor, plan, results, session, timings, args)
        print(text.split('\njoint angle error RMS per joint')[0], flush=True)
        print(f'[demo] report written to {out} (summary.txt with per-joint and per-CoR errors, '
              f'joint_angles.png, marker_errors.png, cor_errors.png, calibrations) in '
              f'{time.monotonic() - t_start:.1f} s', flush=True)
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


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    from hand_kinematics.refinement import DEFAULT_ITERATIONS
    parser = argparse.ArgumentParser(
        prog='python -m hand_kinematics.tools.demo',
        description='A simulated subject -> mocap -> hand_kinematics_node over loopback DDS: '
                    'table-based identification, identification from motion, refinement, '
                    'with a report (comparison table, PNG figures, summary.txt).')
    scale_1 = ', '.join(f'{t} {d:g}' for t, d in PROTOCOL)
    judging = ', '.join(f'{t} {d:g}' for t, d, _ in JUDGING)
    parser.add_argument('--duration-scale', type=float, default=DEFAULT_DURATION_SCALE,
                        metavar='F',
                        help=f'scale of the protocol ({scale_1} s at 1.0) and of each judging '
                             f'phase ({judging} s at 1.0, at least '
                             f'{", ".join(f"{f:g}" for _, _, f in JUDGING)} s); S1 stays '
                             f'{S1_DURATION:g} s (default {DEFAULT_DURATION_SCALE:g})')
    parser.add_argument('--subject', choices=('random', 'table'), default='random',
                        help='simulated subject: random (bones deviate ~6 %% per bone from the '
                             'table, skin offsets from the defaults; seeded by --seed) or table '
                             '(the hand of the anthropometric table); default random')
    parser.add_argument('--oblique', action='store_true',
                        help='give the random subject tilted (non-ideal) joint axes too')
    parser.add_argument('--ruler-error', type=float, default=RULER_ERROR_MM, metavar='MM',
                        help='error of the hand length given to the node (mm, default '
                             f'{RULER_ERROR_MM:+g})')
    parser.add_argument('--refine-steps', type=int, default=DEFAULT_ITERATIONS, metavar='N',
                        help='refine_steps set on the node for a last judging phase (default '
                             f"{DEFAULT_ITERATIONS}, the refinement's default); 0 leaves the "
                             'phase out')
    parser.add_argument('--rate', type=float, default=100.0, metavar='HZ',
                        help='mocap frame rate (Hz, default 100)')
    parser.add_argument('--output', default='demo_report', metavar='DIR',
                        help='report folder (default ./demo_report)')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the subject and of the simulated trial (default 0)')
    return parser


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command-line entry point; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM stops the children as cleanly as Ctrl-C does.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    if not args.duration_scale > 0.0:
        parser.error('--duration-scale must be positive')
    if not 1.0 <= args.rate <= 5000.0:
        parser.error('--rate must be in [1, 5000] Hz')
    if not 0 <= args.refine_steps <= 10:
        parser.error("--refine-steps must be in [0, 10] (the node's refine_steps range)")
    if not abs(args.ruler_error) <= 20.0:
        parser.error('--ruler-error must be within +-20 mm')
    if not 0 <= args.seed < 2**31:
        parser.error('--seed must be in [0, 2^31)')
    return run(args)


if __name__ == '__main__':
    raise SystemExit(main())
