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
TF broadcasters: the real ``tf2_ros`` ones when available, else a minimal stand-in.

:class:`StaticTransformPublisher` is the one the node uses for ``/tf_static`` on every distro
(tf2_ros or not): it keeps every static transform by child frame, replaces one that is sent
again, and publishes the whole set in one message each time. tf2_ros_py's own
``StaticTransformBroadcaster`` differs between versions: the oldest publish only the
transforms of the last call (a late joiner misses the others), and some keep the FIRST
transform of a child frame and silently drop every later one (so a second identification's
bh -> bt never reaches ``/tf_static``).

On a ROS 2 distro ``tf2_ros`` exists and :data:`TransformBroadcaster` /
:data:`StaticTransformBroadcaster` are tf2_ros's own classes. On a machine without a distro
(this project's dev and CI machines: rclpy from PyPI wheels, no tf2_ros) they are the
stand-ins below, which publish ``tf2_msgs/TFMessage`` exactly the way tf2_ros does, so real tf2
listeners interoperate with them. Both offer ``sendTransform(transform_or_list)``.

:func:`serialized_sender` gives a broadcaster's fast path for an already serialised
TFMessage (``bytes``): the stand-in's :meth:`StandInTransformBroadcaster.send_serialized`, or
the ``publish`` of tf2_ros's own ``/tf`` publisher (its ``pub_tf``, a plain rclpy publisher).
"""

from typing import Callable, Dict, Iterable, Optional, Union

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage

try:  # pragma: no cover - exercised on a ROS 2 distro only
    from tf2_ros import StaticTransformBroadcaster, TransformBroadcaster
    HAVE_TF2_ROS = True
except ImportError:
    HAVE_TF2_ROS = False
    TransformBroadcaster = StaticTransformBroadcaster = None

#: QoS of ``/tf`` as tf2_ros uses it (reliable, volatile, depth 100).
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: QoS of ``/tf_static`` as tf2_ros uses it (reliable, transient local, depth 1).
TF_STATIC_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _as_list(transforms):
    return list(transforms) if isinstance(transforms, (list, tuple)) else [transforms]


class StaticTransformPublisher:
    """
    The static transforms of a node, always published whole on ``/tf_static``.

    ``/tf_static`` is transient local with depth 1: a subscriber gets the LAST message only,
    so that message must hold every static transform of the node. Each
    :meth:`sendTransform` adds the given transforms (replacing any of the same child frame)
    and publishes the whole set in one ``TFMessage``, so an existing subscriber and a late
    joiner both see the newest transform of every child frame, whatever the tf2_ros version.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that publishes.
    qos : QoSProfile, optional
        Default :data:`TF_STATIC_QOS` (reliable, transient local, depth 1).

    """

    def __init__(self, node: Node, qos: Optional[QoSProfile] = None) -> None:
        self._pub = node.create_publisher(TFMessage, '/tf_static', qos or TF_STATIC_QOS)
        self._transforms: Dict[str, TransformStamped] = {}

    def sendTransform(  # noqa: N802 - tf2_ros's name
            self, transform: Union[TransformStamped, Iterable[TransformStamped]]) -> None:
        """Add (or replace by child frame) one or more transforms; publish them all."""
        for t in _as_list(transform):
            self._transforms[t.child_frame_id] = t
        self._pub.publish(TFMessage(transforms=list(self._transforms.values())))

    @property
    def transforms(self) -> Dict[str, TransformStamped]:
        """Return the transforms held, by child frame (a copy)."""
        return dict(self._transforms)


class StandInTransformBroadcaster:
    """
    Stand-in for ``tf2_ros.TransformBroadcaster``, used ONLY because tf2_ros is absent here.

    Publishes ``tf2_msgs/TFMessage`` on ``/tf`` (QoS depth 100, reliable, volatile), one
    message per :meth:`sendTransform` call, like tf2_ros does.

    Parameters
    ----------
    node : rclpy.node.Node
    qos : QoSProfile, optional

    """

    def __init__(self, node: Node, qos: Optional[QoSProfile] = None) -> None:
        self._pub = node.create_publisher(TFMessage, '/tf', qos or TF_QOS)

    def sendTransform(  # noqa: N802 - tf2_ros's name
            self, transform: Union[TransformStamped, Iterable[TransformStamped]]) -> None:
        """Publish one ``TransformStamped`` or a list of them in ONE TFMessage."""
        self._pub.publish(TFMessage(transforms=_as_list(transform)))

    def send_serialized(self, data: bytes) -> None:
        """Publish one already serialised TFMessage (CDR ``bytes``, as rclpy serialises)."""
        self._pub.publish(data)


class StandInStaticTransformBroadcaster(StaticTransformPublisher):
    """
    Stand-in for ``tf2_ros.StaticTransformBroadcaster``, used ONLY because tf2_ros is absent.

    The same as :class:`StaticTransformPublisher` (which the node uses everywhere).
    """


def serialized_sender(broadcaster: object) -> Optional[Callable[[bytes], None]]:
    """
    Return a callable that publishes a serialised TFMessage through ``broadcaster``, or None.

    Parameters
    ----------
    broadcaster : StandInTransformBroadcaster or tf2_ros.TransformBroadcaster
        The broadcaster; for tf2_ros's, its ``pub_tf`` publisher is used if it is an rclpy
        ``Publisher`` of ``tf2_msgs/TFMessage`` (rclpy's ``publish`` accepts ``bytes``).

    Returns
    -------
    callable or None
        ``send(data)``; None if the broadcaster offers no such path (then use
        ``sendTransform``).

    """
    send = getattr(broadcaster, 'send_serialized', None)
    if callable(send):
        return send
    pub = getattr(broadcaster, 'pub_tf', None)
    if isinstance(pub, Publisher) and pub.msg_type is TFMessage:
        return pub.publish
    return None


if not HAVE_TF2_ROS:
    TransformBroadcaster = StandInTransformBroadcaster  # noqa: F811
    StaticTransformBroadcaster = StandInStaticTransformBroadcaster  # noqa: F811

__all__ = ['HAVE_TF2_ROS', 'StandInStaticTransformBroadcaster', 'StandInTransformBroadcaster',
           'serialized_sender', 'StaticTransformBroadcaster', 'StaticTransformPublisher',
           'TF_QOS', 'TF_STATIC_QOS', 'TransformBroadcaster']
