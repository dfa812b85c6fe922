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
r"""
hand_kinematics_node at a fixed marker rate: dropped frames, latency, CPU and RSS.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_node_rate.py \\
        --rates 250 500 1000 --seconds 30 [--executor events single multi] [--stub-pipeline] \\
        [--calibration table|motion]

Three processes over loopback DDS (scripts/ros_env.sh defaults are applied if the shell did
not source it):

* the node, ``hand_kinematics_node`` already identified, in a process of its own (the
  calibration: ``--calibration table``, the default, a table identification of the default
  simulated subject made here; ``motion``, the motion-identified calibration with tilted
  joint axes and fitted d(q) of ``test/test_kernel.py``, ``test/data/
  kernel_motion_calibration.yaml``, whose kernel runs in two halves around the refinement
  kernel's model markers, with its own simulated subject), spun by the executor under test
  (``--executor``: ``events``, rclpy's ``rclpy.experimental.EventsExecutor``, the node's own
  choice; ``single``, ``SingleThreadedExecutor``; ``multi``, ``MultiThreadedExecutor`` with
  2 threads). Its program is this script (``--child node``), which calls the node's own
  ``run_node`` with that executor; ``--stub-pipeline`` (BENCHMARK ONLY, never in the
  product) makes that process's ``HandPipeline.process`` return its first frame's result
  again, so the non-kinematic ceiling of the node is measured;
* the publisher (``--child publisher``): 25-marker MarkerArrays of the simulator's D2 task,
  serialised once and patched per frame (stamps, positions: ``live_node.MarkerTemplate``),
  published at ``--rate`` on an absolute schedule, each stamped with the system clock just
  before its publish;
* this process: subscribes ``joint_states`` (raw, reading the stamp only) and reports

  - ``sent`` / ``recv`` / ``dropped %`` = 1 - JointStates received / MarkerArrays sent;
  - ``p50`` / ``p99`` / ``max`` latency (ms) = JointState receipt - marker stamp (both the
    system clock of this machine);
  - ``CPU %`` = the node's CPU time over the stream (% of one core);
  - ``RSS`` (MiB) of the node when the stream starts and when it ends, and every minute
    of a longer case.

``--seconds 600 --rates 1000`` is the 10-minute memory run of issue 12. Timing results are
printed, never asserted. The machine line, load average and whether numba is used come first.
"""

import argparse
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

import live_node  # noqa: E402 - after the sys.path line
import numpy as np  # noqa: E402

#: Executors the node can be spun with here (name -> description).
EXECUTORS = {
    'events': "rclpy.experimental.EventsExecutor (the node's default)",
    'single': 'rclpy.executors.SingleThreadedExecutor',
    'multi': 'rclpy.executors.MultiThreadedExecutor(num_threads=2)',
}
#: Targets of issue 12 (printed beside the figures, never asserted).
TARGET_DROPPED = 1.0  # %
TARGET_P99 = 2.0  # ms
#: Period of the node's RSS samples during a case (s; printed for cases longer than it).
RSS_PERIOD = 60.0


def make_executor(name):
    """Return a callable that makes the executor ``name`` (see EXECUTORS)."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor
    if name == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor
    if name == 'multi':
        from rclpy.executors import MultiThreadedExecutor
        return lambda: MultiThreadedExecutor(num_threads=2)
    raise ValueError(f'unknown executor {name!r}')


# ----------------------------------------------------------------------- child: the node

def child_node(executor, stub, ros_args):
    """Run hand_kinematics_node with ``executor`` (and the pipeline stub); return its code."""
    if stub:
        from hand_kinematics.pipeline import HandPipeline
        real = HandPipeline.process
        cache = {}

        def process(self, markers, *args, **kwargs):  # BENCHMARK ONLY
            # The first result of a one-frame call whose digits are all valid, again and
            # again (a warm-up call on other data is passed through).
            kept = cache.get(id(self))
            if kept is not None and len(markers) == 1:
                return kept
            result = real(self, markers, *args, **kwargs)
            if len(markers) == 1 and result.bh_valid[0] and result.digit_valid[0].all():
                cache[id(self)] = result
            return result

        HandPipeline.process = process
        print('bench_node_rate: HandPipeline.process STUBBED (benchmark only)', flush=True)
    from hand_kinematics.ros.main import run_node
    from hand_kinematics.ros.node import HandKinematicsNode
    return run_node(HandKinematicsNode, ['bench_node_rate'] + ros_args,
                    make_executor=make_executor(executor))


# ------------------------------------------------------------------ child: the publisher

def motion_case():
    """Return ``test_kernel``'s motion calibration file and its simulated subject."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
    from test_kernel import MOTION_CALIBRATION, motion_subject
    return MOTION_CALIBRATION, motion_subject()


def child_publisher(rate, seconds, seed, calibration):
    """Publish ``rate`` Hz of MarkerArrays for ``seconds`` once the node subscribes."""
    import rclpy
    from hand_kinematics.model import LANDMARKS
    from hand_kinematics.simulator import simulate
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from visualization_msgs.msg import MarkerArray

    subject = motion_case()[1] if calibration == 'motion' else None
    markers = simulate('D2', duration=10.0, rate=rate, noise=0.0005, seed=seed,
                       subject=subject).markers
    template = live_node.MarkerTemplate(LANDMARKS)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('hk_bench_rate_publisher')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = node.create_publisher(MarkerArray, 'markers', qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    print('ready', flush=True)
    sys.stdin.readline()  # the go from the benchmark
    n = int(round(rate * seconds))
    period = 1.0 / rate
    start = time.monotonic() + 0.01
    late = 0
    for k in range(n):
        due = start + k * period
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        elif wait < -period:
            late += 1
        pub.publish(template.fill(time.time_ns(), markers[k % len(markers)]))
    elapsed = time.monotonic() - start
    print(f'sent {n} {elapsed:.3f} {late}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --------------------------------------------------------------------- the benchmark

class Receiver:
    """This process's joint_states subscriber (raw: the stamp only)."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        self.node = rclpy.create_node('hk_bench_rate_receiver')
        self._lat = []
        self.foreign = 0
        self._since = time.time_ns()
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, 'joint_states', self.on_joint_state, qos,
                                      raw=True)

    def reset(self):
        """Forget what was received; ignore stamps older than now."""
        self._since = time.time_ns()
        self._lat = []
        self.foreign = 0

    def on_joint_state(self, data):
        """Record receipt - stamp (ms) of one JointState."""
        now = time.time_ns()
        sec, nanosec = struct.unpack_from('<iI' if data[1] else '>iI', data, 4)
        stamp = sec * 1_000_000_000 + nanosec
        if self._since <= stamp <= now:
            self._lat.append((now - stamp) * 1e-6)
        else:
            self.foreign += 1

    def latencies(self):
        """Return the latency of every JointState so far (ms)."""
        return np.array(self._lat)


def _spawn(argv, log_path, stdin=None, stdout=None):
    """Start a child process in a session of its own, its stderr in a log file."""
    log = open(log_path, 'w', encoding='utf-8')
    env = dict(os.environ)
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    return subprocess.Popen(argv, stdin=stdin, stdout=stdout or log,
                            stderr=log, start_new_session=True, env=env,
                            text=True), log


def _stop(proc, timeout=5.0):
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        if proc.poll() is not None:
            return proc.returncode
        try:
            proc.send_signal(sig)
            proc.wait(wait)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            continue
    return proc.returncode


def run_case(receiver, executor, rate, seconds, stub, calibration, out_dir, seed, kind,
             keep_latencies=False):
    """Run one (executor, rate) case; return a dict of results."""
    from hand_kinematics.tools.demo import _ros_args
    tag = f'{executor}_{rate:g}{"_stub" if stub else ""}'
    params = {'calibration_file': str(calibration), 'publish_markers_estimated': False}
    argv = [sys.executable, '-u', __file__, '--child', 'node', '--executor', executor]
    if stub:
        argv.append('--stub-pipeline')
    node, node_log = _spawn(argv + _ros_args(params), out_dir / f'node_{tag}.log')
    pub = None
    try:
        # Ready: the node's constructor has ended (its last log line; the pipeline's kernel
        # is compiled or loaded from numba's cache before it, which can take a while).
        log_path = out_dir / f'node_{tag}.log'
        deadline = time.monotonic() + 180.0
        while ('listening on' not in log_path.read_text(errors='replace')
               or receiver.node.count_publishers('joint_states') < 1):
            if time.monotonic() > deadline or node.poll() is not None:
                raise RuntimeError(f'node did not come up (see {log_path})')
            time.sleep(0.05)
        pub, pub_log = _spawn([sys.executable, '-u', __file__, '--child', 'publisher',
                               '--rate', str(rate), '--seconds', str(seconds), '--seed',
                               str(seed), '--calibration', kind],
                              out_dir / f'publisher_{tag}.log',
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        if pub.stdout.readline().strip() != 'ready':
            raise RuntimeError('publisher did not start')
        time.sleep(1.0)  # discovery of the publisher by the node, of the node by us
        receiver.reset()
        rss0, c0, t0 = live_node.rss_kib(node.pid), live_node.cpu_seconds(node.pid), \
            time.monotonic()
        pub.stdin.write('go\n')
        pub.stdin.flush()
        samples, streaming = [], threading.Event()

        def sample_rss():  # the node's RSS every RSS_PERIOD s while the stream runs
            while not streaming.wait(RSS_PERIOD):
                samples.append((live_node.rss_kib(node.pid) or 0) / 1024.0)

        sampler = threading.Thread(target=sample_rss, daemon=True)
        sampler.start()
        line = pub.stdout.readline().split()
        streaming.set()
        t1, c1, rss1 = time.monotonic(), live_node.cpu_seconds(node.pid), \
            live_node.rss_kib(node.pid)
        others = sorted({n for n, _ in receiver.node.get_node_names_and_namespaces()}
                        - {'hand_kinematics_node', 'hk_bench_rate_publisher',
                           'hk_bench_rate_receiver'})
        time.sleep(0.5)  # the last JointStates
        pub.wait(5.0)
        sent = int(line[1]) if line and line[0] == 'sent' else 0
        achieved = (sent - 1) / float(line[2]) if sent > 1 else float('nan')
    finally:
        if pub is not None:
            _stop(pub)
        _stop(node)
        node_log.close()
    lat = receiver.latencies()
    if keep_latencies:
        np.save(out_dir / f'latency_{tag}.npy', lat)
    recv = len(lat)
    if others:
        print(f'  warning: other ROS nodes on this domain during the case: {others} (set '
              'another ROS_DOMAIN_ID for clean numbers)', flush=True)
    if not recv:
        print(f'  no JointState received: see the node log (--logs DIR), and whether DDS '
              f'discovery worked (node_{tag}.log)', flush=True)
    if receiver.foreign:
        print(f'  ({receiver.foreign} JointStates with a stamp outside the case ignored)')
    pct = (lambda p: float(np.percentile(lat, p)) if recv else float('nan'))
    return {'executor': executor, 'rate': rate, 'achieved': achieved, 'sent': sent,
            'recv': recv, 'dropped': 100.0 * (1.0 - recv / sent) if sent else float('nan'),
            'p50': pct(50), 'p99': pct(99), 'max': float(lat.max()) if recv else float('nan'),
            'cpu': 100.0 * (c1 - c0) / max(t1 - t0, 1e-6),
            'rss0': (rss0 or 0) / 1024.0, 'rss1': (rss1 or 0) / 1024.0, 'rss': samples}


def main(argv=None):
    """Parse the arguments; run a child role or the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[250, 500, 1000],
                        help='marker rates (Hz; default 250 500 1000)')
    parser.add_argument('--seconds', type=float, default=30.0,
                        help='streaming time per case (s; default 30; 600 = the 10-min run)')
    parser.add_argument('--executor', nargs='+', default=['events'], choices=list(EXECUTORS),
                        help="executor(s) of the node (default: events, the node's own)")
    parser.add_argument('--stub-pipeline', action='store_true',
                        help="BENCHMARK ONLY: the node process's HandPipeline.process returns "
                             'its first result again (the non-kinematic ceiling)')
    parser.add_argument('--calibration', choices=('table', 'motion'), default='table',
                        help="the node's calibration: a table identification (default) or "
                             "test_kernel's motion identification (tilted axes)")
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--logs', metavar='DIR', default=None,
                        help="keep the node and publisher logs in DIR, and each case's "
                             'latencies (ms, in order of receipt) as latency_<case>.npy')
    parser.add_argument('--child', choices=('node', 'publisher'), help=argparse.SUPPRESS)
    parser.add_argument('--rate', type=float, help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args(argv)
    live_node.prepare_environment()
    if args.child == 'node':
        return child_node(args.executor[0], args.stub_pipeline, rest)
    if args.child == 'publisher':
        return child_publisher(args.rate, args.seconds, args.seed, args.calibration)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    import rclpy
    from hand_kinematics import compiled
    from hand_kinematics.pipeline import HandPipeline
    from rclpy.signals import SignalHandlerOptions
    import inspect

    print(live_node.describe_machine())
    options = list(inspect.signature(HandPipeline).parameters)[1:]
    print(f'numba kernel available: {compiled.kernel_available()}; HandPipeline options: '
          f'{", ".join(options)}; pipeline '
          f'{"STUBBED (benchmark only)" if args.stub_pipeline else "real"}')
    print(f'targets (issue 12): dropped <= {TARGET_DROPPED:g} %, p99 <= {TARGET_P99:g} ms '
          '(marker stamp to JointState receipt)', flush=True)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    receiver = Receiver()
    spin_executor = make_executor(os.environ.get('HK_BENCH_RECEIVER_EXECUTOR', 'events'))()
    spin_executor.add_node(receiver.node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            spin_executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    header = (f'{"executor":>8} {"rate":>6} {"achieved":>8} {"sent":>7} {"recv":>7} '
              f'{"dropped":>8} {"p50 ms":>7} {"p99 ms":>7} {"max ms":>7} {"CPU":>5} '
              f'{"RSS start":>9} {"RSS end":>8}')
    with tempfile.TemporaryDirectory(prefix='hk-rate-') as tmp:
        out_dir = Path(args.logs or tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        if args.calibration == 'motion':
            calibration = motion_case()[0]
        else:
            calibration = out_dir / 'calibration.yaml'
            _make_calibration(calibration, args.seed)
        from hand_kinematics.calibration import load_calibration
        cal = load_calibration(calibration)
        kernel = getattr(HandPipeline(cal), 'kernel', 'n/a')
        print(f"the node's HandPipeline runs: kernel={kernel!r} (the default options); "
              f'calibration {args.calibration} ({calibration.name}, method {cal.method}, '
              f'tilted axes: {bool(cal.tilted)})')
        print(header, flush=True)
        try:
            for executor in args.executor:
                for rate in args.rates:
                    r = run_case(receiver, executor, rate, args.seconds, args.stub_pipeline,
                                 calibration, out_dir, args.seed, args.calibration,
                                 keep_latencies=bool(args.logs))
                    ok = r['dropped'] <= TARGET_DROPPED and r['p99'] <= TARGET_P99
                    print(f'{executor:>8} {rate:6g} {r["achieved"]:8.1f} {r["sent"]:7d} '
                          f'{r["recv"]:7d} {r["dropped"]:7.2f}% {r["p50"]:7.2f} '
                          f'{r["p99"]:7.2f} {r["max"]:7.1f} {r["cpu"]:4.0f}% '
                          f'{r["rss0"]:7.1f}MB {r["rss1"]:6.1f}MB'
                          f'  {"target met" if ok else "target NOT met"}', flush=True)
                    if r['rss']:
                        print(f'  node RSS every {RSS_PERIOD:g} s (MB): '
                              + ' '.join(f'{v:.1f}' for v in r['rss']), flush=True)
        finally:
            stop.set()
            spinner.join(1.0)
            spin_executor.shutdown()
            receiver.node.destroy_node()
            rclpy.try_shutdown()
    print(f'load average after: {live_node.load_average()}')
    return 0


def _make_calibration(path, seed):
    """Identify a simulated S1 with the core and save it."""
    from hand_kinematics.calibration import save_calibration
    from hand_kinematics.identification import identify
    from hand_kinematics.simulator import simulate
    trial = simulate('S1', duration=1.0, rate=100.0, noise=0.0005, seed=seed)
    save_calibration(identify(trial.markers, trial.hand_length, 'right'), path)


if __name__ == '__main__':
    raise SystemExit(main())
