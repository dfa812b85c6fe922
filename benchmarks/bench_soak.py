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
Soak a running hand_kinematics_node: minutes of simulated markers at the mocap rate.

    .venv/bin/python benchmarks/bench_soak.py [--minutes 10] [--rate 250] [--seed 0]

``hand_kinematics_node`` runs in its own process with its default parameters (best-effort
markers subscription, raw CDR reader, ``~/markers_estimated`` at 30 Hz) over loopback DDS.
This process first streams a still, flat hand (simulated S1) and calls ``~/identify``; then,
for ``--minutes``, it streams a simulated session (D2, D3, ROM and the calibration protocol,
``simulator.simulate_sequence``, seeded, marker noise 0.5 mm, looped; every task starts and
ends at the same pose) at ``--rate`` Hz from a publisher thread. Each frame is stamped with
the system clock when it is sent; the JointState the node publishes carries that stamp, so
this process (which subscribes ``joint_states`` raw and reads only the stamp) measures the
end-to-end latency (receipt - stamp) and the frames dropped (sent - JointStates received).

Printed, every minute and in total: frames sent, received and dropped, latency p50/p99/max,
the node's RSS (median of one sample per second), its CPU use and the load average; then the
RSS growth between the first and the last minute (target < 2 %), the frames dropped (target
<= 1 % on a quiet machine), the latency and the machine. The targets are reported, never
asserted: the exit code is 0 unless the benchmark itself could not run (the node did not
start or could not be identified).
"""

import argparse
from pathlib import Path
import signal
import sys
import tempfile
import threading
import time

from hand_kinematics.model.names import LANDMARKS
import live_node
import numpy as np

TARGET_GROWTH = 2.0  # % RSS between the first and the last minute
TARGET_DROPPED = 1.0  # % of the frames sent
#: The simulated session streamed (looped), with the simulator's default durations (98 s).
SESSION = ('D2', 'D3', 'ROM', 'MCP', 'CURL', 'SPREAD', 'THUMB')
NOISE = 0.0005  # m
#: A frame whose JointState has not come this long after the end is dropped (s).
GRACE = 3.0


def simulate_frames(rate, seed):
    """Return (S1 frames for ~/identify, the session's frames), one simulated subject."""
    from hand_kinematics.simulator import simulate_sequence
    trial = simulate_sequence(('S1',) + SESSION, rate=rate, noise=NOISE, seed=seed)
    s1_end = trial.phases[0][2]
    n_s1 = int(round(s1_end * rate))
    return trial.markers[:n_s1], trial.markers[n_s1:]


def percentiles(latencies_ms):
    """Return (p50, p99, max) of latencies (ms), NaN when there are none."""
    if not len(latencies_ms):
        return float('nan'), float('nan'), float('nan')
    p50, p99 = np.percentile(latencies_ms, [50, 99])
    return float(p50), float(p99), float(np.max(latencies_ms))


class Streamer(threading.Thread):
    """Publish the looped session at the rate; record every stamp sent (ns)."""

    def __init__(self, peer, template, frames, rate, seconds):
        super().__init__(daemon=True)
        self.peer, self.template, self.frames = peer, template, frames
        self.rate, self.seconds = rate, seconds
        self.sent = []  # stamp (ns) of every frame sent, in order
        self.stop = threading.Event()
        self.started_at = self.ended_at = None

    def run(self):
        """Publish until ``seconds`` have passed or ``stop`` is set."""
        n = int(round(self.seconds * self.rate))
        frames = self.frames
        sent = self.sent

        def payload(k):
            stamp = time.time_ns()
            sent.append(stamp)
            return self.template.fill(stamp, frames[k % len(frames)])

        self.started_at = time.monotonic()
        self.peer.publish_paced(payload, n, self.rate, self.stop)
        self.ended_at = time.monotonic()


def soak(args, out_dir):
    """Run the soak and print the report; return 0 (2 if the node could not be identified)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    s1, frames = simulate_frames(args.rate, args.seed)
    template = live_node.MarkerTemplate(LANDMARKS)
    # The mocap driver's side: best effort, as the node's subscription (its default).
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    peer = live_node.BenchPeer('hk_bench_soak', qos)
    node = None
    try:
        time.sleep(1.0)  # discovery
        if peer.others():
            print(f'warning: other nodes on this ROS domain: {peer.others()}; numbers may be '
                  'disturbed', flush=True)
        node = live_node.start_node({'calibration_file': str(out_dir / 'calibration.yaml')},
                                    out_dir / 'node.log')
        peer.wait_for_node(node)
        answer = live_node.identify(peer, template, s1, args.rate, time.time_ns())
        if not answer or not answer[0]:
            print(f'~/identify failed: {answer}\n{node.log_tail()}')
            return 2
        print(f'identified: {answer[1]}', flush=True)
        time.sleep(1.0)
        return stream_and_report(args, peer, node, template, frames)
    finally:
        if node is not None:
            code = node.stop()
            print(f'node stopped (SIGINT): exit code {code}')
        peer.close()


def stream_and_report(args, peer, node, template, frames):
    """Stream for --minutes, print a line per minute, then the totals."""
    seconds = args.minutes * 60.0
    since = peer.count()
    streamer = Streamer(peer, template, frames, args.rate, seconds)
    print(f'streaming {len(frames)} simulated frames (looped) at {args.rate:g} Hz for '
          f'{args.minutes:g} min', flush=True)
    print(f'{"minute":>6} {"sent":>7} {"recv":>7} {"dropped":>8} {"p50 ms":>7} {"p99 ms":>7} '
          f'{"max ms":>7} {"RSS MiB":>8} {"CPU %":>6}  load average')
    rss_minutes = []  # median RSS (KiB) of each minute
    samples = []
    counted = 0  # frames of streamer.sent already in a minute's line
    c0 = c_minute = live_node.cpu_seconds(node.pid)
    t0 = t_minute = time.monotonic()
    streamer.start()
    while True:
        time.sleep(max(0.0, t0 + len(samples) + 1.0 - time.monotonic()))
        samples.append(live_node.rss_kib(node.pid))
        running = streamer.is_alive()
        if not node.alive():
            print(f'the node died: exit code {node.proc.returncode}\n{node.log_tail(30)}')
            streamer.stop.set()
            running = False
        if running and len(samples) % 60:
            continue
        if not running:
            streamer.join()
            time.sleep(GRACE)  # the last JointStates
        # This minute's frames: those sent until half a second ago (the rest may still be on
        # their way; they count in the next line), all of them at the end.
        sent = streamer.sent
        cut = time.time_ns() - 500_000_000 if running else None
        upto = len(sent)
        while cut is not None and upto > counted and sent[upto - 1] > cut:
            upto -= 1
        rows = [r for r in samples[-60:] if r is not None]
        rss_minutes.append(float(np.median(rows)) if rows else float('nan'))
        now, c1 = time.monotonic(), live_node.cpu_seconds(node.pid)
        cpu = 100.0 * (c1 - c_minute) / max(now - t_minute, 1e-6)
        print_minute(peer, since, len(rss_minutes), sent[counted:upto], rss_minutes[-1], cpu)
        counted, c_minute, t_minute = upto, c1, now
        if not running:
            break
    elapsed = (streamer.ended_at or time.monotonic()) - streamer.started_at
    cpu = 100.0 * (live_node.cpu_seconds(node.pid) - c0) / max(time.monotonic() - t0, 1e-6)
    received = {stamp: now for now, stamp, _ in peer.received(since)}
    sent_all = streamer.sent
    latencies = np.array([(received[s] - s) * 1e-6 for s in sent_all if s in received])
    dropped = len(sent_all) - len(latencies)
    p50, p99, worst = percentiles(latencies)
    first, last = rss_minutes[0], rss_minutes[-1]
    growth = 100.0 * (last - first) / first
    dropped_pct = 100.0 * dropped / max(len(sent_all), 1)
    print()
    print(f'soak: {elapsed / 60.0:.2f} min at {args.rate:g} Hz (achieved '
          f'{len(sent_all) / max(elapsed, 1e-6):.1f} Hz), seed {args.seed}')
    print(f'frames: {len(sent_all)} sent, {len(latencies)} JointStates received, {dropped} '
          f'dropped ({dropped_pct:.3f} %; target <= {TARGET_DROPPED:g} % on a quiet machine: '
          f'{"met" if dropped_pct <= TARGET_DROPPED else "NOT met"})')
    print(f'latency (stamp -> JointState receipt): p50 {p50:.2f} ms, p99 {p99:.2f} ms, max '
          f'{worst:.1f} ms')
    print('node RSS per minute (MiB, median): '
          + ' '.join(f'{r / 1024:.1f}' for r in rss_minutes))
    print(f'RSS growth, first -> last minute: {first / 1024:.1f} -> {last / 1024:.1f} MiB '
          f'({growth:+.2f} %; target < {TARGET_GROWTH:g} %: '
          f'{"met" if growth < TARGET_GROWTH else "NOT met"}); peak (VmHWM) '
          f'{(live_node.hwm_kib(node.pid) or 0) / 1024:.1f} MiB')
    print(f'node CPU: {cpu:.0f} % of one core')
    print(live_node.describe_machine())
    return 0


def print_minute(peer, since, minute, sent, rss, cpu):
    """Print one minute's line: frames sent in it, their JointStates and latency."""
    received = {stamp: now for now, stamp, _ in peer.received(since)}
    latencies = np.array([(received[s] - s) * 1e-6 for s in sent if s in received])
    p50, p99, worst = percentiles(latencies)
    print(f'{minute:6d} {len(sent):7d} {len(latencies):7d} {len(sent) - len(latencies):8d} '
          f'{p50:7.2f} {p99:7.2f} {worst:7.1f} {rss / 1024:8.1f} {cpu:6.0f}  '
          f'{live_node.load_average()}', flush=True)


def main(argv=None):
    """Parse the options and run the soak."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0,
                        help='streaming time (min, default 10)')
    parser.add_argument('--rate', type=float, default=250.0, help='mocap rate (Hz, default 250)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the simulated subject')
    parser.add_argument('--logs', default=None, metavar='DIR',
                        help='keep the node log and calibration in DIR (default: a temporary '
                             'folder, removed)')
    args = parser.parse_args(argv)
    # SIGTERM unwinds like Ctrl-C, so that the node process is stopped.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    live_node.prepare_environment()
    # The publisher thread must not wait the default 5 ms for the GIL.
    sys.setswitchinterval(0.0005)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    print(live_node.describe_machine(), flush=True)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        with tempfile.TemporaryDirectory(prefix='hk-soak-') as tmp:
            out_dir = Path(args.logs or tmp)
            out_dir.mkdir(parents=True, exist_ok=True)
            return soak(args, out_dir)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
