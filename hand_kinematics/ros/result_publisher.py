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
What the node publishes for every marker frame: JointState, TF, ~/markers_estimated.

For one frame, all stamped with the incoming marker stamp:

* ``joint_states``: the joints of the digits valid in that frame (a digit that is missing
  markers, or whose markers do not fit the hand, ``HandResult.implausible``, is left out:
  never NaN, never a stale value);
* ``/tf``: ONE ``TFMessage`` with ``{marker frame} -> {prefix}bh`` (the measured {BH}) and
  ``{prefix}bh -> {prefix}cor_<cor>`` for the CoRs of the valid digits. The CoR frames are
  the calibrated model's forward kinematics at the published joint angles, with the skeletal
  offsets d at their q = 0 values (``pipeline.model_forward(cal, q,
  constant_offsets=True)``): exactly the generated URDF's forward kinematics, so rviz's hand
  model (robot_state_publisher) and the TF frames agree. They are evaluated on the URDF's
  own joint tree (:class:`~hand_kinematics.ros.urdf_fk.UrdfForwardKinematics`, ~0.05 ms
  instead of ~0.6 ms for ``model_forward``; the same frames to 1e-10), read from
  ``urdf.urdf_from_calibration`` when the model is set (``model_forward`` if that fails).
  The measured (closed-form) CoRs are on ``~/markers_estimated``;
* ``~/markers_estimated`` (throttled): the measured markers, X-hat and the measured CoRs.

``/tf_static`` holds ``{prefix}bh -> {prefix}bt`` (:class:`~hand_kinematics.ros.tf.
StaticTransformPublisher`: the whole static set in every message, on every distro).
JointState and TF go out as serialised bytes patched into cached templates (the same
messages as ``conversions.joint_state_from_result`` / ``transforms_from_result`` build).
"""

import time
from typing import Callable, Optional, Tuple

from hand_kinematics.calibration import Calibration
from hand_kinematics.model.names import CORS, prefixed_joint_names
from hand_kinematics.pipeline import HandResult, model_forward
from hand_kinematics.published import warm_up_poses
from hand_kinematics.ros import conversions
from hand_kinematics.ros.templates import JointStateTemplate, TemplateCache, TFMessageTemplate
from hand_kinematics.ros.tf import (
    serialized_sender, StaticTransformPublisher, TransformBroadcaster)
from hand_kinematics.ros.urdf_fk import UrdfForwardKinematics
from hand_kinematics.urdf import bone_link_name, urdf_from_calibration
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

__all__ = ['ResultPublisher']


class ResultPublisher:
    """
    The publishers of a node's per-frame output and of its static transform.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    prefix : str
        Joint and TF prefix until :meth:`set_model` (``rh_`` / ``lh_``).

    """

    def __init__(self, node: Node, prefix: str) -> None:
        self._node = node
        self._joints = node.create_publisher(JointState, 'joint_states', 10)
        self._estimated = node.create_publisher(MarkerArray, '~/markers_estimated', 10)
        self._tf = TransformBroadcaster(node)
        #: Fast path: TFMessages as serialised bytes (None: only sendTransform).
        self._tf_send_serialized: Optional[Callable[[bytes], None]] = serialized_sender(
            self._tf)
        self._tf_static = StaticTransformPublisher(node)
        self._cal: Optional[Calibration] = None
        self._fk: Optional[UrdfForwardKinematics] = None
        self._last_estimated = -np.inf
        self.set_prefix(prefix)
        warm_up_poses()

    @property
    def prefix(self) -> str:
        """Return the joint/TF prefix in use."""
        return self._prefix

    def set_prefix(self, prefix: str) -> None:
        """Name joints and frames with ``prefix`` (the message templates are remade)."""
        self._prefix = prefix
        self._joint_names = prefixed_joint_names(prefix)
        self._cor_frames = [f'{prefix}cor_{c}' for c in CORS]
        self._joint_templates = TemplateCache(self._make_joint_template)
        self._tf_templates = TemplateCache(self._make_tf_template)

    def set_model(self, cal: Optional[Calibration], prefix: str) -> None:
        """Publish with ``cal`` (None: before identification) and send the static bh -> bt."""
        self._cal = cal
        self.set_prefix(prefix)
        self._fk = None
        if cal is not None:
            try:
                self._fk = UrdfForwardKinematics(
                    urdf_from_calibration(cal, prefix), self._joint_names,
                    [bone_link_name(c, prefix) for c in CORS])
            except (ValueError, TypeError, KeyError, IndexError) as exc:
                self._node.get_logger().warning(
                    f'TF CoR frames from model_forward (the URDF could not be read: {exc})')
            stamp = self._node.get_clock().now().to_msg()
            self._tf_static.sendTransform([conversions.transform_from_matrix(
                cal.bt2bh, stamp, prefix + 'bh', prefix + 'bt')])

    def _make_joint_template(self, mask: bytes) -> JointStateTemplate:
        """Return the JointState template of the joints in ``mask`` (bool bytes)."""
        names = self._joint_names
        return JointStateTemplate([names[i] for i in np.flatnonzero(np.frombuffer(mask, bool))])

    def _make_tf_template(self, key: Tuple[str, Tuple[int, ...]]) -> TFMessageTemplate:
        """Return the TFMessage template of ``key`` = (marker frame, CoR slots)."""
        frame_id, slots = key
        bh = self._prefix + 'bh'
        return TFMessageTemplate([(frame_id, bh)] + [(bh, self._cor_frames[c]) for c in slots])

    def publish_bh(self, bh2w: np.ndarray, stamp: Tuple[int, int], frame_id: str) -> None:
        """Publish ``{marker frame} -> {prefix}bh`` alone (before identification)."""
        self._tf.sendTransform([conversions.bh_transform(
            bh2w, conversions.to_time(stamp), frame_id, self._prefix)])

    def model_frames(self, result: HandResult) -> np.ndarray:
        """Return the (1, 15, 4, 4) CoR frames TF publishes: the URDF's FK at ``result.q``."""
        if self._fk is not None:
            return self._fk(result.q[0])[None]
        return model_forward(self._cal, result.q[:1], constant_offsets=True)[2]

    def publish(self, result: HandResult, markers: np.ndarray, stamp: Tuple[int, int],
                frame_id: str, error_kind: str, estimated: bool, estimated_rate: float) -> None:
        """
        Publish JointState and TF of one processed frame (and ~/markers_estimated, throttled).

        Parameters
        ----------
        result : HandResult
            One frame, from the pipeline of the model set with :meth:`set_model`.
        markers : ndarray, shape (25, 3)
            The measured markers of the frame (m).
        stamp : (int, int)
            The incoming marker stamp (sec, nanosec).
        frame_id : str
            The marker frame (TF parent).
        error_kind : str
            What the marker error is (the text of the X-hat marker).
        estimated : bool
            Publish ``~/markers_estimated`` at all.
        estimated_rate : float
            Its largest rate (Hz).

        """
        sec, nanosec = stamp
        mask = conversions.valid_joint_mask(result)
        if mask.any():
            template = self._joint_templates(mask.tobytes())
            self._joints.publish(template.fill(sec, nanosec, result.q[0][mask]))
        cor2bh = self.model_frames(result)
        if self._tf_send_serialized is None:
            self._tf.sendTransform(conversions.transforms_from_result(
                result, stamp, frame_id, self._prefix, cor_frames=self._cor_frames,
                cor2bh=cor2bh))
        else:
            slots, poses = conversions.transform_poses_from_result(result, cor2bh=cor2bh)
            template = self._tf_templates((frame_id, slots))
            self._tf_send_serialized(template.fill(sec, nanosec, poses))
        if estimated:
            now = time.monotonic()
            if now - self._last_estimated >= 1.0 / estimated_rate:
                self._last_estimated = now
                msg = conversions.marker_array_from_result(result, markers, stamp, frame_id)
                # The X-hat marker says what its distance to the measured markers means.
                msg.markers[1].text = error_kind
                self._estimated.publish(msg)
