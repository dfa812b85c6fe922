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
The node's ``/diagnostics``: counters of one period and the statuses built from them.

:class:`PeriodStats` is filled on the marker path (:meth:`HandDiagnostics.reject`,
:meth:`HandDiagnostics.add_result`, ...); every ``diagnostics_period`` s
:class:`HandDiagnostics` publishes one status for the node and one per digit, asking the node
for what is not a counter (:class:`NodeState`), and starts a new period. Rejections are also
counted since the start (``~/identify`` names them) and logged, throttled per reason.
Everything kept is bounded: sets of labels hold at most :data:`MAX_NAMES` entries of at most
:data:`MAX_NAME_CHARS` characters.
"""

from dataclasses import dataclass
import math
import time
from typing import Callable, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hand_kinematics.model.names import CORS, DIGITS, LANDMARKS
from hand_kinematics.pipeline import DIGIT_INDEX, HandResult
from hand_kinematics.ros.conversions import MarkerReport
from hand_kinematics.subject import GAP_TOLERANCE
import numpy as np
from rclpy.node import Node

__all__ = ['ERROR_WARN', 'GAP_WARN', 'HandDiagnostics', 'NodeState', 'NOT_IDENTIFIED',
           'PeriodStats', 'IMPLAUSIBLE']

#: Per-digit WARN thresholds (m): circle-intersection gap, mean marker error X - X-hat.
GAP_WARN = 0.002
ERROR_WARN = 0.003
#: Latency samples kept per period.
LATENCY_SAMPLES = 8192
#: How often (s) the same bad-input warning may be logged.
LOG_THROTTLE = 5.0
#: Most labels kept per kind and period, and their longest length (characters).
MAX_NAMES = 20
MAX_NAME_CHARS = 40
#: Marker-frame changes kept per period.
MAX_FRAME_CHANGES = 10

NOT_IDENTIFIED = 'not identified: call ~/identify with the hand still and flat (S1)'
#: What an implausible digit means (per-digit WARN and the node status).
IMPLAUSIBLE = 'markers do not fit this hand: check the label map'
#: The CoRs of each digit, as (index in CORS, name).
_DIGIT_CORS = {d: [(k, c) for k, c in enumerate(CORS) if c.startswith(d + '_')]
               for d in DIGITS}
_OK, _WARN, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _short(name: object) -> str:
    """Return ``name`` as text of at most MAX_NAME_CHARS characters."""
    text = str(name)
    return text if len(text) <= MAX_NAME_CHARS else text[:MAX_NAME_CHARS - 1] + '…'


@dataclass
class NodeState:
    """
    What the diagnostics report besides the counters (asked for once per period).

    Attributes
    ----------
    identified : bool
        A calibration is in use.
    calibration : str
        Where it comes from (loaded / identified / INVALID file ...).
    method : str
        ``table``, ``motion`` or ``-``.
    undetermined : str
        Parameters the motion did not determine (``-`` unless method motion).
    job : str
        The identification running in the worker, or ``idle``.
    refine_steps : int
        Gauss-Newton steps per frame in use.
    plausibility_limit : float
        The gate in use (m; 0 = off).
    marker_error : str
        What the marker error is (independent validation or fitted residual).
    calibration_file : str
        The file.
    calibration_save : str
        Outcome of the last save ('' if none).
    marker_frame : str
        The TF parent (marker frame) or ''.
    recording : str
        ``no`` or ``yes (N frames)``.
    input_topic : str
        The markers topic.

    """

    identified: bool
    calibration: str
    method: str
    undetermined: str
    job: str
    refine_steps: int
    plausibility_limit: float
    marker_error: str
    calibration_file: str
    calibration_save: str
    marker_frame: str
    recording: str
    input_topic: str


class PeriodStats:
    """Counters of one diagnostics period (reset after every /diagnostics message)."""

    def __init__(self) -> None:
        self.latency = np.empty(LATENCY_SAMPLES)
        self.reset()

    def reset(self) -> None:
        """Start a new period."""
        self.start = time.monotonic()
        self.received = 0
        self.processed = 0
        self.rejected: Dict[str, int] = {}
        self.bh_invalid = 0
        self.n_latency = 0
        self.missing = np.zeros(len(LANDMARKS), dtype=np.int64)
        self.digit_valid = np.zeros(len(DIGITS), dtype=np.int64)
        self.implausible = np.zeros(len(DIGITS), dtype=np.int64)
        self.implausible_error = np.zeros(len(DIGITS))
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
        self.bad_action = set()
        self.deleted = 0
        self.frame_changes: List[str] = []
        self.units_edge: Optional[float] = None
        self.largest_refused: Optional[int] = None

    def add_latency(self, seconds: float) -> None:
        """Record the processing time of one frame (s)."""
        n = self.n_latency
        if n < LATENCY_SAMPLES:
            self.latency[n] = seconds
            self.n_latency = n + 1


class HandDiagnostics:
    """
    Publish ``/diagnostics`` every ``period`` s: the node's status and one per digit.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (publisher, timer, logger, clock).
    period : float
        Seconds between messages.
    describe : callable
        Returns the :class:`NodeState` of the moment.

    """

    def __init__(self, node: Node, period: float, describe: Callable[[], NodeState]) -> None:
        self._node = node
        self._describe = describe
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timer = node.create_timer(float(period), self.on_timer)
        self._last_log: Dict[str, float] = {}
        #: The counters of the current period.
        self.stats = PeriodStats()
        #: Frames received and rejections by reason since the start.
        self.total_received = 0
        self.total_rejected: Dict[str, int] = {}

    def set_period(self, period: float) -> None:
        """Publish every ``period`` s from now on."""
        self._timer.cancel()
        self._node.destroy_timer(self._timer)
        self._timer = self._node.create_timer(float(period), self.on_timer)

    # ------------------------------------------------------------------ marker path

    def received(self) -> None:
        """Count one incoming message."""
        self.stats.received += 1
        self.total_received += 1

    def reject(self, reason: str, log: str) -> None:
        """Count a dropped message under ``reason``; log ``log`` (throttled per reason)."""
        self.stats.rejected[reason] = self.stats.rejected.get(reason, 0) + 1
        self.total_rejected[reason] = self.total_rejected.get(reason, 0) + 1
        now = time.monotonic()
        # Throttled per reason (rclpy's throttle is per call site: one reason would hide
        # the others).
        if now - self._last_log.get(reason, -math.inf) >= LOG_THROTTLE:
            self._last_log[reason] = now
            self._node.get_logger().warning(log)

    def note_labels(self, report: MarkerReport) -> None:
        """Keep the label problems of one frame (a ``conversions.MarkerReport``); log them."""
        stats = self.stats
        for target, values in ((stats.unknown, report.unknown),
                               (stats.duplicates, report.duplicates),
                               (stats.nonfinite, report.nonfinite),
                               (stats.other_frame, report.other_frame),
                               (stats.bad_action, report.bad_action)):
            for value in values:
                if len(target) >= MAX_NAMES:
                    break
                target.add(_short(value))
        self._node.get_logger().warning(
            'marker label problems: '
            + '; '.join(f'{what}: {", ".join(_short(v) for v in values[:8])}'
                        for what, values in (
                            ('unknown labels (ignored)', report.unknown),
                            ('duplicate labels (treated as missing)', report.duplicates),
                            ('NaN/inf positions (treated as missing)', report.nonfinite),
                            ('in another frame than the first marker (dropped)',
                             report.other_frame),
                            ('unknown marker action (ignored)', report.bad_action))
                        if values), throttle_duration_sec=LOG_THROTTLE)

    def frame_changed(self, old: str, new: str) -> None:
        """Note a change of the marker frame."""
        changes = self.stats.frame_changes
        if len(changes) < MAX_FRAME_CHANGES:
            changes.append(f'{_short(old)} -> {_short(new)}')

    def add_result(self, result: HandResult) -> None:
        """Add the errors, gaps and validity of one processed frame (index 0 of ``result``)."""
        stats = self.stats
        stats.digit_valid += result.digit_valid[0]
        err = result.errors[0]
        finite = np.isfinite(err)
        implausible = result.implausible
        if implausible is not None and implausible[0].any():
            stats.implausible += implausible[0]
            for j, digit in enumerate(DIGITS):
                if implausible[0, j]:
                    rows = list(DIGIT_INDEX[digit].needed)
                    worst = np.nanmax(np.nan_to_num(err[rows]))
                    worst = max(worst, float(np.nan_to_num(result.gap[0, j])))
                    stats.implausible_error[j] = max(stats.implausible_error[j], worst)
                    finite[rows] = False  # the evidence is not this digit's marker error
        counted = np.where(finite, err, 0.0)
        stats.err_sum += counted
        stats.err_n += finite
        np.fmax(stats.err_max, counted, out=stats.err_max)
        np.fmax(stats.gap_max, np.where(result.digit_valid[0], result.gap[0], 0.0),
                out=stats.gap_max)
        cor_gap = result.cor_gap[0]
        np.fmax(stats.cor_gap_max, cor_gap, out=stats.cor_gap_max)
        stats.cor_gap_frames += cor_gap > GAP_TOLERANCE   # NaN (invalid digit): False

    # ------------------------------------------------------------------ publishing

    def on_timer(self) -> None:
        """Publish /diagnostics: one status for the node and one per digit."""
        stats = self.stats
        period = max(time.monotonic() - stats.start, 1e-6)
        state = self._describe()
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self._node_status(stats, period, state)]
        msg.status += [self._digit_status(stats, j, d, state) for j, d in enumerate(DIGITS)]
        self._pub.publish(msg)
        stats.reset()

    def _labels(self, stats: PeriodStats) -> List[str]:
        labels = []
        for what, values in (('unknown labels', stats.unknown),
                             ('duplicate labels', stats.duplicates),
                             ('NaN/inf positions', stats.nonfinite),
                             ('markers in another frame', stats.other_frame),
                             ('unknown marker actions', stats.bad_action)):
            if values:
                labels.append(f'{what}: {", ".join(sorted(values))}')
        return labels

    def _node_status(self, stats: PeriodStats, period: float,
                     state: NodeState) -> DiagnosticStatus:
        level = _OK
        problems = []
        lat = stats.latency[:stats.n_latency] * 1e3
        p50, p99 = (np.percentile(lat, [50, 99]) if len(lat) else (math.nan, math.nan))
        n_rejected = sum(stats.rejected.values())
        if stats.received == 0:
            level = _WARN
            problems.append(f'no marker data on {state.input_topic}')
        if 'millimetres?' in stats.rejected:
            level = _ERROR
            problems.append(f'{stats.rejected["millimetres?"]} frames rejected: BH0-BHx is '
                            f'{stats.units_edge:.1f} m, millimetres? set unit_scale to 0.001')
        other = {k: v for k, v in stats.rejected.items() if k != 'millimetres?'}
        if other:
            level = max(level, _WARN)
            problems.append('frames rejected: '
                            + ', '.join(f'{k} ({v})' for k, v in other.items()))
        labels = self._labels(stats)
        if labels:
            level = max(level, _WARN)
            problems += labels
        if stats.frame_changes:
            level = max(level, _WARN)
            problems.append('marker frame changed: ' + ', '.join(stats.frame_changes[-3:]))
        implausible = [d for j, d in enumerate(DIGITS) if stats.implausible[j]]
        if implausible:
            level = max(level, _WARN)
            problems.append(f'{IMPLAUSIBLE} ({", ".join(implausible)})')
        if not state.identified:
            level = max(level, _WARN)
            problems.append(NOT_IDENTIFIED)
        if state.calibration_save.startswith('NOT'):
            level = max(level, _WARN)
            problems.append(f'calibration {state.calibration_save}')
        status = DiagnosticStatus(level=level, name='hand_kinematics: node',
                                  hardware_id=self._node.get_fully_qualified_name())
        status.message = '; '.join(problems) if problems else 'ok'
        values = [
            ('input rate (Hz)', f'{stats.received / period:.1f}'),
            ('frames received', stats.received),
            ('frames processed', stats.processed),
            ('frames rejected', n_rejected),
            ('frames with invalid BH cluster', stats.bh_invalid),
            ('markers deleted (DELETE/DELETEALL)', stats.deleted),
            ('largest message refused (bytes)', stats.largest_refused
             if stats.largest_refused is not None else '-'),
            ('latency p50 (ms)', f'{p50:.2f}'),
            ('latency p99 (ms)', f'{p99:.2f}'),
            ('identified', 'yes' if state.identified else 'no'),
            ('calibration', state.calibration),
            ('calibration method', state.method),
            ('undetermined parameters', state.undetermined),
            ('identification', state.job),
            ('identification from motion', state.job if 'motion' in state.job
             else 'idle'),
            ('refine_steps', state.refine_steps),
            ('plausibility_limit (m)', f'{state.plausibility_limit:g}'),
            ('marker error', state.marker_error),
            ('calibration file', state.calibration_file),
            ('calibration save', state.calibration_save or '-'),
            ('marker frame', state.marker_frame or '-'),
            ('label problems', '; '.join(labels) or 'none'),
            ('recording', state.recording),
        ]
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        return status

    def _digit_status(self, stats: PeriodStats, j: int, digit: str,
                      state: NodeState) -> DiagnosticStatus:
        status = DiagnosticStatus(name=f'hand_kinematics: {digit}',
                                  hardware_id=self._node.get_fully_qualified_name())
        needed = ['BH0', 'BHx', 'BHy'] + [LANDMARKS[i] for i in DIGIT_INDEX[digit].needed]
        missing = [n for n in needed if stats.missing[LANDMARKS.index(n)] > 0]
        rows = list(DIGIT_INDEX[digit].needed)
        n_err = int(stats.err_n[rows].sum())
        err_mean = stats.err_sum[rows].sum() / n_err if n_err else math.nan
        err_max = float(stats.err_max[rows].max()) if n_err else math.nan
        gap = float(stats.gap_max[j]) if n_err else math.nan
        valid = int(stats.digit_valid[j])
        implausible = int(stats.implausible[j])
        level, message = _OK, 'ok'
        if not state.identified:
            level, message = _WARN, NOT_IDENTIFIED
            if missing:
                message += f'; missing markers: {", ".join(missing)}'
        elif stats.processed == 0:
            level, message = _WARN, 'no usable marker frames in this period'
        elif valid == 0 and not implausible:
            level = _ERROR
            if missing:
                message = f'missing markers: {", ".join(missing)}'
            elif stats.bh_invalid:
                message = 'degenerate BH cluster (BH0, BHx, BHy nearly collinear or too close)'
            else:
                message = 'no valid frame'
        elif valid < stats.processed and not implausible:
            level = _WARN
            message = (f'valid in {valid} of {stats.processed} frames'
                       + (f'; missing markers: {", ".join(missing)}' if missing else ''))
        if state.identified and implausible:
            level = max(level, _WARN)
            message = (f'{digit}: {IMPLAUSIBLE} (left out of joint_states in {implausible} '
                       f'of {stats.processed} frames: marker error up to '
                       f'{stats.implausible_error[j] * 1e3:.0f} mm, plausibility_limit '
                       f'{state.plausibility_limit * 1e3:g} mm)')
        if state.identified and valid:
            if gap > GAP_WARN:
                level = max(level, _WARN)
                where = ', '.join(f'{c} in {stats.cor_gap_frames[k]} frames'
                                  for k, c in _DIGIT_CORS[digit]
                                  if stats.cor_gap_max[k] > GAP_WARN)
                text = f'circle gap {gap * 1e3:.1f} mm' + (f' ({where})' if where else '')
                message = (f'{text} (offsets or bone lengths wrong)' if message == 'ok'
                           else f'{message}; {text}')
            if err_mean > ERROR_WARN:
                level = max(level, _WARN)
                text = f'marker error mean {err_mean * 1e3:.1f} mm'
                if state.refine_steps:
                    text += ' (fitted residual)'
                message = text if message == 'ok' else f'{message}; {text}'
        status.level = level
        status.message = message
        values = [
            ('frames valid', valid),
            ('frames processed', stats.processed),
            ('frames implausible', implausible),
            ('missing markers', ', '.join(missing) or 'none'),
            ('marker error mean (mm)', f'{err_mean * 1e3:.3f}'),
            ('marker error max (mm)', f'{err_max * 1e3:.3f}'),
            ('circle gap max (mm)', f'{gap * 1e3:.3f}'),
            ('marker error', state.marker_error),
        ]
        # Per CoR: frames of the period where its two circles did not meet (gap above
        # subject.GAP_TOLERANCE; the CoR is then their nearest tangency), and the largest gap.
        for k, cor in _DIGIT_CORS[digit]:
            values.append((f'{cor} circles not meeting (frames)', int(stats.cor_gap_frames[k])))
            values.append((f'{cor} circle gap max (mm)',
                           f'{stats.cor_gap_max[k] * 1e3:.3f}' if n_err else 'nan'))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        return status
