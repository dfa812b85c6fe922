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
Fuzz a running hand_kinematics_node over loopback DDS with hostile MarkerArrays.

    .venv/bin/python benchmarks/bench_fuzz.py [--cases 10000] [--quick] [--seed 0]

``hand_kinematics_node`` runs in its own process with its default QoS (``best_effort``,
``qos_depth`` 100). This process identifies it (still S1 frames, then ``~/identify``),
records the JointStates of a fixed set of valid frames, and then publishes the fuzz cases on
``markers`` as raw serialised messages from a reliable writer (seeded,
``numpy.random.default_rng(seed)``):

* ``random bytes``; ``random body`` (a valid encapsulation header, then random bytes);
* ``truncated``: a valid message cut anywhere;
* ``byte flips``: 1-16 bytes of a valid message replaced;
* ``absurd length``: a marker count, string length or sequence length replaced by a huge or
  off-by-a-few value (0xFFFFFFFF, 2**31, the buffer size, ...);
* ``absurd contents``: valid messages with NaN/inf/1e308 positions, millimetres, points
  1e300 away, collapsed or collinear clusters, duplicate, unknown, prefixed, empty and huge
  labels, mixed and empty frame ids, extreme and backward stamps, DELETE/DELETEALL/unknown
  actions, 0 or thousands of markers, labels in ``text``, swapped labels, large noise;
* ``huge``: valid messages of 64 KiB to 8 MiB (long strings, texture and mesh data, many
  points), a few per thousand cases.

After every batch of cases (90 with the default depth: fewer than the node's queue holds) a
sentinel (one of the valid frames, with a stamp of its own) is sent and its JointState
awaited: the node handles messages in order, so this paces the fuzz to the node and checks,
batch by batch, that it still answers valid frames identically.
A node that dies counts as a crash (the batch is saved for reproduction with ``--logs``) and
is restarted. At the end, the same valid frames are sent again; their JointStates must equal
the ones recorded before the fuzz byte for byte (apart from the stamp), and ``~/identify``
must answer. Printed: cases, crashes, stalls, cases the node received (its /diagnostics),
its rejection reasons, node RSS before/after (and peak) next to that of a control
process subscribed to the same messages with the same QoS that does nothing with them (what
DDS itself keeps, told apart from the node's own growth), whether the outputs were identical,
and the machine. Nothing is asserted on a timing; the exit code is 0 unless the benchmark
itself could not run. ``--replay DIR`` publishes saved cases one by one, each followed by a
sentinel, to find the case after which the node stops answering.

``--dynamic-reader-history`` gives every DDS reader the DYNAMIC history memory policy (the
setting ``docs/node.md`` recommends where untrusted publishers can reach the topic: with
rmw_fastrtps' default, reader buffers grow to the largest message received and stay so, which
the control subscriber shows). ``--reliability reliable`` runs the node's subscription
reliable; empty (zero-length)
payloads are then not sent: with rmw_fastrtps (Kilted), a zero-length serialised sample from a
reliable writer is never delivered and every later sample of that writer to that reader is
held back (a DDS-level stall, below the node; a best-effort subscription drops the empty
sample and carries on).
"""

import argparse
import math
from pathlib import Path
import re
import signal
import sys
import tempfile
import time

from hand_kinematics.model.names import LANDMARKS
import live_node
import numpy as np

#: Most cases between two sentinels (fewer than the node's queue depth, so that a batch
#: always fits in its queue).
BATCH = 200
#: Longest wait for a sentinel's JointState (s), over SENTINEL_TRIES sentinels; a stall is
#: reported, never asserted.
SENTINEL_TIMEOUT = 60.0
SENTINEL_TRIES = 3
#: Rate (Hz) of the still S1 stream for ~/identify and of the valid reference frames.
VALID_RATE = 100.0
#: Stamp ranges (s) kept free of fuzz stamps: identification, reference frames, sentinels.
RESERVED = (50_000, 400_000)
S1_STAMP, REFERENCE_STAMP, SENTINEL_STAMP, AFTER_STAMP = 50_000, 100_000, 200_000, 300_000
#: Relative frequency of each case kind (huge: see HUGE_PER_1000).
KINDS = {'random bytes': 0.12, 'random body': 0.10, 'truncated': 0.16, 'byte flips': 0.16,
         'absurd length': 0.16, 'absurd contents': 0.30}
HUGE_PER_1000 = 3
#: Replacement values of a length field.
ABSURD_LENGTHS = (0xFFFFFFFF, 0xFFFFFFFE, 0x80000000, 0x7FFFFFFF, 0x01000000, 0x00FFFFFF,
                  65536)


# ---------------------------------------------------------------------------- valid messages

def build_message(positions, labels, stamp, frame_id='mocap', field='ns'):
    """Return a MarkerArray of one SPHERE marker per label (the other label field empty)."""
    from hand_kinematics.ros.conversions import marker_array_from_positions
    return marker_array_from_positions(positions, labels, stamp, frame_id, field)


def serialise(msg):
    """Return the CDR bytes of a message (rclpy's own serialisation)."""
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


def with_variable_fields(msg, rng):
    """Fill some markers' variable-length fields (points, colours, texture, mesh)."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import UVCoordinate
    for m in msg.markers:
        if rng.random() < 0.3:
            m.points = [Point(x=float(v), y=0.0, z=1.0) for v in rng.normal(size=rng.integers(8))]
            m.colors = [ColorRGBA(r=0.5, a=1.0) for _ in range(rng.integers(4))]
            m.texture_resource = 'package://x/t.png'
            m.texture.format = 'png'
            m.texture.data = rng.bytes(int(rng.integers(40)))
            m.uv_coordinates = [UVCoordinate(u=0.1, v=0.2) for _ in range(rng.integers(4))]
            m.mesh_resource = 'file:///m.stl'
            m.mesh_file.filename = 'm.stl'
            m.mesh_file.data = rng.bytes(int(rng.integers(24)))
    return msg


def random_stamp(rng):
    """Return (sec, nanosec) outside the reserved stamp range."""
    while True:
        sec = int(rng.integers(-2**31, 2**31))
        if not RESERVED[0] <= sec < RESERVED[1]:
            return sec, int(rng.integers(0, 1_000_000_000))


def random_text(rng, n):
    """Return n random code points (any plane, no surrogates, NUL included)."""
    points = rng.integers(0, 0x110000, size=n)
    points[(points >= 0xD800) & (points < 0xE000)] = 0x41
    return ''.join(map(chr, points))


class CaseMaker:
    """
    Seeded generator of fuzz cases: ``draw()`` returns (kind, bytes).

    Parameters
    ----------
    rng : numpy.random.Generator
        The one random generator of the fuzz.
    frames : ndarray, shape (N, 25, 3)
        Valid marker frames (m) the structured cases start from.
    huge_max : int
        Largest size of a ``huge`` case (bytes).

    """

    def __init__(self, rng, frames, huge_max):
        self.rng = rng
        self.frames = frames
        self.huge_max = huge_max
        # A pool of valid messages (some with variable-length fields) to cut, flip and lie in.
        self.pool = []
        for k in range(64):
            msg = build_message(frames[k % len(frames)], LANDMARKS, random_stamp(rng))
            if k % 2:
                with_variable_fields(msg, rng)
            self.pool.append(serialise(msg))
        self._names = list(KINDS)
        self._weights = np.array([KINDS[k] for k in self._names]) / sum(KINDS.values())

    def draw(self):
        """Return the next case: (kind, payload bytes)."""
        rng = self.rng
        if rng.random() < HUGE_PER_1000 / 1000.0:
            return 'huge', self.huge()
        kind = self._names[rng.choice(len(self._names), p=self._weights)]
        return kind, getattr(self, kind.replace(' ', '_'))()

    def _valid(self):
        return self.pool[self.rng.integers(len(self.pool))]

    def random_bytes(self):
        """Return random bytes of a log-uniform length (0 .. 8 KiB)."""
        n = int(math.exp(self.rng.uniform(0.0, math.log(8193)))) - 1
        return self.rng.bytes(n)

    def random_body(self):
        """Return a valid encapsulation header (LE or BE), then random bytes."""
        header = b'\x00\x01\x00\x00' if self.rng.random() < 0.7 else b'\x00\x00\x00\x00'
        body = self.random_bytes()
        if self.rng.random() < 0.5:  # a small plausible marker count first
            body = int(self.rng.integers(0, 30)).to_bytes(4, 'little') + body
        return header + body

    def truncated(self):
        """Return a valid message cut at a random point."""
        buf = self._valid()
        return buf[:int(self.rng.integers(0, len(buf)))]

    def byte_flips(self):
        """Return a valid message with 1-16 random bytes replaced (the header sometimes)."""
        buf = bytearray(self._valid())
        low = 0 if self.rng.random() < 0.1 else 4
        for _ in range(int(self.rng.integers(1, 17))):
            buf[int(self.rng.integers(low, len(buf)))] = int(self.rng.integers(256))
        return bytes(buf)

    def absurd_length(self):
        """Return a valid message with 1-3 length fields replaced by absurd values."""
        rng = self.rng
        buf = bytearray(self._valid())
        # 4-aligned words that hold a string length (a NUL where that string ends) or the
        # marker count (byte 4): the fields a hostile publisher would lie in.
        fields = [4] + [i for i in range(8, len(buf) - 4, 4)
                        if 0 < (n := int.from_bytes(buf[i:i + 4], 'little')) < 256
                        and i + 4 + n <= len(buf) and buf[i + 3 + n] == 0]
        for _ in range(int(rng.integers(1, 4))):
            at = (int(fields[rng.integers(len(fields))]) if rng.random() < 0.8
                  else 4 + 4 * int(rng.integers((len(buf) - 4) // 4)))
            r = rng.random()
            if r < 0.6:
                value = ABSURD_LENGTHS[rng.integers(len(ABSURD_LENGTHS))]
            elif r < 0.8:
                value = len(buf) + int(rng.integers(-8, 9))
            else:
                value = int(rng.integers(0, 2**32))
            buf[at:at + 4] = (value % 2**32).to_bytes(4, 'little')
        return bytes(buf)

    def absurd_contents(self):
        """Return a valid MarkerArray whose contents are absurd (1-3 mutations)."""
        rng = self.rng
        frame = self.frames[rng.integers(len(self.frames))].copy()
        labels = list(LANDMARKS)
        state = {'frame_id': 'mocap', 'stamp': random_stamp(rng), 'field': 'ns',
                 'tweaks': []}
        chosen = rng.choice(sorted(MUTATIONS), size=int(rng.integers(1, 4)), replace=False)
        # The marker count last: the other mutations start from the 25 markers.
        with np.errstate(all='ignore'):
            for name in sorted(chosen, key=lambda name: name == 'count'):
                frame, labels = MUTATIONS[name](rng, frame, labels, state)
        msg = build_message(frame, labels, state['stamp'], state['frame_id'], state['field'])
        for tweak in state['tweaks']:
            tweak(msg)
        return serialise(msg)

    def huge(self):
        """Return a valid message of 64 KiB .. huge_max bytes."""
        rng = self.rng
        size = int(math.exp(rng.uniform(math.log(65536), math.log(self.huge_max))))
        frame = self.frames[rng.integers(len(self.frames))]
        msg = build_message(frame, LANDMARKS, random_stamp(rng))
        m = msg.markers[int(rng.integers(len(msg.markers)))]
        how = rng.integers(4)
        if how == 0:
            m.text = 'x' * size
        elif how == 1:
            m.texture.data = bytes(size)
        elif how == 2:
            m.mesh_file.data = rng.bytes(size)
        else:
            from geometry_msgs.msg import Point
            m.points = [Point(x=0.1, y=0.2, z=0.3)] * max(1, min(size // 24, 200_000))
        return serialise(msg)


# ---------------------------------------------------------------------------- mutations

def _nan(rng, frame, labels, state):
    if not len(frame):
        return frame, labels
    values = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324)
    for _ in range(int(rng.integers(1, 26))):
        frame[rng.integers(len(frame)), rng.integers(3)] = values[rng.integers(len(values))]
    return frame, labels


def _millimetres(rng, frame, labels, state):
    return frame * 1000.0, labels


def _far(rng, frame, labels, state):
    return frame + rng.choice([1e3, 1e6, 1e12, 1e300]) * rng.choice([-1.0, 1.0]), labels


def _collapse(rng, frame, labels, state):
    frame[:] = 0.0 if rng.random() < 0.5 else frame[0]
    return frame, labels


def _collinear(rng, frame, labels, state):
    if len(frame) < 3:
        return frame, labels
    bh0, bhx = frame[LANDMARKS.index('BH0')], frame[LANDMARKS.index('BHx')]
    frame[LANDMARKS.index('BHy')] = bh0 + rng.uniform(-2, 2) * (bhx - bh0)
    return frame, labels


def _duplicates(rng, frame, labels, state):
    if len(labels) < 2:
        return frame, labels
    for _ in range(int(rng.integers(1, 6))):
        labels[rng.integers(len(labels))] = labels[rng.integers(len(labels))]
    return frame, labels


def _unknown(rng, frame, labels, state):
    if len(labels) < 2:
        return frame, labels
    for _ in range(int(rng.integers(1, 26))):
        labels[rng.integers(len(labels))] = random_text(rng, int(rng.integers(0, 40)))
    return frame, labels


def _prefixed(rng, frame, labels, state):
    prefix = ['RHand:', 'LHand:', 'Subject 1:', ' ', '::'][rng.integers(5)]
    return frame, [prefix + label for label in labels]


def _empty_labels(rng, frame, labels, state):
    return frame, [''] * len(labels)


def _huge_labels(rng, frame, labels, state):
    if len(labels) < 2:
        return frame, labels
    labels[rng.integers(len(labels))] = random_text(rng, int(rng.integers(1000, 20000)))
    return frame, labels


def _frames(rng, frame, labels, state):
    choice = rng.integers(4)
    if choice == 0:
        state['frame_id'] = ''
    elif choice == 1:
        state['frame_id'] = random_text(rng, int(rng.integers(1, 300)))
    elif len(labels) > 1:
        others = rng.choice(len(labels), size=int(rng.integers(1, len(labels))),
                            replace=False)

        def tweak(msg, others=others):
            for k in others:
                if k < len(msg.markers):
                    msg.markers[k].header.frame_id = 'camera'
        state['tweaks'].append(tweak)
    return frame, labels


def _stamps(rng, frame, labels, state):
    extremes = [(-2**31, 0), (2**31 - 1, 999_999_999), (0, 2**32 - 1), (0, 0), (-1, 2**32 - 1),
                (1, 0)]
    state['stamp'] = extremes[rng.integers(len(extremes))]
    return frame, labels


def _actions(rng, frame, labels, state):
    if len(labels) < 2:
        return frame, labels
    values = [2, 3, 1, 5, -1, 2**31 - 1]
    chosen = rng.choice(len(labels), size=int(rng.integers(1, len(labels) + 1)), replace=False)
    actions = [values[rng.integers(len(values))] for _ in chosen]

    def tweak(msg):
        for k, action in zip(chosen, actions):
            if k < len(msg.markers):
                msg.markers[k].action = int(action)
    state['tweaks'].append(tweak)
    return frame, labels


def _count(rng, frame, labels, state):
    choice = rng.integers(4)
    if choice == 0:
        return frame[:0], []
    if choice == 1:
        keep = np.sort(rng.choice(len(labels), size=int(rng.integers(1, len(labels))),
                                  replace=False))
        return frame[keep], [labels[k] for k in keep]
    n = int(rng.integers(1, 40)) if choice == 2 else int(rng.integers(500, 4000))
    extra = rng.normal(0.3, 0.1, size=(n, 3))
    extra_labels = [LANDMARKS[rng.integers(len(LANDMARKS))] if rng.random() < 0.5
                    else f'extra{k}' for k in range(n)]
    return np.vstack([frame, extra]), labels + extra_labels


def _shuffle(rng, frame, labels, state):
    order = rng.permutation(len(labels))
    return frame[order], [labels[k] for k in order]


def _swap(rng, frame, labels, state):
    if len(labels) < 2:
        return frame, labels
    i, j = rng.choice(len(labels), size=2, replace=False)
    labels[i], labels[j] = labels[j], labels[i]
    return frame, labels


def _noise(rng, frame, labels, state):
    return frame + rng.normal(0.0, rng.choice([0.005, 0.02, 0.2]), size=frame.shape), labels


def _text_field(rng, frame, labels, state):
    state['field'] = 'text'
    return frame, labels


def _variable_fields(rng, frame, labels, state):
    state['tweaks'].append(lambda msg: with_variable_fields(msg, rng))
    return frame, labels


MUTATIONS = {
    'nan': _nan, 'millimetres': _millimetres, 'far': _far, 'collapse': _collapse,
    'collinear': _collinear, 'duplicates': _duplicates, 'unknown': _unknown,
    'prefixed': _prefixed, 'empty labels': _empty_labels, 'huge labels': _huge_labels,
    'frames': _frames, 'stamps': _stamps, 'actions': _actions, 'count': _count,
    'shuffle': _shuffle, 'swap': _swap, 'noise': _noise, 'text field': _text_field,
    'variable fields': _variable_fields,
}


# ---------------------------------------------------------------------------- the run

class Fuzz:
    """One fuzz run against one node process (restarted after a crash)."""

    def __init__(self, args, out_dir):
        from hand_kinematics.simulator import simulate
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.args = args
        self.out_dir = out_dir
        self.rng = np.random.default_rng(args.seed)
        s1 = simulate('S1', duration=1.5, rate=VALID_RATE, noise=0.0005, seed=args.seed)
        d2 = simulate('D2', duration=8.0, rate=VALID_RATE, noise=0.0005, seed=args.seed)
        self.s1 = s1.markers
        pick = np.linspace(0, len(d2.markers) - 1, args.valid_frames).round().astype(int)
        self.valid = d2.markers[pick]
        self.template = live_node.MarkerTemplate(LANDMARKS)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.peer = live_node.BenchPeer('hk_bench_fuzz', qos, keep_payloads=True)
        self.node = None
        self.starts = 0
        self.params = {'calibration_file': str(out_dir / 'calibration.yaml'),
                       'qos_reliability': args.reliability, 'qos_depth': args.qos_depth}
        self.batch = max(1, min(BATCH, args.qos_depth - 10))
        self.before = []  # the JointStates of the valid frames before the fuzz
        self.batches = self.sentinels = self.answered = self.identical = 0
        self.crashes = []
        self.stalls = []
        self.sink = None  # the control subscriber (live_node.MarkerSink)

    def start(self):
        """Start (or restart) the node and identify it; return the ~/identify answer."""
        self.starts += 1
        self.node = live_node.start_node(self.params, self.out_dir / f'node_{self.starts}.log')
        self.peer.wait_for_node(self.node)
        answer = live_node.identify(self.peer, self.template, self.s1, VALID_RATE,
                                    S1_STAMP * 10**9 + self.starts * 10**10)
        if not answer or not answer[0]:
            raise RuntimeError(f'~/identify failed: {answer}\n{self.node.log_tail()}')
        return answer

    def valid_outputs(self, stamp_s, tries=3):
        """
        Send the valid frames (paced); return their JointStates (None where none came).

        Over a best-effort subscription a frame may be lost: frames without an answer are
        sent again (with new stamps), up to ``tries`` times in all.
        """
        step = int(1e9 / VALID_RATE)
        out = [None] * len(self.valid)
        for attempt in range(tries):
            todo = [k for k, o in enumerate(out) if o is None]
            if not todo:
                break
            base = (stamp_s + 1000 * attempt) * 10**9
            since = self.peer.count()
            self.peer.publish_paced(
                lambda j: self.template.fill(base + j * step, self.valid[todo[j]]),
                len(todo), VALID_RATE)
            wanted = {base + j * step: k for j, k in enumerate(todo)}
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and any(out[k] is None for k in todo):
                for _, stamp, data in self.peer.received(since):
                    if stamp in wanted:
                        out[wanted[stamp]] = data
                time.sleep(0.05)
        return out

    def sentinel(self):
        """
        Send a valid frame with a stamp of its own; return its JointState, or None.

        Over a best-effort subscription a sentinel may be lost: up to SENTINEL_TRIES are
        sent (each awaited up to SENTINEL_TIMEOUT / SENTINEL_TRIES s).
        """
        for _ in range(SENTINEL_TRIES):
            k = self.sentinels
            self.sentinels += 1
            stamp = (SENTINEL_STAMP + k) * 10**9
            since = self.peer.count()
            self.peer.publish(self.template.fill(stamp, self.valid[k % len(self.valid)]))
            deadline = time.monotonic() + SENTINEL_TIMEOUT / SENTINEL_TRIES
            while time.monotonic() < deadline:
                for _, got, data in self.peer.received(since):
                    if got == stamp:
                        self.answered += 1
                        if same_output(data, self.before[k % len(self.valid)]):
                            self.identical += 1
                        return data
                if not self.node.alive():
                    return None
                time.sleep(0.005)
        return None

    def after_batch(self, batch, where):
        """Await a sentinel after a batch; record a stall or a crash (and restart)."""
        self.batches += 1
        if self.sentinel() is not None:
            return
        saved = self.out_dir / f'batch_{self.batches}'
        saved.mkdir(exist_ok=True)
        for k, (kind, payload) in enumerate(batch):
            (saved / f'case_{k:03d}_{kind.replace(" ", "_")}.bin').write_bytes(payload)
        if self.node.alive():
            self.stalls.append(where)
            print(f'  stall: no answer to {SENTINEL_TRIES} sentinels after {where} within '
                  f'{SENTINEL_TIMEOUT:g} s (the batch is in {saved}; replay it with '
                  f'--replay)', flush=True)
            return
        code = self.node.proc.returncode
        self.crashes.append(f'{where}: exit code {code}')
        print(f'  CRASH after {where}: exit code {code} (the batch is in {saved}; replay it '
              f'with --replay); log tail:\n{self.node.log_tail(30)}', flush=True)
        self.node.stop()
        self.start()


def same_output(a, b):
    """Return True if two JointState payloads are equal apart from the stamp (bytes 4-11)."""
    return a is not None and b is not None and a[:4] == b[:4] and a[12:] == b[12:]


def max_difference(a, b):
    """Return the largest |position difference| (rad) of two JointState payloads, or None."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    if a is None or b is None:
        return None
    ma, mb = deserialize_message(a, JointState), deserialize_message(b, JointState)
    if list(ma.name) != list(mb.name):
        return math.inf
    return float(np.max(np.abs(np.subtract(ma.position, mb.position)), initial=0.0))


def rejection_summary(statuses):
    """Sum the node's 'frames rejected: reason (n), ...' diagnostics into {reason: n}."""
    totals = {}
    for status in statuses:
        message = status.get('message', '')
        for group in re.findall(r'(?:^|; )frames rejected: ([^;]*)', message):
            for reason, n in re.findall(r'([^,(]+?) \((\d+)\)', group):
                totals[reason.strip()] = totals.get(reason.strip(), 0) + int(n)
        for n in re.findall(r'(?:^|; )(\d+) frames rejected: BH0-BHx', message):
            totals['millimetres?'] = totals.get('millimetres?', 0) + int(n)
    return totals


def received_total(statuses):
    """Return the sum of 'frames received' over the node's diagnostics periods (or None)."""
    values = [s.get('frames received') for s in statuses]
    if not values or any(v is None for v in values):
        return None
    return sum(int(v) for v in values)


def mib(kib):
    """Return a size in KiB as MiB text ('n/a' for None)."""
    return 'n/a' if kib is None else f'{kib / 1024:.1f} MiB'


def log_problems(path):
    """Return (tracebacks, error lines) in a node log."""
    try:
        text = Path(path).read_text(encoding='utf-8', errors='replace')
    except OSError:
        return 0, 0
    return text.count('Traceback'), len(re.findall(r'^\[(ERROR|FATAL)\]', text, re.M))


def run(args, out_dir):
    """Run the fuzz and print the report; the node process is always stopped."""
    fuzz = Fuzz(args, out_dir)
    try:
        if args.replay:
            return replay(args, out_dir, fuzz)
        return fuzz_and_report(args, out_dir, fuzz)
    finally:
        if fuzz.node is not None and fuzz.node.alive():
            fuzz.node.stop()
        if fuzz.sink is not None:
            fuzz.sink.stop()
        fuzz.peer.close()


def fuzz_and_report(args, out_dir, fuzz):
    """Identify the node, record the reference outputs, fuzz, compare; print the report."""
    peer = fuzz.peer
    time.sleep(1.0)  # discovery
    if peer.others():
        print(f'warning: other nodes on this ROS domain: {peer.others()}', flush=True)
    answer = fuzz.start()
    print(f'identified: {answer[1]}', flush=True)
    before = fuzz.valid_outputs(REFERENCE_STAMP)
    missing = sum(o is None for o in before)
    if missing:
        print(f'warning: {missing} of {len(before)} valid frames gave no JointState before '
              'the fuzz', flush=True)
    sink = None
    if not args.no_control:
        sink = fuzz.sink = live_node.MarkerSink(args.qos_depth, args.reliability)
        if not peer.wait_for_subscribers(2):
            print('warning: the control subscriber did not subscribe', flush=True)
    time.sleep(1.5)
    rss_before = live_node.rss_kib(fuzz.node.pid)
    sink_before = live_node.rss_kib(sink.pid) if sink else None
    diag_start = len(peer.diagnostics_since())
    fuzz.before = before
    maker = CaseMaker(fuzz.rng, fuzz.valid, args.huge_max)
    counts = {}
    skipped = 0
    sent_bytes = 0
    t0 = time.monotonic()
    case = 0
    while case < args.cases:
        batch = []
        for _ in range(min(fuzz.batch, args.cases - case)):
            kind, payload = maker.draw()
            case += 1
            counts[kind] = counts.get(kind, 0) + 1
            if not payload and args.reliability == 'reliable':
                skipped += 1  # see the module docstring: it would stall this DDS writer
                continue
            batch.append((kind, payload))
            sent_bytes += len(payload)
            fuzz.peer.publish(payload)
        fuzz.after_batch(batch, f'cases {case - len(batch)}..{case - 1}')
        if fuzz.batches % 10 == 0:
            print(f'  {case} cases, {time.monotonic() - t0:.0f} s, node RSS '
                  f'{mib(live_node.rss_kib(fuzz.node.pid))}', flush=True)
    elapsed = time.monotonic() - t0
    time.sleep(1.5)  # the last diagnostics period
    sink_after = live_node.rss_kib(sink.pid) if sink else None
    if sink:
        sink.stop()
    statuses = peer.diagnostics_since(diag_start)
    rss_after_fuzz = live_node.rss_kib(fuzz.node.pid)
    after = fuzz.valid_outputs(AFTER_STAMP)
    identical = [same_output(a, b) for a, b in zip(after, before)]
    unanswered = sum(a is None for a in after)
    diffs = [max_difference(a, b) for a, b, same in zip(after, before, identical) if not same]
    alive = fuzz.node.alive()
    s1_again = live_node.identify(peer, fuzz.template, fuzz.s1, VALID_RATE,
                                  (S1_STAMP + 10_000) * 10**9) if alive else None
    rss_after = live_node.rss_kib(fuzz.node.pid)
    peak = live_node.hwm_kib(fuzz.node.pid)
    node = fuzz.node
    code = node.stop()
    tracebacks, errors = 0, 0
    for k in range(1, fuzz.starts + 1):
        t, e = log_problems(out_dir / f'node_{k}.log')
        tracebacks, errors = tracebacks + t, errors + e
    received = received_total(statuses)
    crashes, stalls = fuzz.crashes, fuzz.stalls
    print()
    print(f'fuzz cases: {args.cases} in {elapsed:.1f} s ({args.cases / elapsed:.0f}/s), '
          f'{sent_bytes / 2**20:.1f} MiB published, seed {args.seed}, node subscription '
          f'{args.reliability}, depth {args.qos_depth}, {fuzz.batch} cases per sentinel')
    print('  by kind: ' + ', '.join(f'{k} {v}' for k, v in sorted(counts.items())))
    if skipped:
        print(f'  not sent: {skipped} empty payloads (a zero-length sample stalls a reliable '
              'Fast DDS writer; see the module docstring)')
    if received is not None:
        print(f'  messages the node received meanwhile (its /diagnostics): {received} (sent: '
              f'{args.cases - skipped} cases + {fuzz.sentinels} sentinels'
              + (f' + the identification frames of {fuzz.starts - 1} restarts'
                 if fuzz.starts > 1 else '') + ')')
    reasons = rejection_summary(statuses)
    print('  rejected by the node (its /diagnostics): ' + (', '.join(
        f'{k} {v}' for k, v in sorted(reasons.items())) or 'none reported'))
    longest = max((len(s.get('message', '').encode()) for s in statuses), default=0)
    print(f'  longest /diagnostics status message: {longest} bytes')
    print(f'crashes: {len(crashes)}' + (f' ({"; ".join(crashes)})' if crashes else ''))
    print(f'stalls (alive, no answer within {SENTINEL_TIMEOUT:g} s): {len(stalls)}'
          + (f' ({"; ".join(stalls)})' if stalls else ''))
    print(f'node restarts: {fuzz.starts - 1}; tracebacks in the node logs: {tracebacks}; '
          f'ERROR/FATAL lines: {errors}; exit code after SIGINT: {code}')
    print(f'sentinels during the fuzz: {fuzz.sentinels} sent, {fuzz.answered} answered, '
          f'{fuzz.identical} identical to the reference')
    grown = (f'{(rss_after_fuzz - rss_before) / 1024:+.1f} MiB'
             if rss_before and rss_after_fuzz else 'n/a')
    print(f'node RSS: before the fuzz {mib(rss_before)}, after it {mib(rss_after_fuzz)} '
          f'({grown}), at the end {mib(rss_after)}; peak (VmHWM) {mib(peak)}')
    if sink_before and sink_after:
        print(f'control subscriber RSS (a raw markers subscription that does nothing, same '
              f'QoS: what DDS and rclpy keep): {mib(sink_before)} -> {mib(sink_after)} '
              f'({(sink_after - sink_before) / 1024:+.1f} MiB); the node beyond it: '
              f'{(rss_after_fuzz - rss_before - sink_after + sink_before) / 1024:+.1f} MiB')
    largest = max((d for d in diffs if d is not None), default=None)
    print(f'valid frames after the fuzz: node alive {"yes" if alive else "NO"}, '
          f'{sum(identical)} of {len(before)} JointStates identical to before the fuzz, '
          f'{unanswered} unanswered ({"IDENTICAL" if all(identical) else "NOT IDENTICAL"})'
          + (f'; largest difference {largest:.3g} rad' if largest is not None else ''))
    print('~/identify after the fuzz: '
          + (f'answered (success={s1_again[0]}): {s1_again[1]}' if s1_again else 'NO ANSWER'))
    print(live_node.describe_machine())
    return 0


def replay(args, out_dir, fuzz):
    """Publish saved cases (``--replay DIR``) one by one, each followed by a sentinel."""
    files = sorted(Path(args.replay).glob('*.bin'))
    print(f'replaying {len(files)} cases from {args.replay}', flush=True)
    fuzz.start()
    fuzz.before = fuzz.valid_outputs(REFERENCE_STAMP)
    for path in files:
        payload = path.read_bytes()
        if payload or args.reliability != 'reliable':
            fuzz.peer.publish(payload)
        reply = fuzz.sentinel()
        if reply is None:
            print(f'{path.name} ({len(payload)} bytes): no answer to the next sentinel (node '
                  f'{"alive" if fuzz.node.alive() else "DEAD"})', flush=True)
            return 0
    print(f'every sentinel answered ({fuzz.identical} of {fuzz.sentinels} identical)')
    return 0


def main(argv=None):
    """Parse the options and run the fuzz."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', type=int, default=None,
                        help='fuzz cases (default 10000; 1000 with --quick)')
    parser.add_argument('--quick', action='store_true',
                        help='1000 cases, huge messages up to 2 MiB, 20 valid frames')
    parser.add_argument('--seed', type=int, default=0, help='seed of every random draw')
    parser.add_argument('--reliability', choices=('best_effort', 'reliable'),
                        default='best_effort',
                        help="the node's qos_reliability (default best_effort, its default)")
    parser.add_argument('--qos-depth', type=int, default=100,
                        help="the node's qos_depth (default 100, its default); a batch is at "
                             'most depth - 10 cases')
    parser.add_argument('--no-control', action='store_true',
                        help='no control subscriber (a process with a plain raw markers '
                             'subscription, whose RSS growth is what DDS itself keeps)')
    parser.add_argument('--dynamic-reader-history', action='store_true',
                        help='give every DDS reader (node, control) the DYNAMIC history memory '
                             "policy (docs/node.md: what bounds the middleware's own growth)")
    parser.add_argument('--replay', default=None, metavar='DIR',
                        help='publish the saved cases (*.bin) of DIR one by one instead, and '
                             'report the first one after which the node stops answering')
    parser.add_argument('--logs', default=None, metavar='DIR',
                        help='keep the node logs and any crashing batch in DIR (default: a '
                             'temporary folder, removed)')
    args = parser.parse_args(argv)
    if args.cases is None:
        args.cases = 1000 if args.quick else 10000
    args.huge_max = 2 * 2**20 if args.quick else 8 * 2**20
    args.valid_frames = 20 if args.quick else 50
    # SIGTERM unwinds like Ctrl-C, so that the node process is stopped.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    live_node.prepare_environment()
    with tempfile.TemporaryDirectory(prefix='hk-fuzz-') as tmp:
        out_dir = Path(args.logs or tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        if args.dynamic_reader_history:
            live_node.use_dynamic_reader_history(out_dir)
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        print(live_node.describe_machine(), flush=True)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        try:
            return run(args, out_dir)
        finally:
            rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
