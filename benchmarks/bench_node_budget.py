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
Per-frame budget of hand_kinematics_node, in one process: where the µs of a frame go.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_node_budget.py [--frames 3000]
        [--profile]

A real ``HandKinematicsNode`` (identified from a calibration file made here) is fed raw CDR
MarkerArrays (25 markers, the simulator's D2 task, patched into one serialised template)
straight into its ``markers`` subscription callback, ``--frames`` times, with no DDS on the
way in; its JointState and TF go out over real (loopback) DDS publishers. Each stage is timed
by wrapping the function that does it (``time.perf_counter``, ~0.1 µs per wrap):

* ``parse``: the raw CDR reader (``MarkerArrayReader``);
* ``resolve``: labels to the canonical (25, 3) array (``conversions.markers_from_parsed``);
* ``pipeline``: ``HandPipeline.process`` (the kinematics, owned elsewhere);
* ``tf FK``: the URDF forward kinematics of the TF CoR frames (``model_forward``);
* ``publish js`` / ``publish tf``: the ``publish`` calls of the serialised JointState / TFMessage;
* ``build``: the rest of ``ResultPublisher.publish`` (masks, poses, template fills);
* ``diag``: ``HandDiagnostics.add_result``; ``record``: the identification recording hook;
* ``other``: the rest of the callback (checks, frame buffer, counters).

The executor's own cost per message is not in that table (no executor runs there);
``--executors`` measures it apart: 3000 of the same MarkerArrays are published (reliable,
queue deep enough for all) to a raw subscription whose callback only counts, in this
process, and each executor drains them with ``spin_once``: the µs per message are the take
from DDS plus the dispatch to Python. ``bench_node_rate.py --executor`` measures the whole
node with each executor. Timing is printed, never asserted.
"""

import argparse
import cProfile
from pathlib import Path
import pstats
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

import live_node  # noqa: E402 - after the sys.path line

STAGES = ('parse', 'resolve', 'pipeline', 'tf FK', 'build', 'publish js', 'publish tf',
          'diag', 'record', 'other')


class StageTimer:
    """Accumulate the time spent in wrapped callables, by stage name."""

    def __init__(self) -> None:
        self.total = dict.fromkeys(STAGES + ('callback', 'publish'), 0.0)

    def wrap(self, name, function):
        """Return ``function`` timed under ``name``."""
        total = self.total
        clock = time.perf_counter

        def timed(*args, **kwargs):
            t = clock()
            try:
                return function(*args, **kwargs)
            finally:
                total[name] += clock() - t
        return timed


class _TimedPublisher:
    """A publisher whose ``publish`` is timed."""

    def __init__(self, publisher, timer, name):
        self.publish = timer.wrap(name, publisher.publish)


def main(argv=None):
    """Print the per-frame budget (µs) of the node's marker callback."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=3000, help='frames fed (default 3000)')
    parser.add_argument('--profile', action='store_true',
                        help='also print a cProfile listing of the callback (own time)')
    parser.add_argument('--executors', action='store_true',
                        help="also measure the executors' cost per message (see above)")
    parser.add_argument('--stub-pipeline', action='store_true',
                        help='BENCHMARK ONLY: HandPipeline.process returns the result of the '
                             'first frame again (the non-kinematic ceiling)')
    args = parser.parse_args(argv)
    live_node.prepare_environment()
    import rclpy
    from hand_kinematics import compiled
    from hand_kinematics.model import LANDMARKS
    from hand_kinematics.ros import conversions, result_publisher
    from hand_kinematics.ros.node import HandKinematicsNode
    from hand_kinematics.simulator import simulate
    from hand_kinematics.tools import machine_description
    from rclpy.parameter import Parameter

    print(f'machine: {machine_description()}')
    print(f'numba kernel available: {compiled.kernel_available()}')
    rclpy.init()
    with tempfile.TemporaryDirectory(prefix='hk-budget-') as tmp:
        calibration = Path(tmp) / 'calibration.yaml'
        _make_calibration(calibration)
        node = HandKinematicsNode(parameter_overrides=[
            Parameter('calibration_file', value=str(calibration)),
            Parameter('publish_markers_estimated', value=False)])
        try:
            timer = StageTimer()
            markers = simulate('D2', duration=max(1.0, args.frames / 500.0), rate=500.0,
                               noise=0.0005, seed=1).markers
            template = live_node.MarkerTemplate(LANDMARKS)
            t0 = time.time_ns()
            buffers = [template.fill(t0 + k * 1_000_000, markers[k % len(markers)])
                       for k in range(args.frames)]
            _instrument(node, timer, conversions, result_publisher, args.stub_pipeline)
            callback = timer.wrap('callback', node._input.on_markers)
            for data in buffers[:200]:  # warm-up (numba compile, caches, templates)
                callback(data)
            for key in timer.total:
                timer.total[key] = 0.0
            n = len(buffers) - 200
            prof = cProfile.Profile() if args.profile else None
            if prof:
                prof.enable()
            for data in buffers[200:]:
                callback(data)
            if prof:
                prof.disable()
            _report(timer.total, n, args.stub_pipeline)
            if prof:
                pstats.Stats(prof).sort_stats('tottime').print_stats(30)
            if args.executors:
                _executor_costs(buffers[0])
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _executor_costs(data, n=3000):
    """Print the µs per message each executor takes to drain ``n`` raw MarkerArrays."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray
    makers = {'SingleThreadedExecutor': SingleThreadedExecutor,
              'MultiThreadedExecutor(2)': lambda: MultiThreadedExecutor(num_threads=2)}
    try:
        from rclpy.experimental import EventsExecutor
        makers['EventsExecutor'] = EventsExecutor
    except ImportError:
        print('  (rclpy.experimental.EventsExecutor: not in this rclpy)')
    qos = QoSProfile(depth=n, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    print(f'executors: µs per message to drain {n} raw 25-marker MarkerArrays '
          '(take + dispatch)')
    for name, make in makers.items():
        node = rclpy.create_node('hk_budget_executor')
        count = [0]

        def on_message(msg, count=count):
            count[0] += 1

        node.create_subscription(MarkerArray, 'hk_budget_executor', on_message, qos, raw=True)
        pub = node.create_publisher(MarkerArray, 'hk_budget_executor', qos)
        executor = make()
        executor.add_node(node)
        deadline = time.monotonic() + 5.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        for _ in range(n):
            pub.publish(data)
        time.sleep(0.5)  # all delivered to the reader's queue
        t = time.perf_counter()
        deadline = time.monotonic() + 30.0
        while count[0] < n and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        elapsed = time.perf_counter() - t
        print(f'  {name:<26} {elapsed / max(count[0], 1) * 1e6:7.1f} µs per message '
              f'({count[0]} of {n})', flush=True)
        executor.shutdown()
        node.destroy_node()


def _make_calibration(path):
    """Identify a simulated S1 with the core and save it."""
    from hand_kinematics.calibration import save_calibration
    from hand_kinematics.identification import identify
    from hand_kinematics.simulator import simulate
    trial = simulate('S1', duration=1.0, rate=100.0, noise=0.0005, seed=0)
    save_calibration(identify(trial.markers, trial.hand_length, 'right'), path)


def _instrument(node, timer, conversions, result_publisher, stub):
    """Wrap the stage functions of ``node`` with ``timer``."""
    inp = node._input
    inp._reader = timer.wrap('parse', inp._reader)
    conversions.markers_from_parsed = timer.wrap('resolve', conversions.markers_from_parsed)
    pipeline = node._model.pipeline
    process = pipeline.process
    if stub:
        cache = {}

        def process(batch, _real=process):  # noqa: F811 - benchmark-only stub
            if 'r' not in cache:
                cache['r'] = _real(batch)
            return cache['r']
    pipeline.process = timer.wrap('pipeline', process)
    pub = node._publisher
    pub.model_frames = timer.wrap('tf FK', pub.model_frames)
    pub._joints = _TimedPublisher(pub._joints, timer, 'publish js')
    pub._tf_send_serialized = timer.wrap('publish tf', pub._tf_send_serialized)
    pub.publish = timer.wrap('publish', pub.publish)
    diag = node._diagnostics
    diag.add_result = timer.wrap('diag', diag.add_result)
    ident = node._identification
    ident.record = timer.wrap('record', ident.record)


def _report(total, n, stub):
    """Print the stages in µs per frame."""
    us = {k: v / n * 1e6 for k, v in total.items()}
    us['build'] = us['publish'] - us['tf FK'] - us['publish js'] - us['publish tf']
    us['other'] = us['callback'] - sum(us[k] for k in STAGES if k != 'other' and k != 'build') \
        - us['build']
    print(f'{n} frames{" (pipeline STUBBED: benchmark only)" if stub else ""}; '
          'µs per frame:')
    for k in STAGES:
        print(f'  {k:<11} {us[k]:8.1f}')
    print(f'  {"callback":<11} {us["callback"]:8.1f}  (sum; without pipeline: '
          f'{us["callback"] - us["pipeline"]:.1f})')
    sys.stdout.flush()


if __name__ == '__main__':
    raise SystemExit(main())
