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
The ``hand_kinematics_node``: motion-capture markers in, skeletal hand out.

Subscribes ``markers`` (visualization_msgs/MarkerArray), publishes ``joint_states``
(sensor_msgs/JointState), TF (``{marker frame} -> {prefix}bh -> {prefix}cor_<cor>``, static
``{prefix}bh -> {prefix}bt``), ``~/markers_estimated`` and ``/diagnostics``; offers the
``~/identify``, ``~/start_recording``, ``~/stop_recording`` and ``~/reset`` services
(std_srvs/Trigger). See ``docs/node.md``.

Threads: every callback runs in the executor's one thread. The one exception is the bundle
adjustment of ``~/stop_recording`` (``identification_method: 'motion'``, seconds to tens of
seconds), which runs in a worker thread on copies of the frames: the service callback is a
coroutine that awaits it (a guard condition wakes the executor when it is done), so marker
frames keep being processed and published meanwhile, and the new calibration is installed
by the executor thread. Services that would change the calibration answer "busy" meanwhile.
"""

import math
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hand_kinematics.calibration import (
    BH_FITS, CalibrationError, COR_ORDERS, IDENTIFICATION_METHODS, load_calibration,
    PALM_ARC_MODELS, save_calibration, SIDES)
from hand_kinematics.identification import identify_dynamic, identify_reference
from hand_kinematics.kinematics.frames import bh_from_markers
from hand_kinematics.model.names import CORS, DIGITS, LANDMARKS, prefixed_joint_names
from hand_kinematics.model.offsets import load_offsets, OFFSET_RANGE
from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline, MAX_PLAUSIBLE_CLUSTER_EDGE
from hand_kinematics.ros import conversions
from hand_kinematics.ros.marker_reader import MarkerArrayReader, parsed_from_msg
from hand_kinematics.ros.parameters import (
    choice_reason, declare_table, validated_update, value_range)
from hand_kinematics.ros.templates import JointStateTemplate, TemplateCache, TFMessageTemplate
from hand_kinematics.ros.tf import (
    serialized_sender, StaticTransformBroadcaster, TransformBroadcaster)
from hand_kinematics.subject import (
    GAP_TOLERANCE, IdentificationError, identify_subject, still_reference)
import numpy as np
from rcl_interfaces.msg import (
    Parameter as ParameterMsg, ParameterType, ParameterValue, SetParametersResult)
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'hand_kinematics_node'

#: Fewest buffered frames ~/identify accepts.
MIN_REFERENCE_FRAMES = 10
#: Fewest recorded frames ~/stop_recording accepts.
MIN_DYNAMIC_FRAMES = 30
#: A marker missing in more than this fraction of the window is "missing".
MAX_MISSING_FRACTION = 0.5
#: Ring buffer of recent marker frames (enough for 10 s at 800 Hz).
BUFFER_FRAMES = 8192
#: Latency samples kept per diagnostics period.
LATENCY_SAMPLES = 8192
#: Per-digit WARN thresholds (m): circle-intersection gap, mean marker error X - X-hat.
GAP_WARN = 0.002
ERROR_WARN = 0.003
#: How often (s) the same bad-input warning may be logged.
LOG_THROTTLE = 5.0
#: A marker time that goes back more than this (s) empties the frame buffer.
TIME_JUMP = 1.0

NOT_IDENTIFIED = 'not identified: call ~/identify with the hand still and flat (S1)'
NO_REFERENCE = ('no reference posture S1 in this session (identification from motion needs '
                'the frames of a ~/identify): call ~/identify with the hand still and flat, '
                'then record')
#: The CoRs of each digit, as (index in CORS, name).
_DIGIT_CORS = {d: [(k, c) for k, c in enumerate(CORS) if c.startswith(d + '_')]
               for d in DIGITS}


_NEXT_ID = ' Takes effect at the next identification.'

#: (name, default, description, extra descriptor fields). Defaults match
#: config/hand_kinematics.yaml (a test checks it).
PARAMETERS = [
    ('side', 'right', "Hand that wears the markers: 'right' or 'left'." + _NEXT_ID, {}),
    ('prefix', '', "Joint/TF name prefix; '' = 'rh_' for a right hand, 'lh_' for a left "
     'hand.' + _NEXT_ID, {}),
    ('hand_length', 0.1838, 'Hand length HL (m), wrist crease to middle fingertip, '
     '[0.05, 0.40].' + _NEXT_ID, value_range(0.05, 0.40)),
    ('offsets_file', '', "YAML of marker-to-CoR distances ||h|| (m) per CoR; '' = the "
     'packaged config/marker_offsets.yaml.' + _NEXT_ID, {}),
    ('label_source', 'ns', "Marker field that carries the label: 'ns' or 'text'.", {}),
    ('label_prefix', '', "Prefix stripped from every label (e.g. 'RHand:', a Vicon subject "
     "name + ':').", {}),
    ('label_map', [''], "Entries 'their_label=canonical' (canonical: BH0 ... Tip5); empty "
     'entries are ignored.', {'type': ParameterType.PARAMETER_STRING_ARRAY}),
    ('unit_scale', 1.0, 'Factor from the source unit to metres, (0, 1]: 1.0 for metres, '
     '0.001 for millimetres.', value_range(0.0, 1.0)),
    ('calibration_file', '', 'Calibration YAML loaded at start and written by the services; '
     "'' = $ROS_HOME/hand_kinematics/calibration_<side>.yaml (ROS_HOME default ~/.ros). "
     'A change takes effect at the next save (it is not loaded).', {}),
    ('reference_window', 1.0, 'Seconds of recent frames ~/identify uses (s), [0.1, 10].',
     value_range(0.1, 10.0)),
    ('stillness_threshold', 0.003, 'Largest marker spread (m, distance from its mean) in the '
     'reference window for the hand to count as still, [0.0001, 0.05].',
     value_range(0.0001, 0.05)),
    ('thumb_dof', 6, 'Thumb model: 6 (paper, passive IP pronation), 5 or 4 DoF.' + _NEXT_ID,
     value_range(4, 6, integer=True)),
    ('palm_arc', '2dof', "Ring/little CMC model: '2dof' (paper) or 'static' (locked at S1)."
     + _NEXT_ID, {}),
    ('cor_order', 'proximal', "Order of the CoR passes after the paper's first: 'proximal' "
     "(better conditioned) or 'distal' (the paper's)." + _NEXT_ID, {}),
    ('bh_fit', 'palm', "{BH} each frame: 'palm' (rigid fit of BH0/BHx/BHy/MCP2/MCP3 to S1) "
     "or 'cluster' (three-marker construction)." + _NEXT_ID, {}),
    ('identification_method', 'motion', 'How ~/stop_recording identifies the subject: '
     "'motion' (bundle adjustment of bone lengths, skin offsets and joint centres over the "
     'S1 frames of the last ~/identify and the recording; takes seconds, up to about 30 s for '
     "2 min of frames, while the marker stream keeps being processed) or 'table' (bones from "
     'the anthropometric table and hand_length, d_k(q_k) polynomials of degree d_degree '
     'fitted to the recording). ~/identify is always table-based.', {}),
    ('d_degree', 2, 'Polynomial degree of the fitted d_k(q_k) (~/stop_recording with '
     "identification_method 'table'), [0, 6].", value_range(0, 6, integer=True)),
    ('refine_steps', 0, 'Most Gauss-Newton steps per frame on the marker residual after the '
     'closed form, [0, 10]; 0 = the closed form, whose marker error X - X-hat is an '
     'independent validation. A frame stops once converged (most after one or two steps); '
     'refinement adds about 2 ms per frame (numpy, development machine), so it is off by '
     'default in the live node until a compiled kernel exists. '
     'With steps > 0 the angles, CoRs and X-hat are fitted and the marker error is a fitted '
     'residual (diagnostics key "marker error"). Applies at once.',
     value_range(0, 10, integer=True)),
    ('qos_depth', 100, 'Depth of the markers subscription queue (messages), [1, 1000]. '
     'Read-only.', dict(value_range(1, 1000, integer=True), read_only=True)),
    ('qos_reliability', 'best_effort', 'Reliability of the markers subscription: '
     "'best_effort' (mocap default) or 'reliable'. Read-only.", {'read_only': True}),
    ('fast_reader', True, 'Read markers with the raw CDR reader (true) or deserialised '
     'messages (false). Read-only.', {'read_only': True}),
    ('publish_markers_estimated', True, 'Publish ~/markers_estimated (measured, X-hat, CoRs).',
     {}),
    ('markers_estimated_rate', 30.0, 'Largest rate of ~/markers_estimated (Hz), [0.1, 1000].',
     value_range(0.1, 1000.0)),
    ('diagnostics_period', 1.0, 'Period of /diagnostics (s), [0.1, 60].',
     value_range(0.1, 60.0)),
    ('max_recording_seconds', 60.0, 'Longest dynamic recording (s), [1, 600]; frames after it '
     'are not recorded.', value_range(1.0, 600.0)),
]
PARAMETERS += [
    (f'offsets.{cor}', 0.0, f'Marker-to-CoR distance ||h|| of {cor} (m), [0.001, 0.04]; 0 = '
     'from offsets_file.' + _NEXT_ID, value_range(0.0, OFFSET_RANGE[1]))
    for cor in CORS
]

_CHOICES = {
    'side': SIDES,
    'label_source': ('ns', 'text'),
    'palm_arc': PALM_ARC_MODELS,
    'cor_order': COR_ORDERS,
    'bh_fit': BH_FITS,
    'qos_reliability': ('best_effort', 'reliable'),
    'identification_method': IDENTIFICATION_METHODS,
}
#: Range of ``refine_steps`` (also in its descriptor).
REFINE_STEPS_RANGE = (0, 10)


def default_calibration_path(side):
    """Return ``$ROS_HOME/hand_kinematics/calibration_<side>.yaml`` (ROS_HOME: ~/.ros)."""
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'hand_kinematics', f'calibration_{side}.yaml')


def validate_parameter(name, value):
    """
    Return None if ``value`` is acceptable for parameter ``name``, else the reason.

    Ranges and types are also enforced by the descriptors; this checks what they cannot.
    """
    reason = choice_reason(name, value, _CHOICES)
    if reason is not None:
        return reason
    if name == 'prefix' and value and not all(c.isalnum() or c in '_/' for c in value):
        return f'prefix {value!r} may hold only letters, digits, "_" and "/"'
    if name == 'refine_steps' and not (
            isinstance(value, int) and not isinstance(value, bool)
            and REFINE_STEPS_RANGE[0] <= value <= REFINE_STEPS_RANGE[1]):
        return (f'refine_steps must be an integer in [{REFINE_STEPS_RANGE[0]}, '
                f'{REFINE_STEPS_RANGE[1]}] (0 = the closed form), got {value!r}')
    if name == 'unit_scale' and not value > 0.0:
        return f'unit_scale must be > 0 (0.001 for millimetres), got {value!r}'
    if name == 'label_map':
        try:
            conversions.parse_label_map([e for e in (value or []) if e])
        except ValueError as exc:
            return str(exc)
    if name == 'offsets_file' and value:
        try:
            load_offsets(os.path.expanduser(value))
        except (OSError, ValueError) as exc:
            return f'offsets_file {value!r} cannot be used: {exc}'
    if name.startswith('offsets.') and value != 0.0 and not (
            OFFSET_RANGE[0] <= value <= OFFSET_RANGE[1]):
        return (f'{name} = {value} m is outside [{OFFSET_RANGE[0]}, {OFFSET_RANGE[1]}] m '
                '(0 = from offsets_file)')
    return None


class _PeriodStats:
    """Counters of one diagnostics period (reset after every /diagnostics message)."""

    def __init__(self):
        self.latency = np.empty(LATENCY_SAMPLES)
        self.reset()

    def reset(self):
        self.start = time.monotonic()
        self.received = 0
        self.processed = 0
        self.rejected = {}
        self.bh_invalid = 0
        self.n_latency = 0
        self.missing = np.zeros(len(LANDMARKS), dtype=np.int64)
        self.digit_valid = np.zeros(len(DIGITS), dtype=np.int64)
        self.err_sum = np.zeros(len(LANDMARKS))
        self.err_n = np.zeros(len(LANDMARKS), dtype=np.int64)
        self.err_max = np.zeros(len(LANDMARKS))
        self.gap_max = np.zeros(len(DIGITS))
        self.cor_gap_frames = np.zeros(len(CORS), dtype=np.int64)
        self.cor_gap_max = np.zeros(len(CORS))
        self.unknown = set()
        self.duplicates = set()
        self.nonfinite = set()
        self.other_frame = set()
        self.frame_changes = []
        self.units_edge = None

    def reject(self, reason):
        self.rejected[reason] = self.rejected.get(reason, 0) + 1


class _Job:
    """An identification from motion in progress: its worker's Future and what it uses."""

    def __init__(self, reference_frames, dynamic_frames, truncated):
        self.reference_frames = reference_frames
        self.dynamic_frames = dynamic_frames
        self.truncated = truncated
        self.started = time.monotonic()
        self.future = None


class HandKinematicsNode(Node):
    """
    Markers (MarkerArray) -> joint angles (JointState), CoRs (TF), diagnostics.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (e.g. ``context``, ``parameter_overrides``).

    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._cfg = {}
        self._ready = False
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self._cfg.update(declare_table(self, PARAMETERS))
        self._resolver = self._make_resolver()

        # State
        self._cal = None
        self._pipeline = None
        self._cal_status = 'none'
        self._save_status = ''
        self._frame_id = None
        self._empty_frame_warned = False
        self._last_time = -math.inf
        self._buf = np.full((BUFFER_FRAMES, len(LANDMARKS), 3), np.nan)
        self._buf_t = np.full(BUFFER_FRAMES, -np.inf)
        self._buf_next = 0
        self._buf_count = 0
        self._total_received = 0
        self._total_rejected = {}
        self._last_log = {}
        self._recording = None
        self._recording_start = None
        self._recording_truncated = False
        # S1 frames of the last successful ~/identify (identification from motion uses them).
        self._reference = None
        # The identification from motion in progress (None when idle).
        self._job = None
        self._last_markers_estimated = -math.inf
        self._stats = _PeriodStats()
        self._set_active_prefix(self._cfg['side'])
        self._rsp_clients = {}

        # Interfaces
        self._pub_joints = self.create_publisher(JointState, 'joint_states', 10)
        self._pub_estimated = self.create_publisher(MarkerArray, '~/markers_estimated', 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._tf = TransformBroadcaster(self)
        # Fast path: TFMessages as serialised bytes (None: only sendTransform).
        self._tf_send_serialized = serialized_sender(self._tf)
        self._tf_static = StaticTransformBroadcaster(self)
        reliability = (ReliabilityPolicy.RELIABLE if self._cfg['qos_reliability'] == 'reliable'
                       else ReliabilityPolicy.BEST_EFFORT)
        qos = QoSProfile(depth=int(self._cfg['qos_depth']), reliability=reliability)
        self._fast = bool(self._cfg['fast_reader'])
        self._reader = MarkerArrayReader()
        self._sub = self.create_subscription(MarkerArray, 'markers', self.on_markers, qos,
                                             raw=self._fast)
        # The services are reentrant: ~/stop_recording awaits its worker thread while the
        # other services (which then answer "busy") and the marker callbacks keep running.
        self._services_group = ReentrantCallbackGroup()
        group = self._services_group
        self._srv_identify = self.create_service(Trigger, '~/identify', self.on_identify,
                                                 callback_group=group)
        self._srv_start = self.create_service(Trigger, '~/start_recording',
                                              self.on_start_recording, callback_group=group)
        self._srv_stop = self.create_service(Trigger, '~/stop_recording',
                                             self.on_stop_recording, callback_group=group)
        self._srv_reset = self.create_service(Trigger, '~/reset', self.on_reset,
                                              callback_group=group)
        # Triggered by the worker thread when an identification ends: wakes the executor so
        # that the awaiting ~/stop_recording callback resumes at once.
        self._wake = self.create_guard_condition(self.on_worker_done, callback_group=group)
        self._diag_timer = self.create_timer(float(self._cfg['diagnostics_period']),
                                             self.on_diagnostics_timer)
        self._ready = True
        self._load_calibration_at_start()
        self.get_logger().info(
            f'listening on {self._sub.topic_name} ({self._cfg["qos_reliability"]}, depth '
            f'{self._cfg["qos_depth"]}, {"raw CDR reader" if self._fast else "messages"}); '
            f'calibration: {self._cal_status}')

    # --------------------------------------------------------------------- parameters

    def on_set_parameters(self, params):
        """Validate parameter changes; apply them if all are acceptable."""
        previous = dict(self._cfg)
        result = validated_update(params, validate_parameter, self._cfg)
        if not result.successful:
            return result
        if self._ready:
            names = {p.name for p in params}
            if 'refine_steps' in names and self._cal is not None:
                try:
                    self._pipeline = self._make_pipeline(self._cal)
                except (ValueError, TypeError) as exc:
                    self._cfg.clear()
                    self._cfg.update(previous)
                    return SetParametersResult(
                        successful=False, reason=f'refine_steps cannot be applied: {exc}')
            if names & {'label_map', 'label_prefix'}:
                self._resolver = self._make_resolver()
            if 'diagnostics_period' in names:
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(float(self._cfg['diagnostics_period']),
                                                     self.on_diagnostics_timer)
        return result

    def _make_resolver(self):
        entries = [e for e in (self._cfg.get('label_map') or []) if e]
        return conversions.LabelResolver(entries, self._cfg.get('label_prefix') or '')

    def _set_active_prefix(self, side):
        prefix = self._cfg['prefix'] or ('rh_' if side == 'right' else 'lh_')
        self._prefix = prefix
        self._joint_names = prefixed_joint_names(prefix)
        self._cor_frames = [f'{prefix}cor_{c}' for c in CORS]
        # Serialised-message templates of this prefix (see _publish_result).
        self._joint_templates = TemplateCache(self._make_joint_template)
        self._tf_templates = TemplateCache(self._make_tf_template)

    def _make_joint_template(self, mask):
        """Return the JointState template of the joints in ``mask`` (bool bytes)."""
        names = self._joint_names
        return JointStateTemplate([names[i] for i in np.flatnonzero(np.frombuffer(mask, bool))])

    def _make_tf_template(self, key):
        """Return the TFMessage template of ``key`` = (marker frame, CoR slots)."""
        frame_id, slots = key
        bh = self._prefix + 'bh'
        return TFMessageTemplate([(frame_id, bh)] + [(bh, self._cor_frames[c]) for c in slots])

    def _offsets(self):
        path = self._cfg['offsets_file']
        offsets = load_offsets(os.path.expanduser(path) if path else None)
        for cor in CORS:
            value = self._cfg[f'offsets.{cor}']
            if value > 0.0:
                offsets[cor] = float(value)
        return offsets

    def calibration_path(self):
        """Return the calibration file path (parameter, or the $ROS_HOME default)."""
        path = self._cfg['calibration_file']
        if path:
            return os.path.abspath(os.path.expanduser(path))
        side = self._cal.side if self._cal is not None else self._cfg['side']
        return default_calibration_path(side)

    # --------------------------------------------------------------------- calibration

    def _load_calibration_at_start(self):
        path = self.calibration_path()
        if not os.path.exists(path):
            self._cal_status = f'none ({path} does not exist): call ~/identify'
            return
        try:
            cal = load_calibration(path)
        except (CalibrationError, OSError, UnicodeDecodeError) as exc:
            self._cal_status = f'INVALID file {path}: {exc} (file left untouched)'
            self.get_logger().error(
                f'calibration file {path} is invalid: {exc}. The file is left untouched; '
                'running uncalibrated: call ~/identify (the next successful identification '
                'replaces the file)')
            return
        self._install(cal)
        self._cal_status = f'loaded from {path}'
        self.get_logger().info(
            f'loaded calibration {path}: {cal.side} hand, hand length '
            f'{cal.hand_length * 1e3:.1f} mm, thumb {cal.thumb_dof} DoF, palm arc '
            f'{cal.palm_arc}, method {cal.method}, created {cal.info.get("created", "?")}, '
            f'{cal.info.get("reference_frames", "?")} reference and '
            f'{cal.info.get("dynamic_frames", 0)} dynamic frames')
        if cal.side != self._cfg['side']:
            self.get_logger().warning(
                f'the calibration is for a {cal.side} hand but side={self._cfg["side"]!r}; '
                'using the calibration')

    def _make_pipeline(self, cal):
        return HandPipeline(cal, refine_steps=int(self._cfg['refine_steps']))

    def _install(self, cal):
        """Hot-swap the pipeline and re-send the static {BH} -> {BT} transform."""
        pipeline = self._make_pipeline(cal)
        self._set_active_prefix(cal.side)
        self._cal = cal
        self._pipeline = pipeline
        stamp = self.get_clock().now().to_msg()
        self._tf_static.sendTransform([conversions.transform_from_matrix(
            cal.bt2bh, stamp, self._prefix + 'bh', self._prefix + 'bt')])

    def _persist(self, cal):
        """Write the calibration, the URDF next to it, and update robot_state_publisher."""
        path = self.calibration_path()
        try:
            save_calibration(cal, path)
        except Exception as exc:  # noqa: BLE001 - any failure: keep running, old file intact
            self._save_status = f'NOT saved to {path}: {exc}'
            self.get_logger().error(
                f'could not write the calibration to {path}: {exc}. Any previous file there '
                'is unchanged; the new calibration is used in this session only')
            return False, (f'the new calibration is in use in this session but was NOT '
                           f'saved: {exc} (any previous {path} is unchanged)')
        self._save_status = f'saved to {path}'
        self.get_logger().info(f'calibration written to {path}')
        urdf_note = self._write_urdf(cal, path)
        return True, f'saved to {path}{urdf_note}'

    def _write_urdf(self, cal, cal_path):
        urdf_path = os.path.splitext(cal_path)[0] + '.urdf'
        try:
            from hand_kinematics.urdf import urdf_from_calibration, write_urdf
        except ImportError as exc:
            self.get_logger().warning(f'no URDF written: hand_kinematics.urdf unavailable '
                                      f'({exc})')
            return '; no URDF (hand_kinematics.urdf unavailable)'
        try:
            text = urdf_from_calibration(cal, self._prefix)
            write_urdf(urdf_path, text)
        except Exception as exc:  # noqa: BLE001 - the URDF is a by-product
            self.get_logger().warning(f'could not write the URDF {urdf_path}: {exc}')
            return f'; URDF NOT written: {exc}'
        self.get_logger().info(f'URDF written to {urdf_path}')
        self._update_robot_state_publisher(text)
        return f'; URDF {urdf_path}'

    def _update_robot_state_publisher(self, urdf):
        targets = [(n, ns) for n, ns in self.get_node_names_and_namespaces()
                   if n == 'robot_state_publisher']
        for name, ns in targets:
            service = f'{ns.rstrip("/")}/{name}/set_parameters'
            client = self._rsp_clients.get(service)
            if client is None:
                client = self.create_client(SetParameters, service)
                self._rsp_clients[service] = client
            if not client.service_is_ready():
                self.get_logger().warning(f'{service} is not ready; robot_description not '
                                          'updated')
                continue
            request = SetParameters.Request(parameters=[ParameterMsg(
                name='robot_description', value=ParameterValue(
                    type=ParameterType.PARAMETER_STRING, string_value=urdf))])
            future = client.call_async(request)
            future.add_done_callback(
                lambda f, s=service: self.on_robot_description_set(f, s))

    def on_robot_description_set(self, future, service):
        """Log the outcome of setting robot_state_publisher's robot_description."""
        try:
            results = future.result().results
        except Exception as exc:  # noqa: BLE001 - log any failure
            self.get_logger().warning(f'{service}: setting robot_description failed: {exc}')
            return
        if results and results[0].successful:
            self.get_logger().info(f'{service}: robot_description updated')
        else:
            reason = results[0].reason if results else 'no result'
            self.get_logger().warning(f'{service}: robot_description refused: {reason}')

    # --------------------------------------------------------------------- hot path

    def _reject(self, reason, log):
        self._stats.reject(reason)
        self._total_rejected[reason] = self._total_rejected.get(reason, 0) + 1
        # Throttled per reason (rclpy's throttle is per call site: one reason would hide
        # the others).
        now = time.monotonic()
        if now - self._last_log.get(reason, -math.inf) >= LOG_THROTTLE:
            self._last_log[reason] = now
            self.get_logger().warning(log)

    def on_markers(self, msg):
        """Process one MarkerArray (raw CDR bytes when ``fast_reader``)."""
        t_start = time.perf_counter()
        stats = self._stats
        stats.received += 1
        self._total_received += 1
        try:
            parsed = self._reader(msg) if self._fast else parsed_from_msg(msg)
        except (ValueError, AttributeError, TypeError) as exc:
            self._reject('malformed message', f'dropped a malformed MarkerArray: {exc}')
            return
        if not parsed.ns:
            self._reject('empty MarkerArray', 'dropped an empty MarkerArray')
            return
        frame_id = parsed.frame_id
        if not frame_id:
            frame_id = 'world'
            if not self._empty_frame_warned:
                self._empty_frame_warned = True
                self.get_logger().warning("markers have no header.frame_id; using 'world'")
        if frame_id != self._frame_id:
            if self._frame_id is not None:
                stats.frame_changes.append(f'{self._frame_id} -> {frame_id}')
                self.get_logger().warning(
                    f'marker frame changed from {self._frame_id!r} to {frame_id!r}: TF parent '
                    'follows it; the frame buffer is emptied', throttle_duration_sec=1.0)
                self._buf_count = 0
            self._frame_id = frame_id
        slot = self._buf_next
        markers = self._buf[slot]
        try:
            markers, report = conversions.markers_from_parsed(
                parsed, self._cfg['label_source'], resolver=self._resolver,
                unit_scale=self._cfg['unit_scale'], out=markers)
        except ValueError as exc:
            self._reject('bad positions', f'dropped a MarkerArray: {exc}')
            return
        if report.label_problems:
            self._note_labels(report)
        # Millimetres given as metres: the BH cluster edge is metres long.
        edge = math.dist(markers[0], markers[1]) if np.isfinite(markers[:2]).all() else 0.0
        if edge > MAX_PLAUSIBLE_CLUSTER_EDGE:
            stats.units_edge = edge
            self._reject('millimetres?', (
                f'dropped markers: BH0-BHx is {edge:.1f} m; the data look like millimetres? '
                'set unit_scale to 0.001'))
            return
        sec, nanosec = parsed.stamp_sec, parsed.stamp_nanosec
        t = sec + nanosec * 1e-9 if (sec or nanosec) else time.monotonic()
        if t < self._last_time - TIME_JUMP:
            self._buf_count = 0
        self._last_time = t
        self._buf_t[slot] = t
        self._buf_next = (slot + 1) % BUFFER_FRAMES
        self._buf_count = min(self._buf_count + 1, BUFFER_FRAMES)
        if self._recording is not None:
            self._record(markers, t)
        stats.missing += ~np.isfinite(markers).all(axis=1)
        stats.processed += 1
        stamp = (sec, nanosec)
        if self._pipeline is None:
            bh2w, ok = bh_from_markers(markers[None])
            if ok[0]:
                self._tf.sendTransform([conversions.bh_transform(
                    bh2w[0], conversions.to_time(stamp), frame_id, self._prefix)])
            else:
                stats.bh_invalid += 1
        else:
            self._publish_result(markers, stamp, frame_id)
        n = stats.n_latency
        if n < LATENCY_SAMPLES:
            stats.latency[n] = time.perf_counter() - t_start
            stats.n_latency = n + 1

    def _publish_result(self, markers, stamp, frame_id):
        stats = self._stats
        try:
            result = self._pipeline.process(markers[None])
        except Exception as exc:  # noqa: BLE001 - a bad frame must never stop the node
            self._reject('kinematics error', f'kinematics failed on a frame: {exc}')
            return
        if not result.bh_valid[0]:
            stats.bh_invalid += 1
            return
        # Both messages go out as serialised bytes patched into cached templates (the same
        # messages as conversions.joint_state_from_result / transforms_from_result build).
        sec, nanosec = stamp
        mask = conversions.valid_joint_mask(result)
        if mask.any():
            template = self._joint_templates(mask.tobytes())
            self._pub_joints.publish(template.fill(sec, nanosec, result.q[0][mask]))
        if self._tf_send_serialized is None:
            self._tf.sendTransform(conversions.transforms_from_result(
                result, stamp, frame_id, self._prefix, cor_frames=self._cor_frames))
        else:
            slots, poses = conversions.transform_poses_from_result(result)
            template = self._tf_templates((frame_id, slots))
            self._tf_send_serialized(template.fill(sec, nanosec, poses))
        stats.digit_valid += result.digit_valid[0]
        err = result.errors[0]
        finite = np.isfinite(err)
        stats.err_sum[finite] += err[finite]
        stats.err_n += finite
        np.fmax(stats.err_max, err, out=stats.err_max)
        np.fmax(stats.gap_max, result.gap[0], out=stats.gap_max)
        cor_gap = result.cor_gap[0]
        np.fmax(stats.cor_gap_max, cor_gap, out=stats.cor_gap_max)
        stats.cor_gap_frames += cor_gap > GAP_TOLERANCE   # NaN (invalid digit): False
        if self._cfg['publish_markers_estimated']:
            now = time.monotonic()
            if now - self._last_markers_estimated >= 1.0 / self._cfg['markers_estimated_rate']:
                self._last_markers_estimated = now
                msg = conversions.marker_array_from_result(result, markers, stamp, frame_id)
                # The X-hat marker says what its distance to the measured markers means.
                msg.markers[1].text = self._marker_error_kind()
                self._pub_estimated.publish(msg)

    def _marker_error_kind(self):
        """Return what the marker error X - X-hat is (diagnostics, ~/markers_estimated)."""
        steps = (self._pipeline.refine_steps if self._pipeline is not None
                 else int(self._cfg['refine_steps']))
        if steps:
            return (f'fitted residual (refine_steps {steps}: q, CoRs and X-hat fitted to the '
                    'markers)')
        return 'independent validation (closed form: X-hat from q and the model only)'

    def _note_labels(self, report):
        stats = self._stats
        for target, values in ((stats.unknown, report.unknown),
                               (stats.duplicates, report.duplicates),
                               (stats.nonfinite, report.nonfinite),
                               (stats.other_frame, report.other_frame)):
            if len(target) < 20:
                target.update(values)
        self.get_logger().warning(
            'marker label problems: '
            + '; '.join(f'{what}: {", ".join(map(str, values[:8]))}' for what, values in (
                ('unknown labels (ignored)', report.unknown),
                ('duplicate labels (treated as missing)', report.duplicates),
                ('NaN/inf positions (treated as missing)', report.nonfinite),
                ('in another frame than the first marker (dropped)', report.other_frame))
                if values), throttle_duration_sec=LOG_THROTTLE)

    def _record(self, markers, t):
        if self._recording_start is None:
            self._recording_start = t
        if t - self._recording_start > self._cfg['max_recording_seconds']:
            if not self._recording_truncated:
                self._recording_truncated = True
                self.get_logger().warning(
                    f'recording reached max_recording_seconds '
                    f'({self._cfg["max_recording_seconds"]} s); later frames are not recorded')
            return
        self._recording.append(markers.copy())

    # --------------------------------------------------------------------- services

    def _window_frames(self, window):
        n = self._buf_count
        if n == 0:
            return np.empty((0, len(LANDMARKS), 3))
        idx = (self._buf_next - 1 - np.arange(n)) % BUFFER_FRAMES
        times = self._buf_t[idx]
        keep = idx[times >= times[0] - window]
        return self._buf[keep[::-1]].copy()

    def _answer(self, service, handler, response):
        """Fill a Trigger response from ``handler()``; log it; never let it raise."""
        try:
            success, message = handler()
        except Exception as exc:  # noqa: BLE001 - a service must never take the node down
            return self._respond(service, response, False, f'internal error: {exc!r}',
                                 error=True)
        return self._respond(service, response, success, message)

    def _respond(self, service, response, success, message, error=False):
        """Fill and log a Trigger response."""
        response.success, response.message = bool(success), message
        if error:
            self.get_logger().error(f'{service}: {message}')
        elif success:
            self.get_logger().info(f'{service}: {message}')
        else:
            self.get_logger().warning(f'{service}: {message}')
        return response

    def _busy_message(self):
        """Return the "busy" answer while an identification from motion runs (else None)."""
        job = self._job
        if job is None:
            return None
        return (f'busy: an identification from motion is running ({job.reference_frames} '
                f'reference + {job.dynamic_frames} recorded frames, started '
                f'{time.monotonic() - job.started:.0f} s ago); call again after '
                '~/stop_recording has answered')

    def on_identify(self, request, response):
        """Identify the subject from the last ``reference_window`` s (hand still, S1)."""
        busy = self._busy_message()
        if busy is not None:
            return self._respond('~/identify', response, False, busy)
        return self._answer('~/identify', self._identify, response)

    def _identify(self):
        window = float(self._cfg['reference_window'])
        if self._total_received == 0:
            return False, (f'no marker data received on {self._sub.topic_name} yet; start the '
                           'mocap stream, hold the hand still and flat (S1), then call again')
        frames = self._window_frames(window)
        if len(frames) < MIN_REFERENCE_FRAMES:
            rejected = ', '.join(f'{k}: {v}' for k, v in self._total_rejected.items())
            return False, (f'only {len(frames)} usable frames in the last {window:g} s (need '
                           f'at least {MIN_REFERENCE_FRAMES})'
                           + (f'; rejected frames: {rejected}' if rejected else ''))
        present = np.isfinite(frames).all(axis=2)
        missing = [LANDMARKS[i] for i in np.flatnonzero(
            present.mean(axis=0) < 1.0 - MAX_MISSING_FRACTION)]
        if missing:
            return False, (f'markers missing in most of the last {len(frames)} frames: '
                           f'{", ".join(missing)}; check labels and occlusions')
        threshold = float(self._cfg['stillness_threshold'])
        still, worst, spread = still_reference(frames, threshold)
        if not still:
            return False, (f'the hand was not still: marker {worst} moved '
                           f'{spread * 1e3:.1f} mm from its mean in the last '
                           f'{window:g} s (stillness_threshold {threshold * 1e3:.1f} mm); hold '
                           'the hand still and flat (S1) and call again')
        try:
            offsets = self._offsets()
            cal = identify_reference(
                frames, float(self._cfg['hand_length']), self._cfg['side'], offsets,
                int(self._cfg['thumb_dof']), self._cfg['palm_arc'], self._cfg['cor_order'],
                self._cfg['bh_fit'])
        except (ValueError, OSError) as exc:
            return False, f'identification failed: {exc}'
        cal.info['source'] = f'{NODE_NAME} ~/identify'
        self._install(cal)
        # Kept for an identification from motion (~/stop_recording).
        self._reference = frames
        self._cal_status = f'identified from {len(frames)} frames'
        saved, note = self._persist(cal)
        return saved, (f'identified a {cal.side} hand from {len(frames)} frames (largest '
                       f'marker spread {spread * 1e3:.2f} mm); {note}')

    def on_start_recording(self, request, response):
        """Start recording a dynamic trial (for ~/stop_recording's identification)."""
        service = '~/start_recording'
        busy = self._busy_message()
        if busy is not None:
            return self._respond(service, response, False, busy)
        motion = self._cfg['identification_method'] == 'motion'
        if self._cal is None:
            return self._respond(service, response, False,
                                 f'{NOT_IDENTIFIED} before recording a dynamic trial')
        if motion and self._reference is None:
            return self._respond(service, response, False,
                                 f'{NO_REFERENCE} (or set identification_method to table)')
        if self._recording is not None:
            return self._respond(service, response, False,
                                 f'already recording ({len(self._recording)} frames); call '
                                 '~/stop_recording')
        self._recording = []
        self._recording_start = None
        self._recording_truncated = False
        what = ('through the calibration protocol (tasks MCP, CURL, SPREAD, THUMB)'
                if motion else 'every finger through its flexion range (grasp and release)')
        return self._respond(service, response, True, (
            f'recording: move {what}, then call ~/stop_recording (at most '
            f'{self._cfg["max_recording_seconds"]:g} s)'))

    async def on_stop_recording(self, request, response):
        """
        Stop recording and identify the subject from it (``identification_method``).

        ``'motion'``: the bundle adjustment runs in a worker thread; this coroutine awaits it
        (the executor keeps processing marker frames meanwhile), then installs and saves the
        result. ``'table'``: the d_k(q_k) fits of degree ``d_degree``.
        """
        service = '~/stop_recording'
        busy = self._busy_message()
        if busy is not None:
            return self._respond(service, response, False, busy)
        if self._cfg['identification_method'] != 'motion':
            return self._answer(service, self._stop_recording, response)
        try:
            job = self._start_motion_identification()
        except Exception as exc:  # noqa: BLE001 - a service must never take the node down
            return self._respond(service, response, False, f'internal error: {exc!r}',
                                 error=True)
        if isinstance(job, str):
            return self._respond(service, response, False, job)
        self._job = job
        try:
            try:
                ident = await job.future
            except (IdentificationError, ValueError) as exc:
                return self._respond(service, response, False, (
                    f'identification from motion failed: {exc}. The calibration in use '
                    f'({self._cal.method}) and {self.calibration_path()} are unchanged'))
            success, message = self._install_motion(ident, job)
        except Exception as exc:  # noqa: BLE001 - a service must never take the node down
            return self._respond(service, response, False, f'internal error: {exc!r}',
                                 error=True)
        finally:
            self._job = None
        return self._respond(service, response, success, message)

    def on_worker_done(self):
        """Wake-up from the identification worker: the awaiting ~/stop_recording resumes."""

    def _take_recording(self):
        """Return the recorded frames and end the recording (None if not recording)."""
        frames, self._recording = self._recording, None
        return frames

    def _start_motion_identification(self):
        """Start the bundle adjustment in a worker thread; return a _Job, or why not (str)."""
        frames = self._take_recording()
        if frames is None:
            return 'not recording; call ~/start_recording first'
        if self._cal is None:
            return f'{NOT_IDENTIFIED}; the recording is discarded'
        if self._reference is None:
            return f'{NO_REFERENCE}; the recording ({len(frames)} frames) is discarded'
        if len(frames) < MIN_DYNAMIC_FRAMES:
            return (f'only {len(frames)} frames recorded (need at least '
                    f'{MIN_DYNAMIC_FRAMES}); the recording is discarded')
        try:
            offsets = self._offsets()
        except (ValueError, OSError) as exc:
            return f'identification from motion failed: {exc}'
        trial = np.stack(frames)
        cfg = self._cfg
        job = _Job(len(self._reference), len(trial), self._recording_truncated)
        job.future = self._run_in_worker(
            identify_subject, self._reference, [trial], float(cfg['hand_length']),
            cfg['side'], offsets, int(cfg['thumb_dof']), cfg['palm_arc'], cfg['cor_order'],
            cfg['bh_fit'], names=['the recording'],
            stillness_threshold=float(cfg['stillness_threshold']))
        self.get_logger().info(
            f'~/stop_recording: identifying from motion ({job.reference_frames} reference + '
            f'{job.dynamic_frames} recorded frames) in a worker thread; the marker stream keeps '
            'being processed with the current calibration meanwhile')
        return job

    def _run_in_worker(self, function, *args, **kwargs):
        """Run ``function`` in a daemon thread; return a Future of its result."""
        future = Future()
        wake = self._wake

        def work():
            try:
                future.set_result(function(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - handed to the awaiting callback
                future.set_exception(exc)
            try:
                wake.trigger()
            except Exception:  # noqa: BLE001 - the node was destroyed meanwhile
                pass
        threading.Thread(target=work, name='hand_kinematics identification',
                         daemon=True).start()
        return future

    def _install_motion(self, ident, job):
        """Install and save the result of an identification from motion; return the answer."""
        cal = ident.calibration
        cal.info['source'] = f'{NODE_NAME} ~/stop_recording (identification from motion)'
        for warning in ident.warnings:
            self.get_logger().warning(f'~/stop_recording: {warning}')
        self._install(cal)
        frames = ident.frames
        self._cal_status = (f'identified from motion ({frames["reference"]} reference + '
                            f'{frames["dynamic"]} recorded frames)')
        saved, note = self._persist(cal)
        missing = ident.coverage.missing_tasks()
        elapsed = cal.info.get('identification_seconds', time.monotonic() - job.started)
        noise = cal.identification.get('marker_noise', math.nan)
        truncated = ' (truncated at max_recording_seconds)' if job.truncated else ''
        coverage = (f'protocol task(s) missing: {", ".join(missing)}' if missing
                    else 'the recording covers the calibration protocol')
        return saved, (
            f'identified from motion in {elapsed:.1f} s (method motion, bundle adjustment of '
            f'{frames["reference"]} reference + {frames["dynamic"]} of '
            f'{frames["dynamic_recorded"]} recorded frames{truncated}): marker noise '
            f'{noise * 1e3:.2f} mm; {len(ident.undetermined)} of {len(ident.estimates)} '
            f'parameters not determined by the motion (they stay near their priors); '
            f'{coverage}; {len(ident.warnings)} warning(s) in the log; {note}')

    def _stop_recording(self):
        frames = self._take_recording()
        if frames is None:
            return False, 'not recording; call ~/start_recording first'
        if self._cal is None:
            return False, f'{NOT_IDENTIFIED}; the recording is discarded'
        if len(frames) < MIN_DYNAMIC_FRAMES:
            return False, (f'only {len(frames)} frames recorded (need at least '
                           f'{MIN_DYNAMIC_FRAMES}); the recording is discarded')
        trial = np.stack(frames)
        degree = int(self._cfg['d_degree'])
        try:
            cal = identify_dynamic(self._cal, [trial], degree)
        except ValueError as exc:
            return False, f'dynamic identification failed: {exc}'
        self._install(cal)
        self._cal_status = f'identified + dynamic trial of {len(frames)} frames'
        saved, note = self._persist(cal)
        truncated = ' (truncated at max_recording_seconds)' if self._recording_truncated else ''
        return saved, (f'fitted d_k(q_k) of degree {degree} from {len(frames)} frames'
                       f'{truncated} (method table); {note}')

    def on_reset(self, request, response):
        """Forget the in-memory calibration and buffers (the file is left untouched)."""
        busy = self._busy_message()
        if busy is not None:
            return self._respond('~/reset', response, False, busy)
        self._cal = None
        self._pipeline = None
        self._recording = None
        self._reference = None
        self._buf_count = 0
        self._set_active_prefix(self._cfg['side'])
        self._cal_status = 'reset (in memory)'
        return self._respond('~/reset', response, True, (
            f'calibration and buffers forgotten in memory; the file {self.calibration_path()} '
            'is left untouched (it is loaded again at the next start: delete it to start '
            'fresh); the static bt transform already sent stays latched until the next '
            'identification'))

    # --------------------------------------------------------------------- diagnostics

    def on_diagnostics_timer(self):
        """Publish /diagnostics: one status for the node and one per digit."""
        stats = self._stats
        now = time.monotonic()
        period = max(now - stats.start, 1e-6)
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self._node_status(stats, period)]
        msg.status += [self._digit_status(stats, j, d) for j, d in enumerate(DIGITS)]
        self._pub_diag.publish(msg)
        stats.reset()

    def _node_status(self, stats, period):
        level = DiagnosticStatus.OK
        problems = []
        lat = stats.latency[:stats.n_latency] * 1e3
        p50, p99 = (np.percentile(lat, [50, 99]) if len(lat) else (math.nan, math.nan))
        n_rejected = sum(stats.rejected.values())
        if stats.received == 0:
            level = DiagnosticStatus.WARN
            problems.append(f'no marker data on {self._sub.topic_name}')
        if 'millimetres?' in stats.rejected:
            level = DiagnosticStatus.ERROR
            problems.append(f'{stats.rejected["millimetres?"]} frames rejected: BH0-BHx is '
                            f'{stats.units_edge:.1f} m, millimetres? set unit_scale to 0.001')
        other = {k: v for k, v in stats.rejected.items() if k != 'millimetres?'}
        if other:
            level = max(level, DiagnosticStatus.WARN)
            problems.append('frames rejected: '
                            + ', '.join(f'{k} ({v})' for k, v in other.items()))
        labels = []
        for what, values in (('unknown labels', stats.unknown),
                             ('duplicate labels', stats.duplicates),
                             ('NaN/inf positions', stats.nonfinite),
                             ('markers in another frame', stats.other_frame)):
            if values:
                labels.append(f'{what}: {", ".join(sorted(map(str, values)))}')
        if labels:
            level = max(level, DiagnosticStatus.WARN)
            problems += labels
        if stats.frame_changes:
            level = max(level, DiagnosticStatus.WARN)
            problems.append('marker frame changed: ' + ', '.join(stats.frame_changes[-3:]))
        if self._cal is None:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(NOT_IDENTIFIED)
        if self._save_status.startswith('NOT'):
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'calibration {self._save_status}')
        status = DiagnosticStatus(level=level, name='hand_kinematics: node',
                                  hardware_id=self.get_fully_qualified_name())
        status.message = '; '.join(problems) if problems else 'ok'
        cal = self._cal
        method = cal.method if cal is not None else '-'
        undetermined = (len(cal.identification.get('undetermined', ()))
                        if method == 'motion' else '-')
        job = self._job
        values = [
            ('input rate (Hz)', f'{stats.received / period:.1f}'),
            ('frames received', stats.received),
            ('frames processed', stats.processed),
            ('frames rejected', n_rejected),
            ('frames with invalid BH cluster', stats.bh_invalid),
            ('latency p50 (ms)', f'{p50:.2f}'),
            ('latency p99 (ms)', f'{p99:.2f}'),
            ('identified', 'yes' if self._cal is not None else 'no'),
            ('calibration', self._cal_status),
            ('calibration method', method),
            ('undetermined parameters', undetermined),
            ('identification from motion', 'idle' if job is None else (
                f'running ({job.reference_frames} reference + {job.dynamic_frames} recorded '
                f'frames, {time.monotonic() - job.started:.0f} s)')),
            ('refine_steps', self._pipeline.refine_steps if self._pipeline is not None
             else self._cfg['refine_steps']),
            ('marker error', self._marker_error_kind()),
            ('calibration file', self.calibration_path()),
            ('calibration save', self._save_status or '-'),
            ('marker frame', self._frame_id or '-'),
            ('label problems', '; '.join(labels) or 'none'),
            ('recording', 'no' if self._recording is None
             else f'yes ({len(self._recording)} frames)'),
        ]
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        return status

    def _digit_status(self, stats, j, digit):
        status = DiagnosticStatus(name=f'hand_kinematics: {digit}',
                                  hardware_id=self.get_fully_qualified_name())
        needed = ['BH0', 'BHx', 'BHy']
        needed += [LANDMARKS[i] for i in DIGIT_INDEX[digit].needed]
        missing = [n for n in needed if stats.missing[LANDMARKS.index(n)] > 0]
        rows = list(DIGIT_INDEX[digit].needed)
        n_err = int(stats.err_n[rows].sum())
        err_mean = stats.err_sum[rows].sum() / n_err if n_err else math.nan
        err_max = float(stats.err_max[rows].max()) if n_err else math.nan
        gap = float(stats.gap_max[j]) if n_err else math.nan
        valid = int(stats.digit_valid[j])
        cors = _DIGIT_CORS[digit]
        level, message = DiagnosticStatus.OK, 'ok'
        if self._cal is None:
            level, message = DiagnosticStatus.WARN, NOT_IDENTIFIED
            if missing:
                message += f'; missing markers: {", ".join(missing)}'
        elif stats.processed == 0:
            level, message = DiagnosticStatus.WARN, 'no usable marker frames in this period'
        elif valid == 0:
            level = DiagnosticStatus.ERROR
            if missing:
                message = f'missing markers: {", ".join(missing)}'
            elif stats.bh_invalid:
                message = 'degenerate BH cluster (BH0, BHx, BHy nearly collinear or too close)'
            else:
                message = 'no valid frame'
        elif valid < stats.processed:
            level = DiagnosticStatus.WARN
            message = (f'valid in {valid} of {stats.processed} frames'
                       + (f'; missing markers: {", ".join(missing)}' if missing else ''))
        if self._cal is not None and valid:
            if gap > GAP_WARN:
                level = max(level, DiagnosticStatus.WARN)
                where = ', '.join(f'{c} in {stats.cor_gap_frames[k]} frames'
                                  for k, c in cors if stats.cor_gap_max[k] > GAP_WARN)
                text = f'circle gap {gap * 1e3:.1f} mm' + (f' ({where})' if where else '')
                message = (f'{text} (offsets or bone lengths wrong)' if message == 'ok'
                           else f'{message}; {text}')
            if err_mean > ERROR_WARN:
                level = max(level, DiagnosticStatus.WARN)
                text = f'marker error mean {err_mean * 1e3:.1f} mm'
                if self._pipeline is not None and self._pipeline.refine_steps:
                    text += ' (fitted residual)'
                message = text if message == 'ok' else f'{message}; {text}'
        status.level = level
        status.message = message
        values = [
            ('frames valid', valid),
            ('frames processed', stats.processed),
            ('missing markers', ', '.join(missing) or 'none'),
            ('marker error mean (mm)', f'{err_mean * 1e3:.3f}'),
            ('marker error max (mm)', f'{err_max * 1e3:.3f}'),
            ('circle gap max (mm)', f'{gap * 1e3:.3f}'),
            ('marker error', self._marker_error_kind()),
        ]
        # Per CoR: frames of the period where its two circles did not meet (gap above
        # subject.GAP_TOLERANCE; the CoR is then their nearest tangency), and the largest gap.
        for k, cor in cors:
            values.append((f'{cor} circles not meeting (frames)', int(stats.cor_gap_frames[k])))
            values.append((f'{cor} circle gap max (mm)',
                           f'{stats.cor_gap_max[k] * 1e3:.3f}' if n_err else 'nan'))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        return status


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = HandKinematicsNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InvalidParameterValueException as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'bad parameter: {exc}')
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
