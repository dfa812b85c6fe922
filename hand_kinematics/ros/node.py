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

Subscribes ``markers`` (visualization_msgs/MarkerArray, or mocap4r2_msgs/Markers with
``input_type``), publishes ``joint_states``
(sensor_msgs/JointState), TF (``{marker frame} -> {prefix}bh -> {prefix}cor_<cor>``, static
``{prefix}bh -> {prefix}bt``), ``~/markers_estimated`` and ``/diagnostics``; offers the
``~/identify``, ``~/start_recording``, ``~/stop_recording`` and ``~/reset`` services
(std_srvs/Trigger). See ``docs/node.md``.

The node wires small parts together, each taking the node the way tf2_ros's
``TransformListener`` does:

* :class:`~hand_kinematics.ros.marker_input.MarkerInput`: the subscription, messages to
  canonical frames in the :class:`~hand_kinematics.ros.frame_buffer.FrameBuffer`;
* :class:`~hand_kinematics.ros.hand_model.HandModel`: the calibration and pipeline in use;
* :class:`~hand_kinematics.ros.result_publisher.ResultPublisher`: JointState, TF, static TF,
  ``~/markers_estimated``;
* :class:`~hand_kinematics.ros.calibration_services.CalibrationServices`: the services, the
  identification in a worker thread;
* :class:`~hand_kinematics.ros.calibration_store.CalibrationStore`: the file, the URDF,
  robot_description;
* :class:`~hand_kinematics.ros.diagnostics.HandDiagnostics`: ``/diagnostics``.

Executor: ``rclpy.experimental.EventsExecutor`` (``main.events_executor``; measured against
the others in docs/node.md). Threads: every callback runs in the executor's one thread;
identifications run in a worker thread awaited by the service coroutines
(``calibration_services``).
"""

from typing import Any, List, Optional, Tuple

from hand_kinematics.calibration import Calibration
from hand_kinematics.kinematics.frames import bh_from_markers
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.published import NODE_NAME
from hand_kinematics.ros.calibration_services import CalibrationServices
from hand_kinematics.ros.calibration_store import CalibrationStore
from hand_kinematics.ros.diagnostics import HandDiagnostics, NodeState
from hand_kinematics.ros.frame_buffer import FrameBuffer
from hand_kinematics.ros.hand_model import active_prefix, HandModel, PipelineSettings
from hand_kinematics.ros.main import events_executor, run_node
from hand_kinematics.ros.marker_input import MarkerInput
from hand_kinematics.ros.node_parameters import (  # noqa: F401 - PARAMETERS is re-exported
    default_calibration_path, PARAMETERS, validate_parameter)
from hand_kinematics.ros.parameters import declare_table, validated_update
from hand_kinematics.ros.result_publisher import ResultPublisher
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ['HandKinematicsNode', 'main', 'NODE_NAME', 'PARAMETERS']


class HandKinematicsNode(Node):
    """
    Markers (MarkerArray) -> joint angles (JointState), CoRs (TF), diagnostics.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (e.g. ``context``, ``parameter_overrides``).

    Raises
    ------
    rclpy.exceptions.InvalidParameterValueException
        If a parameter given at start is refused (the reason says why).

    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._cfg = {}
        self._ready = False
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self._cfg.update(declare_table(self, PARAMETERS))
        cfg = self._cfg
        self._model = HandModel(PipelineSettings.from_parameters(cfg))
        self._buffer = FrameBuffer()
        self._store = CalibrationStore(self, cfg)
        self._diagnostics = HandDiagnostics(self, cfg['diagnostics_period'], self.describe)
        self._publisher = ResultPublisher(self, active_prefix(cfg['prefix'], cfg['side']))
        self._input = MarkerInput(self, cfg, self._buffer, self._diagnostics, self.on_frame)
        self._identification = CalibrationServices(
            self, cfg, self._buffer, self._model, self._store, self._diagnostics, self.install,
            self.forget)
        self._ready = True
        cal, status = self._store.load(cfg['side'])
        if cal is None:
            self._model.status = status
        else:
            self.install(cal, self._model.settings.make(cal), status, self._model.settings,
                         active_prefix(cfg['prefix'], cal.side))
        self.get_logger().info(f'listening on {self._input.describe()}; calibration: '
                               f'{self._model.status}')

    # ------------------------------------------------------------------ parameters

    def on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Validate parameter changes; apply them if all are acceptable."""
        previous = dict(self._cfg)
        result = validated_update(params, validate_parameter, self._cfg)
        if not result.successful or not self._ready:
            return result
        names = {p.name for p in params}
        if names & {'refine_steps', 'plausibility_limit'}:
            try:
                self._model.apply(PipelineSettings.from_parameters(self._cfg))
            except (ValueError, TypeError) as exc:
                self._cfg.clear()
                self._cfg.update(previous)
                return SetParametersResult(successful=False,
                                           reason=f'cannot be applied: {exc}')
        if names & {'label_map', 'label_prefix', 'marker_index_map'}:
            self._input.update_labels()
        if 'diagnostics_period' in names:
            self._diagnostics.set_period(self._cfg['diagnostics_period'])
        if 'robot_state_publisher_node' in names:
            self._store.target_changed()
        return result

    # ------------------------------------------------------------------ the model

    def install(self, cal: Calibration, pipeline: HandPipeline, status: str,
                settings: PipelineSettings, prefix: str) -> None:
        """Put ``cal`` in use from the next frame on; re-send the static bh -> bt."""
        self._model.install(cal, pipeline, status, settings)
        self._publisher.set_model(cal, prefix)

    def forget(self) -> None:
        """Drop the model in use (``~/reset``)."""
        self._model.forget('reset (in memory)')
        self._publisher.set_model(None, active_prefix(self._cfg['prefix'], self._cfg['side']))

    def describe(self) -> NodeState:
        """Return what the diagnostics report besides their counters."""
        model = self._model
        cal = model.calibration
        method = cal.method if cal is not None else '-'
        undetermined = (str(len(cal.identification.get('undetermined', ())))
                        if method == 'motion' else '-')
        side = cal.side if cal is not None else self._cfg['side']
        return NodeState(
            identified=cal is not None, calibration=model.status, method=method,
            undetermined=undetermined, job=self._identification.job,
            refine_steps=model.settings.refine_steps,
            plausibility_limit=model.settings.plausibility_limit or 0.0,
            marker_error=model.marker_error_kind(), calibration_file=self._store.path(side),
            calibration_save=self._store.save_status, marker_frame=self._input.frame_id,
            recording=self._identification.recording, input_topic=self._input.topic)

    # ------------------------------------------------------------------ the marker path

    def on_frame(self, markers: np.ndarray, stamp: Tuple[int, int], t: float,
                 frame_id: str) -> None:
        """Process one usable marker frame: publish JointState and TF (marker stamp)."""
        self._identification.record(markers, t)
        stats = self._diagnostics.stats
        pipeline = self._model.pipeline
        if pipeline is None:
            bh2w, ok = bh_from_markers(markers[None])
            if ok[0]:
                self._publisher.publish_bh(bh2w[0], stamp, frame_id)
            else:
                stats.bh_invalid += 1
            return
        try:
            result = pipeline.process(markers[None])
        except Exception as exc:  # noqa: BLE001 - a bad frame must never stop the node
            self._diagnostics.reject('kinematics error', f'kinematics failed on a frame: {exc}')
            return
        if not result.bh_valid[0]:
            stats.bh_invalid += 1
            return
        cfg = self._cfg
        self._publisher.publish(result, markers, stamp, frame_id, self._model.marker_error_kind(),
                                cfg['publish_markers_estimated'], cfg['markers_estimated_rate'])
        self._diagnostics.add_result(result)


def main(args: Optional[List[str]] = None) -> int:
    """Run the node until Ctrl-C or SIGTERM (console script ``hand_kinematics_node``)."""
    return run_node(HandKinematicsNode, args, make_executor=events_executor)


if __name__ == '__main__':
    raise SystemExit(main())
