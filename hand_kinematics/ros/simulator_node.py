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
A motion-capture simulator node: the independent simulated hand as a MarkerArray stream.

The whole trial (``hand_kinematics.simulator.simulate_sequence``, noise-free) is computed once
at start-up at the publish rate; frame k is then published at ``t0 + k / rate``, with fresh
Gaussian marker noise (``noise``, from a generator seeded by ``seed``) added as it goes out:

* ``markers`` (visualization_msgs/MarkerArray): 25 SPHERE markers, ``ns`` = ``text`` = the
  formatted label, ``id`` = landmark index, one ``header.stamp`` (now, ROS clock) for all
  markers of a frame, ``header.frame_id`` = ``frame_id``, positions in metres;
* ``~/truth/joint_states`` (sensor_msgs/JointState): the true 26 joint angles (rad), prefixed
  names, the same stamp as the frame's markers;
* ``~/truth/cors`` (visualization_msgs/MarkerArray): the 15 true centres of rotation, one
  SPHERE marker each (``ns`` = ``text`` = the CoR name, ``CORS`` order), in ``frame_id`` (m),
  the same stamp as the frame's markers;
* ``~/truth/subject`` (std_msgs/String, transient local, sent once): YAML of the simulated
  subject (``subject``, ``subject_seed``, ``hand_length``, ``bone_lengths``, ``offsets``,
  ``axis_tilts``; metres and radians);
* ``~/phase`` (std_msgs/String, transient local): the current task (``S1`` ... ``ROM``,
  ``HOLD``), sent when it changes, and ``done`` after the last frame if ``loop`` is false.

Subject (``subject``): ``table`` is a hand whose bones are the anthropometric table for
``hand_length`` and whose skin offsets are the packaged defaults; ``random`` is
``simulator.random_subject(subject_seed, hand_length, bone_sd, offset_sd, oblique)``, bones
and offsets that differ from the tables (and, with ``oblique``, tilted joint axes).

Phase sequencing: a ``HOLD`` task is the hand resting still and flat (posture S1, at the base
pose: every task starts and ends there) for at least its duration, and then until the
``~/advance`` service (std_srvs/Trigger) is called; the last frame is repeated meanwhile, with
fresh noise and the current stamp. An operator (e.g. ``tools/demo.py``) calls the node's
services while the hand holds, then lets the trial go on.

Speed: each MarkerArray is serialised once as a template; per frame only the stamps and
coordinates are overwritten in the bytes (``marker_reader.marker_field_offsets``) and the bytes
are published raw. Building and serialising 25 Marker objects per frame would cost ~1 ms.
Scheduling: by default a dedicated thread sleeps until each frame's deadline
(``scheduler: thread``); an rclpy wall timer (``scheduler: timer``) is the alternative. If the
thread falls more than 10 frames behind (a stalled machine) it re-anchors its schedule instead
of bursting.
"""

import math
import threading
import time
from typing import Any, Dict, List, Optional

from hand_kinematics.model import CORS, LANDMARKS, prefixed_joint_names
from hand_kinematics.ros.main import run_node
from hand_kinematics.ros.marker_reader import marker_field_offsets
from hand_kinematics.ros.parameters import (
    choice_reason, declare_table, validated_update, value_range)
from hand_kinematics.simulator import (
    DEFAULT_DURATIONS, random_subject, simulate_sequence, TASKS)
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray
import yaml

__all__ = ['HOLD', 'main', 'MocapSimulatorNode', 'PARAMETERS', 'SIM_TASKS', 'SUBJECTS',
           'validate_parameter']

#: Frames a late thread may fall behind before it re-anchors its schedule.
_MAX_LAG_FRAMES = 10
#: Marker sphere diameter (m).
_MARKER_SCALE = 0.012
#: Sphere diameter of the truth CoR markers (m).
_COR_SCALE = 0.006
#: The task that holds the hand still in S1 until ~/advance (module docstring).
HOLD = 'HOLD'
#: Least duration of a HOLD (s) when ``durations`` is [0.0].
HOLD_DEFAULT_DURATION = 1.0
#: Tasks the node plays: the simulator's tasks and HOLD.
SIM_TASKS = TASKS + (HOLD,)
#: Simulated subjects: anthropometric table, or random_subject.
SUBJECTS = ('table', 'random')
#: Seeds are 31-bit.
_SEED_RANGE = value_range(0, 2**31 - 1, integer=True)


def _fixed(extra: Optional[Dict[str, Any]] = None, constraints: str = '') -> Dict[str, Any]:
    """Return descriptor fields of a read-only parameter (it fixes the precomputed trial)."""
    out = dict(extra or {}, read_only=True)
    if constraints:
        out['additional_constraints'] = constraints
    return out


#: (name, default, description, extra descriptor fields), as the other nodes' tables
#: (``parameters.declare_table``). All but ``loop`` fix the precomputed trial: read-only.
PARAMETERS = [
    ('rate', 100.0, 'Publish rate = simulation sample rate (Hz), [1, 5000]. Read-only.',
     _fixed(value_range(1.0, 5000.0))),
    ('tasks', ['S1', 'D1', 'D2', 'D3'], 'Tasks of the simulated trial, in order; HOLD = the '
     'hand still in S1 until ~/advance. Read-only.',
     _fixed(constraints='each of ' + ' '.join(SIM_TASKS))),
    ('durations', [0.0], 'Duration of each task (s; for HOLD the least hold); [0.0] = the '
     f'simulator defaults {DEFAULT_DURATIONS} and {HOLD_DEFAULT_DURATION:g} s for HOLD. '
     'Read-only.', _fixed(constraints='one positive value per task')),
    ('noise', 0.0005, 'Standard deviation of the marker noise per coordinate (m), [0, 0.01]. '
     'Read-only.', _fixed(value_range(0.0, 0.01))),
    ('seed', 0, 'Seed of every random draw (pose, noise), [0, 2^31 - 1]. Read-only.',
     _fixed(_SEED_RANGE)),
    ('side', 'right', "Simulated hand side: 'right' or 'left'. Read-only.",
     _fixed(constraints='right or left')),
    ('hand_length', 0.1838, 'Hand length HL (m) of the simulated subject, [0.10, 0.30]. '
     'Read-only.', _fixed(value_range(0.10, 0.30))),
    ('subject', 'table', "Simulated subject: 'table' (bones from the anthropometric table, "
     "default skin offsets) or 'random' (random_subject: bones and offsets differ from the "
     'tables). Read-only.', _fixed(constraints='table or random')),
    ('subject_seed', 0, 'Seed of the random subject (subject random), [0, 2^31 - 1]. '
     'Read-only.', _fixed(_SEED_RANGE)),
    ('bone_sd', 0.05, 'Relative standard deviation of each bone from the table (fraction, '
     'subject random), [0, 0.15]. Read-only.', _fixed(value_range(0.0, 0.15))),
    ('offset_sd', 0.002, 'Standard deviation of each skin offset ||h|| from its default (m, '
     'subject random), [0, 0.005]. Read-only.', _fixed(value_range(0.0, 0.005))),
    ('oblique', False, 'Tilted (non-ideal) joint axes (bool, subject random). Read-only.',
     _fixed()),
    ('world_motion', True, 'Slow motion of the whole hand during dynamic tasks (bool). '
     'Read-only.', _fixed()),
    ('frame_id', 'mocap', 'header.frame_id of every marker (the mocap frame). Read-only.',
     _fixed(constraints='not empty')),
    ('label_format', '{label}', 'Python format string of each marker label (ns and text), '
     'e.g. RHand:{label}. Read-only.', _fixed(constraints='must contain {label}')),
    ('prefix', '', "Prefix of the truth joint names; '' = rh_ (right) or lh_ (left). "
     'Read-only.', _fixed()),
    ('scheduler', 'thread', "'thread': a dedicated thread sleeps until each deadline; "
     "'timer': an rclpy timer. Read-only.", _fixed(constraints='thread or timer')),
    ('wait_for_subscribers', 0, 'Hold frame 0 until the markers topic has this many '
     'subscriptions (count), [0, 100]; 0 = start at once. Read-only.',
     _fixed(value_range(0, 100, integer=True))),
    ('wait_timeout', 30.0, 'Longest wait for wait_for_subscribers (s), [0, 3600]; then start '
     'anyway. Read-only.', _fixed(value_range(0.0, 3600.0))),
    ('loop', False, 'Restart the trial after its last frame (bool); false: stop publishing.',
     {}),
]

_CHOICES = {'side': ('right', 'left'), 'subject': SUBJECTS, 'scheduler': ('thread', 'timer')}


def validate_parameter(name: str, value: Any) -> Optional[str]:
    """
    Return an error message for a bad parameter value, or None if it is acceptable.

    Parameters
    ----------
    name : str
        Parameter name (a name of PARAMETERS).
    value : object
        Proposed value.

    Returns
    -------
    str or None
        Why the value is rejected.

    """
    reason = choice_reason(name, value, _CHOICES)
    if reason is not None:
        return reason
    if name == 'rate' and not 1.0 <= value <= 5000.0:
        return f'rate must be in [1, 5000] Hz, got {value}'
    if name == 'tasks':
        bad = [t for t in value if t not in SIM_TASKS]
        if not value or bad:
            return f'tasks must be a non-empty list of {SIM_TASKS}, got {list(value)}'
    if name == 'durations' and any(not d > 0.0 for d in value) and list(value) != [0.0]:
        return f'durations must be positive (s), got {list(value)}'
    if name == 'noise' and not 0.0 <= value <= 0.01:
        return f'noise must be in [0, 0.01] m, got {value}'
    if name == 'hand_length' and not 0.10 <= value <= 0.30:
        return f'hand_length must be in [0.10, 0.30] m (metres, not mm), got {value}'
    if name == 'label_format':
        if '{label}' not in value:
            return f'label_format must contain {{label}}, got {value!r}'
        try:
            value.format(label='BH0')
        except (KeyError, IndexError, ValueError) as exc:
            return f'label_format {value!r} is not a valid format string ({exc})'
    if name == 'frame_id' and not value:
        return 'frame_id must not be empty'
    return None


class _MarkerTemplate:
    """A serialised MarkerArray whose stamps and positions are overwritten in its bytes."""

    def __init__(self, serialized: bytes) -> None:
        template = bytearray(serialized)
        order, stamp_offsets, position_offsets = marker_field_offsets(bytes(template))
        # Views whose element k sits at byte 4 + k * size: body offsets are aligned to the
        # element size relative to byte 4 (the end of the encapsulation header).
        n_words = (len(template) - 4) // 4
        self._stamps = np.ndarray((n_words,), dtype=order + 'u4', buffer=template, offset=4)
        n_doubles = (len(template) - 4) // 8
        self._positions = np.ndarray((n_doubles,), dtype=order + 'f8', buffer=template,
                                     offset=4)
        self._sec_idx = (stamp_offsets - 4) // 4
        self._nanosec_idx = self._sec_idx + 1
        self._pos_idx = ((position_offsets - 4) // 8)[:, None] + np.arange(3)
        self._template = template

    def fill(self, sec: int, nanosec: int, positions: np.ndarray) -> bytes:
        """Return the serialised message with these stamps and (K, 3) positions (bytes)."""
        self._stamps[self._sec_idx] = np.uint32(sec & 0xFFFFFFFF)
        self._stamps[self._nanosec_idx] = nanosec
        self._positions[self._pos_idx] = positions
        return bytes(self._template)


def _subject_yaml(kind, seed, trial):
    """Return the YAML text of ``~/truth/subject`` (metres, radians)."""
    truth = {
        'subject': kind,
        'subject_seed': int(seed) if kind == 'random' else None,
        'hand_length': float(trial.hand_length),
        'bone_lengths': {d: {b: float(v) for b, v in bones.items()}
                         for d, bones in trial.bone_lengths.items()},
        'offsets': {c: float(trial.offsets[c]) for c in CORS},
        'axis_tilts': {j: [float(a), float(b)] for j, (a, b) in trial.axis_tilts.items()},
    }
    return yaml.safe_dump(truth, sort_keys=False)


class MocapSimulatorNode(Node):
    """Publish a precomputed simulated hand trial as MarkerArray frames, with its truth."""

    def __init__(self, **kwargs: Any) -> None:
        self._stop = threading.Event()
        self._thread = None
        super().__init__('mocap_simulator', **kwargs)
        try:
            values = self._declare_parameters()
        except ValueError:
            self.destroy_node()
            raise
        self._rate = float(values['rate'])
        self._loop = bool(values['loop'])
        tasks = list(values['tasks'])
        if values['durations'] == [0.0]:
            durations = [HOLD_DEFAULT_DURATION if t == HOLD else DEFAULT_DURATIONS[t]
                         for t in tasks]
        else:
            durations = list(values['durations'])
        if values['subject'] == 'random':
            try:
                subject = random_subject(
                    values['subject_seed'], hand_length=values['hand_length'],
                    bone_sd=values['bone_sd'], offset_sd=values['offset_sd'],
                    oblique=values['oblique'])
            except ValueError as exc:
                self.destroy_node()
                raise ValueError(f'mocap_simulator: subject random: {exc}') from None
            who = {'subject': subject}
        else:
            who = {'hand_length': values['hand_length']}
        # A HOLD is S1 in the precomputed trial; the player repeats its last frame until
        # ~/advance. Noise is added per published frame (a held frame gets fresh noise).
        trial = simulate_sequence(
            tasks=['S1' if t == HOLD else t for t in tasks], durations=durations,
            side=values['side'], rate=self._rate, noise=0.0, seed=values['seed'],
            world_motion=values['world_motion'], **who)
        self._noise = float(values['noise'])
        self._noise_rng = np.random.default_rng(
            np.random.SeedSequence([int(values['seed']), 0x6E6F6973]))
        self._time = trial.time
        self._markers = np.ascontiguousarray(trial.markers, dtype=np.float64)
        self._cors = np.ascontiguousarray(trial.cors, dtype=np.float64)
        self._q = trial.q
        self._phases = [(task, t0, t1) for task, (_, t0, t1) in zip(tasks, trial.phases)]
        self._phase_of_frame = self._phase_indices(trial.time, trial.phases)
        self._n_frames = len(trial.time)
        # Last frame of every HOLD phase (where the player waits for ~/advance).
        self._hold_last = {}
        for p, (task, _, _) in enumerate(self._phases):
            frames = np.flatnonzero(self._phase_of_frame == p)
            if task == HOLD and len(frames):
                self._hold_last[p] = int(frames[-1])
        self._released = set()
        self._holding = None  # phase index while a HOLD waits for ~/advance
        labels = [values['label_format'].format(label=label) for label in LANDMARKS]
        self._labels = labels
        prefix = values['prefix'] or ('rh_' if values['side'] == 'right' else 'lh_')
        self._joint_names = list(prefixed_joint_names(prefix))
        self._marker_msg = self._marker_template(labels, values['frame_id'])
        self._cor_msg = self._marker_template(list(CORS), values['frame_id'], _COR_SCALE,
                                              (0.1, 0.8, 0.2))
        self._truth = JointState(name=self._joint_names)
        self._pub = self.create_publisher(MarkerArray, 'markers', 10)
        self._truth_pub = self.create_publisher(JointState, '~/truth/joint_states', 10)
        self._cor_pub = self.create_publisher(MarkerArray, '~/truth/cors', 10)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._phase_pub = self.create_publisher(String, '~/phase', latched)
        self._subject_pub = self.create_publisher(String, '~/truth/subject', latched)
        self._subject_pub.publish(String(data=_subject_yaml(
            values['subject'], values['subject_seed'], trial)))
        self._advance_srv = self.create_service(Trigger, '~/advance', self.on_advance)
        self._frame = 0
        self._last_phase = None
        self._published = 0
        self._t_first = time.monotonic()
        self._lock = threading.Lock()
        self._timer = None
        what = (f'random subject (seed {values["subject_seed"]}, bone sd '
                f'{values["bone_sd"]:g}, offset sd {values["offset_sd"] * 1e3:g} mm'
                f'{", oblique axes" if values["oblique"] else ""})'
                if values['subject'] == 'random' else 'table subject')
        self.get_logger().info(
            f'{self._n_frames} frames of {"+".join(tasks)} '
            f'({self._time[-1]:.1f} s{" + holds" if self._hold_last else ""}) at '
            f'{self._rate:g} Hz on {self._pub.topic_name}, {what}, hand length '
            f'{trial.hand_length:.4f} m, labels {labels[0]!r}..., scheduler '
            f'{values["scheduler"]}')
        self._wait_for = int(values['wait_for_subscribers'])
        self._wait_until = time.monotonic() + float(values['wait_timeout'])
        if values['scheduler'] == 'timer':
            self._timer = self.create_timer(1.0 / self._rate, self.on_timer)
        else:
            self._thread = threading.Thread(target=self._run, name='mocap_simulator',
                                            daemon=True)
            self._thread.start()

    def _subscribers_ready(self):
        """Return True once wait_for_subscribers is met (or its timeout has passed)."""
        if self._wait_for <= 0:
            return True
        if self._pub.get_subscription_count() >= self._wait_for:
            self.get_logger().info(f'{self._wait_for} subscription(s) matched: starting')
            self._wait_for = 0
            return True
        if time.monotonic() > self._wait_until:
            self.get_logger().warning(
                f'only {self._pub.get_subscription_count()} of {self._wait_for} subscriptions '
                'matched before wait_timeout: starting anyway')
            self._wait_for = 0
            return True
        return False

    def _declare_parameters(self) -> Dict[str, Any]:
        """Declare the parameter table; return the values (ValueError naming a bad one)."""
        self._values: Dict[str, Any] = {}
        self.add_on_set_parameters_callback(self.on_set_parameters)
        try:
            self._values.update(declare_table(self, PARAMETERS))
        except ParameterException as exc:
            raise ValueError(f'mocap_simulator: {exc}') from None
        values = dict(self._values, tasks=list(self._values['tasks']),
                      durations=list(self._values['durations']))
        durations = values['durations']
        if durations != [0.0] and len(durations) != len(values['tasks']):
            raise ValueError(f'mocap_simulator: durations must have one value per task '
                             f'({len(values["tasks"])}), got {durations}')
        return values

    @staticmethod
    def _phase_indices(t, phases):
        """Return the phase index of every frame (phase k covers [t_start, t_end))."""
        starts = np.array([p[1] for p in phases])
        return np.clip(np.searchsorted(starts, t + 1e-9, side='right') - 1, 0, len(phases) - 1)

    @staticmethod
    def _marker_template(labels, frame_id, scale=_MARKER_SCALE, colour=(0.9, 0.6, 0.1)):
        """Return a _MarkerTemplate of SPHERE markers named ``labels`` in ``frame_id``."""
        msg = MarkerArray()
        for i, label in enumerate(labels):
            m = Marker(ns=label, text=label, id=i, type=Marker.SPHERE, action=Marker.ADD)
            m.header.frame_id = frame_id
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color.r, m.color.g, m.color.b = colour
            m.color.a = 1.0
            msg.markers.append(m)
        return _MarkerTemplate(serialize_message(msg))

    @property
    def n_frames(self) -> int:
        """Return the number of frames of the precomputed trial."""
        return self._n_frames

    @property
    def labels(self) -> List[str]:
        """Return the 25 published marker labels, formatted, in LANDMARKS order."""
        return list(self._labels)

    def on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Validate parameter values (at start too); only ``loop`` changes at run time."""
        result = validated_update(params, validate_parameter, self._values)
        if result.successful:
            self._loop = bool(self._values.get('loop', False))
        return result

    def on_timer(self) -> None:
        """Publish the next frame (timer scheduler)."""
        if not self._subscribers_ready():
            return
        if not self.publish_next():
            self._timer.cancel()

    def _run(self):
        """Publish frames on a deadline schedule (thread scheduler)."""
        period = 1.0 / self._rate
        while not self._subscribers_ready():
            if self._stop.wait(0.01):
                return
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            deadline = start + k * period
            delay = deadline - time.monotonic()
            if delay > 0.0:
                if self._stop.wait(delay):
                    break
            elif -delay > _MAX_LAG_FRAMES * period:
                start, k = time.monotonic(), 0  # re-anchor, don't burst
            try:
                if not self.publish_next():
                    break
            except Exception as exc:  # context shut down under us
                if self._stop.is_set() or not self.context.ok():
                    break
                self.get_logger().error(f'publishing failed: {exc}')
                raise
            k += 1

    def _next_frame(self, k):
        """Return the frame after ``k``: ``k`` again while a HOLD waits for ~/advance."""
        phase = int(self._phase_of_frame[k])
        if self._hold_last.get(phase) == k and phase not in self._released:
            if self._holding != phase:
                self._holding = phase
                self.get_logger().info('HOLD: the hand rests still and flat until ~/advance')
            return k
        return k + 1

    def publish_next(self) -> bool:
        """
        Publish the next frame (markers, truth, phase on change).

        Returns
        -------
        bool
            False once the trial has ended and ``loop`` is false (nothing was published).

        """
        with self._lock:
            k = self._frame
            if k >= self._n_frames:
                if not self._loop:
                    return False
                k = 0
                self._released.clear()
                self._holding = None
            self._frame = self._next_frame(k)
            now = self.get_clock().now()
            sec, nanosec = now.seconds_nanoseconds()
            markers = self._markers[k]
            if self._noise > 0.0:
                markers = markers + self._noise_rng.normal(0.0, self._noise, markers.shape)
            self._pub.publish(self._marker_msg.fill(sec, nanosec, markers))
            truth = self._truth
            truth.header.stamp.sec = sec
            truth.header.stamp.nanosec = nanosec
            truth.position = self._q[k].tolist()
            self._truth_pub.publish(truth)
            self._cor_pub.publish(self._cor_msg.fill(sec, nanosec, self._cors[k]))
            phase = int(self._phase_of_frame[k])
            if phase != self._last_phase:
                self._last_phase = phase
                self._phase_pub.publish(String(data=self._phases[phase][0]))
            self._published += 1
            if self._published == 1:
                self._t_first = time.monotonic()
            if self._frame >= self._n_frames and not self._loop:
                self._phase_pub.publish(String(data='done'))
                elapsed = time.monotonic() - self._t_first
                rate = (self._published - 1) / elapsed if elapsed > 0 else math.nan
                self.get_logger().info(f'trial finished after {self._published} frames in '
                                       f'{elapsed:.3f} s (achieved rate {rate:.1f} Hz)')
            return True

    def on_advance(self, request: Trigger.Request,
                   response: Trigger.Response) -> Trigger.Response:
        """End the current HOLD (after its least duration); refuse outside a HOLD."""
        with self._lock:
            phase = self._last_phase
            task = self._phases[phase][0] if phase is not None else None
            if task != HOLD or phase in self._released:
                response.success = False
                response.message = (
                    f'{HOLD} already released' if task == HOLD else
                    f'not holding (phase {task or "not started"})') + (
                    f': ~/advance ends a {HOLD} phase')
                return response
            self._released.add(phase)
            left = max(0, self._hold_last[phase] - self._frame) / self._rate
            following = (self._phases[phase + 1][0] if phase + 1 < len(self._phases)
                         else 'the end of the trial')
        response.success = True
        response.message = (f'{HOLD} released: {following} follows'
                            + (f' after the least hold ({left:.1f} s)' if left > 0 else ''))
        self.get_logger().info(f'~/advance: {response.message}')
        return response

    def destroy_node(self) -> None:
        """Stop the publishing thread, then destroy the node."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        return super().destroy_node()


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator until Ctrl-C or SIGTERM (console script ``mocap_simulator``)."""
    return run_node(MocapSimulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
