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
The parameters of ``hand_kinematics_node``: the table, and the checks the descriptors cannot do.

Rows ``(name, default, description, extra descriptor fields)`` for
:func:`hand_kinematics.ros.parameters.declare_table`; every description states the unit and
the range. :func:`validate_parameter` is called by the node's on-set-parameters callback (at
start too), which refuses a bad value with the returned reason. The defaults equal
``config/hand_kinematics.yaml`` (a test checks it).
"""

import os
import re
from typing import Any, Dict, Optional, Tuple

from hand_kinematics.calibration import (
    BH_FITS, COR_ORDERS, IDENTIFICATION_METHODS, PALM_ARC_MODELS, SIDES)
from hand_kinematics.labels import parse_label_map
from hand_kinematics.mocap_labels import parse_index_map
from hand_kinematics.model.names import CORS
from hand_kinematics.model.offsets import load_offsets, OFFSET_RANGE
from hand_kinematics.pipeline import PLAUSIBILITY_LIMIT
from hand_kinematics.ros.parameters import choice_reason, value_range
from rcl_interfaces.msg import ParameterType

__all__ = ['default_calibration_folder', 'default_calibration_path', 'INPUT_TYPES',
           'PARAMETERS', 'PLAUSIBILITY_RANGE', 'REFINE_STEPS_RANGE', 'validate_parameter']

_NEXT_ID = ' Takes effect at the next identification.'
#: Values of ``input_type``: the message type of the ``markers`` topic.
INPUT_TYPES = ('marker_array', 'mocap4r2_markers')
#: Range of ``refine_steps`` (also in its descriptor).
REFINE_STEPS_RANGE = (0, 10)
#: Range of ``plausibility_limit`` (m; 0 = no gate).
PLAUSIBILITY_RANGE = (0.0, 1.0)

#: (name, default, description, extra descriptor fields).
PARAMETERS = [
    ('side', 'right', "Hand that wears the markers: 'right' or 'left'." + _NEXT_ID, {}),
    ('prefix', '', "Joint/TF name prefix; '' = 'rh_' for a right hand, 'lh_' for a left "
     'hand.' + _NEXT_ID, {}),
    ('hand_length', 0.1838, 'Hand length HL (m), wrist crease to middle fingertip, '
     '[0.05, 0.40].' + _NEXT_ID, value_range(0.05, 0.40)),
    ('offsets_file', '', "YAML of marker-to-CoR distances ||h|| (m) per CoR; '' = the "
     'packaged config/marker_offsets.yaml.' + _NEXT_ID, {}),
    ('input_type', 'marker_array', "Message type of the markers topic: 'marker_array' "
     "(visualization_msgs/MarkerArray) or 'mocap4r2_markers' (mocap4r2_msgs/Markers, the "
     'mocap4r2 drivers). Read-only.', {'read_only': True}),
    ('label_source', 'ns', "MarkerArray field that carries the label: 'ns' or 'text' "
     "(input_type 'marker_array').", {}),
    ('label_prefix', '', "Subject prefix of the labels (e.g. 'RHand:', a Vicon subject "
     "name + ':'): labels with another prefix are ignored; '' = any 'Subject:' prefix is "
     'stripped. The rule: docs/conventions.md, Labels.', {}),
    ('label_map', [''], "Entries 'their_label=canonical' (canonical: BH0 ... Tip5); empty "
     'entries are ignored.', {'type': ParameterType.PARAMETER_STRING_ARRAY}),
    ('marker_index_map', [''], "Entries 'marker_index=label' (input_type "
     "'mocap4r2_markers'): the label of a marker that has no marker_name (or id_type "
     'USE_INDEX), resolved then like a name (label_map, label_prefix); markers with an index '
     'not in the map are ignored with a warning. Empty entries are ignored.',
     {'type': ParameterType.PARAMETER_STRING_ARRAY}),
    ('unit_scale', 1.0, 'Factor from the source unit to metres, (0, 1]: 1.0 for metres, '
     '0.001 for millimetres.', value_range(0.0, 1.0)),
    ('calibration_file', '', 'Calibration YAML loaded at start and written by the services; '
     "'' = $ROS_HOME/hand_kinematics/calibration_<side>.yaml (ROS_HOME default ~/.ros; that "
     'folder is created when needed). A path in any other folder must be in an existing '
     'one. A change takes effect at the next save (it is not loaded).', {}),
    ('robot_state_publisher_node', 'robot_state_publisher', 'Node whose robot_description '
     'is set to the new URDF after each identification: a relative name is resolved in this '
     "node's namespace (default: the robot_state_publisher next to this node), an absolute "
     "one (/human/robot_state_publisher) is used as is; '' = none.", {}),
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
     value_range(*REFINE_STEPS_RANGE, integer=True)),
    ('plausibility_limit', PLAUSIBILITY_LIMIT, 'A digit whose largest marker error (closed '
     'form: or circle gap) exceeds this (m) in a frame does not fit the hand there (markers '
     'of another body, a wrong label map): its joints are left out of joint_states and its '
     'CoRs out of TF, and the diagnostics count it, [0, 1]; 0 = no gate. Applies at once.',
     value_range(*PLAUSIBILITY_RANGE)),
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

_CHOICES: Dict[str, Tuple[str, ...]] = {
    'side': SIDES,
    'input_type': INPUT_TYPES,
    'label_source': ('ns', 'text'),
    'palm_arc': PALM_ARC_MODELS,
    'cor_order': COR_ORDERS,
    'bh_fit': BH_FITS,
    'qos_reliability': ('best_effort', 'reliable'),
    'identification_method': IDENTIFICATION_METHODS,
}
#: A ROS node name, optionally with a namespace (``/robot/robot_state_publisher``).
_NODE_PATH = re.compile(r'/?([A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*')


def default_calibration_path(side: str) -> str:
    """Return ``$ROS_HOME/hand_kinematics/calibration_<side>.yaml`` (ROS_HOME: ~/.ros)."""
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'hand_kinematics', f'calibration_{side}.yaml')


def default_calibration_folder() -> str:
    """Return ``$ROS_HOME/hand_kinematics``, the folder the node creates when it needs it."""
    return os.path.dirname(default_calibration_path('right'))


def _calibration_file_reason(value: str) -> Optional[str]:
    """Return why ``value`` cannot be the calibration file (None if it can)."""
    path = os.path.abspath(os.path.expanduser(value))
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        return f'calibration_file {value!r} is a folder; give a file name (e.g. {path}/cal.yaml)'
    if folder == os.path.abspath(default_calibration_folder()):
        return None  # the node's own folder (a launch file may name the default explicitly)
    if not os.path.isdir(folder):
        what = 'is not a folder' if os.path.exists(folder) else 'does not exist'
        return (f'calibration_file {value!r}: its folder {folder} {what}; create it first '
                "(or use '' for $ROS_HOME/hand_kinematics/)")
    return None


def validate_parameter(name: str, value: Any) -> Optional[str]:
    """
    Return None if ``value`` is acceptable for parameter ``name``, else the reason.

    Ranges and types are also enforced by the descriptors; this checks what they cannot.

    Parameters
    ----------
    name : str
        A name of :data:`PARAMETERS`.
    value : object
        The proposed value.

    Returns
    -------
    str or None
        Why the value is refused.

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
    if name == 'plausibility_limit' and not (
            isinstance(value, float)
            and PLAUSIBILITY_RANGE[0] <= value <= PLAUSIBILITY_RANGE[1]):
        return (f'plausibility_limit must be a length in [{PLAUSIBILITY_RANGE[0]:g}, '
                f'{PLAUSIBILITY_RANGE[1]:g}] m (0 = no gate), got {value!r}')
    if name == 'unit_scale' and not value > 0.0:
        return f'unit_scale must be > 0 (0.001 for millimetres), got {value!r}'
    if name == 'label_map':
        try:
            parse_label_map([e for e in (value or []) if e])
        except ValueError as exc:
            return str(exc)
    if name == 'marker_index_map':
        try:
            parse_index_map(value or [])
        except ValueError as exc:
            return str(exc)
    if name == 'offsets_file' and value:
        try:
            load_offsets(os.path.expanduser(value))
        except (OSError, ValueError) as exc:
            return f'offsets_file {value!r} cannot be used: {exc}'
    if name == 'calibration_file' and value:
        return _calibration_file_reason(value)
    if name == 'robot_state_publisher_node' and value and not _NODE_PATH.fullmatch(value):
        return (f'robot_state_publisher_node {value!r} is not a node name (e.g. '
                "robot_state_publisher or /robot/robot_state_publisher; '' = none)")
    if name.startswith('offsets.') and value != 0.0 and not (
            OFFSET_RANGE[0] <= value <= OFFSET_RANGE[1]):
        return (f'{name} = {value} m is outside [{OFFSET_RANGE[0]}, {OFFSET_RANGE[1]}] m '
                '(0 = from offsets_file)')
    return None
