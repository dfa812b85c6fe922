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
The node's identification services (std_srvs/Trigger), run off the marker path.

``~/identify``, ``~/start_recording``, ``~/stop_recording`` and ``~/reset``.

Threads. The quick checks run in the executor thread (the frames are copied out of the
buffer there); the identification itself, the pipeline made from it and the two fsync'd
writes (calibration and URDF, ``calibration_store.write_calibration``) run in the worker
thread (:class:`~hand_kinematics.ros.worker.BackgroundWorker`), whatever the method: the
table-based ``~/identify`` (0.1 s here, seconds for a real subject), the d_k(q_k) fits and the
bundle adjustment of ``~/stop_recording``. The service callbacks are coroutines that await the
worker, so marker frames keep being processed and published meanwhile; the result is
installed, and robot_description pushed, by the executor thread when the coroutine resumes.

Concurrency. One identification at a time: a call that arrives while one runs answers
``busy: ...`` at once, so every call is answered. The services' queue (:data:`SERVICE_QOS`,
depth :data:`SERVICE_QUEUE`) holds that many waiting requests, and as many answers: rclpy's
default of 10 dropped requests of simultaneous callers, who then waited forever.
"""

from dataclasses import dataclass
import math
import os
from typing import Callable, Dict, Optional, Tuple, Union

from hand_kinematics.calibration import Calibration
from hand_kinematics.identification import identify_dynamic, identify_reference
from hand_kinematics.model.names import CORS, LANDMARKS
from hand_kinematics.model.offsets import load_offsets
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.ros.calibration_store import CalibrationStore, SaveOutcome
from hand_kinematics.ros.calibration_store import write_calibration
from hand_kinematics.ros.diagnostics import HandDiagnostics, NOT_IDENTIFIED
from hand_kinematics.ros.frame_buffer import FrameBuffer, Recording
from hand_kinematics.ros.hand_model import active_prefix, HandModel, PipelineSettings
from hand_kinematics.ros.worker import BackgroundWorker
from hand_kinematics.subject import (
    IdentificationError, identify_subject, still_reference, SubjectIdentification)
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

__all__ = ['CalibrationServices', 'Identified', 'MIN_DYNAMIC_FRAMES', 'MIN_REFERENCE_FRAMES',
           'SERVICE_QOS', 'SERVICE_QUEUE']

#: Fewest buffered frames ~/identify accepts.
MIN_REFERENCE_FRAMES = 10
#: Fewest recorded frames ~/stop_recording accepts.
MIN_DYNAMIC_FRAMES = 30
#: A marker missing in more than this fraction of the window is "missing".
MAX_MISSING_FRACTION = 0.5
#: Requests (and answers) the services' queues hold.
SERVICE_QUEUE = 1000
#: QoS of the four services: reliable, volatile, a deep queue.
SERVICE_QOS = QoSProfile(depth=SERVICE_QUEUE, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

NO_REFERENCE = ('no reference posture S1 in this session (identification from motion needs '
                'the frames of a ~/identify): call ~/identify with the hand still and flat, '
                'then record')

#: install(calibration, pipeline, status, settings, prefix): the node puts a model in use.
Install = Callable[[Calibration, HandPipeline, str, PipelineSettings, str], None]


@dataclass
class Identified:
    """
    What a worker job hands back to the executor thread.

    Attributes
    ----------
    calibration : Calibration
        The new calibration (saved or not: see ``save``).
    pipeline : HandPipeline
        Made from it with ``settings``.
    settings : PipelineSettings
        The pipeline settings at the start of the job.
    prefix : str
        The joint/TF prefix of the URDF written.
    save : SaveOutcome
        The two writes.
    detail : object
        What the method adds (the SubjectIdentification of a motion job).

    """

    calibration: Calibration
    pipeline: HandPipeline
    settings: PipelineSettings
    prefix: str
    save: SaveOutcome
    detail: object = None


def _finish(cal: Calibration, settings: PipelineSettings, path: str, prefix: str,
            detail: object = None) -> Identified:
    """Make the pipeline and write the calibration and URDF (worker thread)."""
    pipeline = settings.make(cal)
    return Identified(cal, pipeline, settings, prefix, write_calibration(cal, path, prefix),
                      detail)


def _identify_table(frames: np.ndarray, spec: Dict[str, object], settings: PipelineSettings,
                    path: str, prefix: str) -> Union[Identified, str]:
    """
    Worker job of ``~/identify``: stillness, table-based identification, pipeline, writes.

    Returns the refusal (str) when the hand was not still.
    """
    threshold = float(spec['stillness_threshold'])
    still, worst, spread = still_reference(frames, threshold)
    if not still:
        return (f'the hand was not still: marker {worst} moved {spread * 1e3:.1f} mm from its '
                f'mean in the last {spec["reference_window"]:g} s (stillness_threshold '
                f'{threshold * 1e3:.1f} mm); hold the hand still and flat (S1) and call again')
    cal = identify_reference(frames, float(spec['hand_length']), spec['side'],
                             _offsets(spec), int(spec['thumb_dof']), spec['palm_arc'],
                             spec['cor_order'], spec['bh_fit'])
    cal.info['source'] = 'hand_kinematics_node ~/identify'
    return _finish(cal, settings, path, prefix, detail=spread)


def _identify_dynamic(cal: Calibration, trial: np.ndarray, degree: int,
                      settings: PipelineSettings, path: str, prefix: str) -> Identified:
    """Worker job of ``~/stop_recording`` (method table): the d_k(q_k) fits."""
    return _finish(identify_dynamic(cal, [trial], degree), settings, path, prefix)


def _identify_motion(reference: np.ndarray, trial: np.ndarray, spec: Dict[str, object],
                     settings: PipelineSettings, path: str, prefix: str) -> Identified:
    """Worker job of ``~/stop_recording`` (method motion): the bundle adjustment."""
    ident = identify_subject(
        reference, [trial], float(spec['hand_length']), spec['side'], _offsets(spec),
        int(spec['thumb_dof']), spec['palm_arc'], spec['cor_order'], spec['bh_fit'],
        names=['the recording'], stillness_threshold=float(spec['stillness_threshold']))
    cal = ident.calibration
    cal.info['source'] = 'hand_kinematics_node ~/stop_recording (identification from motion)'
    return _finish(cal, settings, path, prefix, detail=ident)


def _offsets(spec: Dict[str, object]) -> Dict[str, float]:
    """Return the skin offsets ||h|| (m) of the parameters in ``spec``."""
    path = spec['offsets_file']
    offsets = load_offsets(os.path.expanduser(path) if path else None)
    for cor in CORS:
        value = spec[f'offsets.{cor}']
        if value > 0.0:
            offsets[cor] = float(value)
    return offsets


class CalibrationServices:
    """
    The four identification services of a node (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    cfg : dict
        The node's parameter values (read when a service is called).
    buffer : FrameBuffer
        The recent frames (``~/identify`` uses the last ``reference_window`` s).
    model : HandModel
        The model in use (read here; changed only through ``install``).
    store : CalibrationStore
        Where calibrations are saved.
    diagnostics : HandDiagnostics
        For the totals of received and rejected frames.
    install : callable
        Puts a new model in use (executor thread).
    forget : callable
        Drops the model in use (``~/reset``).

    """

    def __init__(self, node: Node, cfg: Dict[str, object], buffer: FrameBuffer,
                 model: HandModel, store: CalibrationStore, diagnostics: HandDiagnostics,
                 install: Install, forget: Callable[[], None]) -> None:
        self._node = node
        self._cfg = cfg
        self._buffer = buffer
        self._model = model
        self._store = store
        self._diagnostics = diagnostics
        self._install = install
        self._forget = forget
        self._recording: Optional[Recording] = None
        # Reentrant: a service awaiting its worker lets the others (which answer "busy") and
        # the marker callbacks run.
        group = ReentrantCallbackGroup()
        self._worker = BackgroundWorker(node, group)
        self._services = [
            node.create_service(Trigger, f'~/{name}', callback, qos_profile=SERVICE_QOS,
                                callback_group=group)
            for name, callback in (('identify', self.on_identify),
                                   ('start_recording', self.on_start_recording),
                                   ('stop_recording', self.on_stop_recording),
                                   ('reset', self.on_reset))]

    # ------------------------------------------------------------------ state

    @property
    def job(self) -> str:
        """Return the identification running in the worker ('idle' if none)."""
        job = self._worker.job
        return 'idle' if job is None else job.describe()

    @property
    def recording(self) -> str:
        """Return the recording state for the diagnostics."""
        if self._recording is None:
            return 'no'
        return f'yes ({len(self._recording)} frames)'

    def record(self, markers: np.ndarray, t: float) -> None:
        """Add one frame to the recording, if one runs (marker path)."""
        if self._recording is not None and self._recording.append(markers, t):
            self._node.get_logger().warning(
                f'recording reached max_recording_seconds ({self._recording.max_seconds:g} s); '
                'later frames are not recorded')

    # ------------------------------------------------------------------ answers

    def _respond(self, service: str, response: Trigger.Response, success: bool, message: str,
                 error: bool = False) -> Trigger.Response:
        """Fill and log a Trigger response."""
        response.success, response.message = bool(success), message
        log = self._node.get_logger()
        if error:
            log.error(f'{service}: {message}')
        elif success:
            log.info(f'{service}: {message}')
        else:
            log.warning(f'{service}: {message}')
        return response

    def _spec(self) -> Dict[str, object]:
        """Return a copy of the parameters a job uses (they may change while it runs)."""
        return dict(self._cfg)

    async def _run(self, service: str, response: Trigger.Response, what: str,
                   job_function: Callable, *args,
                   answer: Callable[[Identified], Tuple[bool, str]],
                   failed: Callable[[Exception], Optional[str]]) -> Trigger.Response:
        """Run a job in the worker, await it, install its result; answer the call."""
        job = self._worker.start(what, job_function, *args)
        try:
            try:
                outcome = await job.future
            except Exception as exc:  # noqa: BLE001 - answered, never raised
                reason = failed(exc)
                if reason is None:
                    return self._respond(service, response, False,
                                         f'internal error: {exc!r}', error=True)
                return self._respond(service, response, False, reason)
            if isinstance(outcome, str):
                return self._respond(service, response, False, outcome)
            try:
                success, message = answer(outcome)
            except Exception as exc:  # noqa: BLE001 - a service must never take the node down
                return self._respond(service, response, False, f'internal error: {exc!r}',
                                     error=True)
            return self._respond(service, response, success, message)
        finally:
            self._worker.finish(job)

    def _put_in_use(self, outcome: Identified, status: str) -> Tuple[bool, str]:
        """Install a job's model and take its save outcome; return (saved, note)."""
        self._install(outcome.calibration, outcome.pipeline, status, outcome.settings,
                      outcome.prefix)
        return self._store.record(outcome.save)

    # ------------------------------------------------------------------ ~/identify

    async def on_identify(self, request: Trigger.Request,
                          response: Trigger.Response) -> Trigger.Response:
        """Identify the subject from the last ``reference_window`` s (hand still, S1)."""
        service = '~/identify'
        busy = self._worker.busy
        if busy is not None:
            return self._respond(service, response, False, busy)
        spec = self._spec()
        window = float(spec['reference_window'])
        diagnostics = self._diagnostics
        if diagnostics.total_received == 0:
            return self._respond(service, response, False, (
                'no marker data received yet; start the mocap stream, hold the hand still and '
                'flat (S1), then call again'))
        frames = self._buffer.window(window)
        if len(frames) < MIN_REFERENCE_FRAMES:
            rejected = ', '.join(f'{k}: {v}' for k, v in diagnostics.total_rejected.items())
            rejected = f'; rejected frames: {rejected}' if rejected else ''
            return self._respond(service, response, False, (
                f'only {len(frames)} usable frames in the last {window:g} s (need at least '
                f'{MIN_REFERENCE_FRAMES}){rejected}'))
        present = np.isfinite(frames).all(axis=2)
        missing = [LANDMARKS[i] for i in np.flatnonzero(
            present.mean(axis=0) < 1.0 - MAX_MISSING_FRACTION)]
        if missing:
            return self._respond(service, response, False, (
                f'markers missing in most of the last {len(frames)} frames: '
                f'{", ".join(missing)}; check labels and occlusions'))
        settings = PipelineSettings.from_parameters(spec)
        prefix = active_prefix(spec['prefix'], spec['side'])
        path = self._store.path(spec['side'])

        def answer(outcome: Identified) -> Tuple[bool, str]:
            self._model.reference = frames  # kept for an identification from motion
            saved, note = self._put_in_use(outcome, f'identified from {len(frames)} frames')
            return saved, (f'identified a {outcome.calibration.side} hand from {len(frames)} '
                           f'frames (largest marker spread {outcome.detail * 1e3:.2f} mm); '
                           f'{note}')

        def failed(exc: Exception) -> Optional[str]:
            if isinstance(exc, (ValueError, OSError)):
                return f'identification failed: {exc}'
            return None

        return await self._run(service, response,
                               f'~/identify is running (table-based, {len(frames)} frames)',
                               _identify_table, frames, spec, settings, path, prefix,
                               answer=answer, failed=failed)

    # ------------------------------------------------------------------ recording

    def on_start_recording(self, request: Trigger.Request,
                           response: Trigger.Response) -> Trigger.Response:
        """Start recording a dynamic trial (for ~/stop_recording's identification)."""
        service = '~/start_recording'
        busy = self._worker.busy
        if busy is not None:
            return self._respond(service, response, False, busy)
        motion = self._cfg['identification_method'] == 'motion'
        if not self._model.identified:
            return self._respond(service, response, False,
                                 f'{NOT_IDENTIFIED} before recording a dynamic trial')
        if motion and self._model.reference is None:
            return self._respond(service, response, False,
                                 f'{NO_REFERENCE} (or set identification_method to table)')
        if self._recording is not None:
            return self._respond(service, response, False, (
                f'already recording ({len(self._recording)} frames); call ~/stop_recording'))
        self._recording = Recording(float(self._cfg['max_recording_seconds']))
        what = ('through the calibration protocol (tasks MCP, CURL, SPREAD, THUMB)'
                if motion else 'every finger through its flexion range (grasp and release)')
        return self._respond(service, response, True, (
            f'recording: move {what}, then call ~/stop_recording (at most '
            f'{self._recording.max_seconds:g} s)'))

    async def on_stop_recording(self, request: Trigger.Request,
                                response: Trigger.Response) -> Trigger.Response:
        """
        Stop recording and identify the subject from it (``identification_method``).

        ``'motion'``: the bundle adjustment; ``'table'``: the d_k(q_k) fits of degree
        ``d_degree``. Either runs in the worker thread while this coroutine awaits it.
        """
        service = '~/stop_recording'
        busy = self._worker.busy
        if busy is not None:
            return self._respond(service, response, False, busy)
        recording, self._recording = self._recording, None
        if recording is None:
            return self._respond(service, response, False,
                                 'not recording; call ~/start_recording first')
        model = self._model
        if not model.identified:
            return self._respond(service, response, False,
                                 f'{NOT_IDENTIFIED}; the recording is discarded')
        spec = self._spec()
        motion = spec['identification_method'] == 'motion'
        if motion and model.reference is None:
            return self._respond(service, response, False, (
                f'{NO_REFERENCE}; the recording ({len(recording)} frames) is discarded'))
        if len(recording) < MIN_DYNAMIC_FRAMES:
            return self._respond(service, response, False, (
                f'only {len(recording)} frames recorded (need at least {MIN_DYNAMIC_FRAMES}); '
                'the recording is discarded'))
        trial = recording.take()
        truncated = ' (truncated at max_recording_seconds)' if recording.truncated else ''
        settings = PipelineSettings.from_parameters(spec)
        if motion:
            return await self._stop_motion(service, response, model.reference, trial, spec,
                                           settings, truncated)
        cal = model.calibration
        degree = int(spec['d_degree'])
        prefix = active_prefix(spec['prefix'], cal.side)
        path = self._store.path(cal.side)

        def answer(outcome: Identified) -> Tuple[bool, str]:
            saved, note = self._put_in_use(
                outcome, f'identified + dynamic trial of {len(trial)} frames')
            return saved, (f'fitted d_k(q_k) of degree {degree} from {len(trial)} frames'
                           f'{truncated} (method table); {note}')

        def failed(exc: Exception) -> Optional[str]:
            if isinstance(exc, ValueError):
                return f'dynamic identification failed: {exc}'
            return None

        return await self._run(service, response,
                               f'~/stop_recording is fitting d_k(q_k) ({len(trial)} frames)',
                               _identify_dynamic, cal, trial, degree, settings, path, prefix,
                               answer=answer, failed=failed)

    async def _stop_motion(self, service: str, response: Trigger.Response,
                           reference: np.ndarray, trial: np.ndarray, spec: Dict[str, object],
                           settings: PipelineSettings, truncated: str) -> Trigger.Response:
        """Identify from motion in the worker; install and answer."""
        prefix = active_prefix(spec['prefix'], spec['side'])
        path = self._store.path(spec['side'])
        model = self._model
        what = (f'an identification from motion is running ({len(reference)} reference + '
                f'{len(trial)} recorded frames)')
        self._node.get_logger().info(
            f'~/stop_recording: identifying from motion ({len(reference)} reference + '
            f'{len(trial)} recorded frames) in a worker thread; the marker stream keeps being '
            'processed with the current calibration meanwhile')

        def answer(outcome: Identified) -> Tuple[bool, str]:
            ident: SubjectIdentification = outcome.detail
            for warning in ident.warnings:
                self._node.get_logger().warning(f'~/stop_recording: {warning}')
            frames = ident.frames
            saved, note = self._put_in_use(outcome, (
                f'identified from motion ({frames["reference"]} reference + '
                f'{frames["dynamic"]} recorded frames)'))
            cal = outcome.calibration
            missing = ident.coverage.missing_tasks()
            elapsed = cal.info.get('identification_seconds', math.nan)
            noise = cal.identification.get('marker_noise', math.nan)
            coverage = (f'protocol task(s) missing: {", ".join(missing)}' if missing
                        else 'the recording covers the calibration protocol')
            return saved, (
                f'identified from motion in {elapsed:.1f} s (method motion, bundle adjustment '
                f'of {frames["reference"]} reference + {frames["dynamic"]} of '
                f'{frames["dynamic_recorded"]} recorded frames{truncated}): marker noise '
                f'{noise * 1e3:.2f} mm; {len(ident.undetermined)} of {len(ident.estimates)} '
                f'parameters not determined by the motion (they stay near their priors); '
                f'{coverage}; {len(ident.warnings)} warning(s) in the log; {note}')

        def failed(exc: Exception) -> Optional[str]:
            if isinstance(exc, (IdentificationError, ValueError, OSError)):
                method = model.calibration.method if model.calibration is not None else '-'
                return (f'identification from motion failed: {exc}. The calibration in use '
                        f'({method}) and {self._store.path(spec["side"])} are unchanged')
            return None

        return await self._run(service, response, what, _identify_motion, reference, trial,
                               spec, settings, path, prefix, answer=answer, failed=failed)

    # ------------------------------------------------------------------ ~/reset

    def on_reset(self, request: Trigger.Request,
                 response: Trigger.Response) -> Trigger.Response:
        """Forget the in-memory calibration and buffers (the file is left untouched)."""
        service = '~/reset'
        busy = self._worker.busy
        if busy is not None:
            return self._respond(service, response, False, busy)
        self._recording = None
        self._buffer.clear()
        self._forget()
        return self._respond(service, response, True, (
            f'calibration and buffers forgotten in memory; the file '
            f'{self._store.path(self._cfg["side"])} is left untouched (it is loaded again at the '
            'next start: delete it to start fresh); the static bt transform already sent stays '
            'latched until the next identification'))
