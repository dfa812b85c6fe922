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
What the node publishes for a frame, as numbers: names, frames, masks and poses, no messages.

ROS-free: the node's message layer (``hand_kinematics.ros.conversions``, which re-exports
these) and the offline bag writer (``hand_kinematics.io.bag_writer``) both build their
messages from these, so a bag written offline holds what the live node would publish:

* the node's name and the topics it publishes (:data:`NODE_NAME`, :func:`node_topics`);
* the joint/TF prefix (:func:`active_prefix`) and the marker frame used when markers have
  none (:data:`DEFAULT_FRAME`);
* which joints a frame's JointState holds (:func:`valid_joint_mask`), and its TF transforms
  as translation + quaternion rows (:func:`transform_poses_from_result`);
* the ``~/markers_estimated`` colours and sizes, and the text that says what the marker error
  is (:func:`marker_error_kind`).
"""

from typing import NamedTuple, Optional, Tuple

from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS
from hand_kinematics.pipeline import HandResult
import numpy as np

#: The node's name (``hand_kinematics_node``; its private topics are ``/<name>/...``).
NODE_NAME = 'hand_kinematics_node'
#: The marker frame (TF parent of ``{prefix}bh``) used when the markers have no
#: ``header.frame_id``.
DEFAULT_FRAME = 'world'


class NodeTopics(NamedTuple):
    """
    The fully qualified names of the topics the node publishes its results on.

    Attributes
    ----------
    joint_states : str
        ``joint_states`` (sensor_msgs/JointState).
    tf, tf_static : str
        ``/tf`` and ``/tf_static`` (tf2_msgs/TFMessage).
    markers_estimated : str
        ``~/markers_estimated`` (visualization_msgs/MarkerArray).

    """

    joint_states: str
    tf: str
    tf_static: str
    markers_estimated: str


def node_topics(namespace: str = '/', node_name: str = NODE_NAME) -> NodeTopics:
    """
    Return the topic names the node publishes on, resolved as ROS 2 resolves them.

    Parameters
    ----------
    namespace : str
        The node's namespace (``/`` by default; ``/lab`` gives ``/lab/joint_states``).
    node_name : str
        The node's name (default :data:`NODE_NAME`).

    Raises
    ------
    ValueError
        If the namespace is not absolute or the name is empty or has a ``/``.

    """
    if not namespace.startswith('/'):
        raise ValueError(f'namespace must start with /, got {namespace!r}')
    if not node_name or '/' in node_name:
        raise ValueError(f'node_name must be a plain name, got {node_name!r}')
    ns = namespace.rstrip('/')
    return NodeTopics(f'{ns}/joint_states', '/tf', '/tf_static',
                      f'{ns}/{node_name}/markers_estimated')


def active_prefix(prefix: str, side: str) -> str:
    """Return the joint/TF prefix: ``prefix``, or ``rh_`` / ``lh_`` by ``side``."""
    return prefix or ('rh_' if side == 'right' else 'lh_')


def marker_error_kind(refine_steps: int) -> str:
    """Return what the marker error X - X-hat is (diagnostics, ~/markers_estimated)."""
    if refine_steps:
        return (f'fitted residual (refine_steps {refine_steps}: q, CoRs and X-hat fitted to '
                'the markers)')
    return 'independent validation (closed form: X-hat from q and the model only)'


#: Colours (r, g, b, a) of the three ``~/markers_estimated`` namespaces.
COLOURS = {
    'measured': (0.1, 0.5, 1.0, 1.0),    # blue: the markers as measured
    'estimated': (1.0, 0.55, 0.0, 1.0),  # orange: X-hat reconstructed from q by the model
    'cors': (0.9, 0.1, 0.1, 1.0),        # red: centres of rotation
}
#: Sphere diameters (m) of the three namespaces.
SIZES = {'measured': 0.008, 'estimated': 0.006, 'cors': 0.006}

#: Joint slice of each digit in ``JOINTS`` order.
DIGIT_JOINT_SLICES = {}
_start = 0
for _digit in DIGITS:
    _n = len(DIGIT_CHAINS[_digit].joint_names)
    DIGIT_JOINT_SLICES[_digit] = slice(_start, _start + _n)
    _start += _n
assert _start == len(JOINTS)
#: CoR indices (``CORS`` order) of each digit.
DIGIT_COR_INDICES = {d: tuple(CORS.index(c) for c in DIGIT_CHAINS[d].cor_names if c)
                     for d in DIGITS}


#: (5, 26) bool: row j marks the joints of digit ``DIGITS[j]`` (``DIGIT_JOINT_SLICES``).
_DIGIT_JOINT_ROWS = np.zeros((len(DIGITS), len(JOINTS)), dtype=bool)
for _j, _digit in enumerate(DIGITS):
    _DIGIT_JOINT_ROWS[_j, DIGIT_JOINT_SLICES[_digit]] = True


def valid_joint_mask(result: HandResult, index: int = 0) -> np.ndarray:
    """Return the (26,) bool mask of joints to publish: valid digit and finite angle."""
    # One bool product (row j of _DIGIT_JOINT_ROWS where digit j is valid): a few numpy calls
    # per frame instead of one per digit.
    return (result.digit_valid[index] @ _DIGIT_JOINT_ROWS) & np.isfinite(result.q[index])


# ------------------------------------------------------------------------------- rotations

def quaternions_from_matrices(R: np.ndarray) -> np.ndarray:
    """
    Return unit quaternions (x, y, z, w), w >= 0, of rotation matrices.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Proper rotation matrices.

    Returns
    -------
    ndarray, shape (..., 4)
        ROS order (x, y, z, w).

    """
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    # Shepperd: the symmetric 4x4 matrix whose rows are the four candidate (scaled)
    # quaternions, its diagonal the four candidate squares; per matrix, the row of the
    # largest square is used (numerically safe). Its entries are linear in R: one product.
    K = (R.reshape(-1, 9) @ _SHEPPERD_W + _SHEPPERD_C).reshape(-1, 4, 4)
    n = np.arange(len(K))
    k = np.argmax(K[:, _DIAG, _DIAG], axis=-1)
    q = K[n, k]
    q /= np.sqrt(np.einsum('ij,ij->i', q, q))[:, None]
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(shape + (4,))


def _shepperd_matrices():
    """Return (W (9, 16), c (16,)): K.ravel() = R.ravel() @ W + c (quaternions_from_matrices)."""
    # Entries of K as (constant, {flat index of R: sign}); x, y, z, w order.
    d = {(0, 0): (1, {0: 1, 4: -1, 8: -1}), (1, 1): (1, {0: -1, 4: 1, 8: -1}),
         (2, 2): (1, {0: -1, 4: -1, 8: 1}), (3, 3): (1, {0: 1, 4: 1, 8: 1}),
         (0, 1): (0, {1: 1, 3: 1}), (0, 2): (0, {2: 1, 6: 1}), (0, 3): (0, {7: 1, 5: -1}),
         (1, 2): (0, {5: 1, 7: 1}), (1, 3): (0, {2: 1, 6: -1}), (2, 3): (0, {3: 1, 1: -1})}
    W = np.zeros((9, 16))
    c = np.zeros(16)
    for (i, j), (const, terms) in d.items():
        for a, b in ((i, j), (j, i)):
            c[4 * a + b] = const
            for r, sign in terms.items():
                W[r, 4 * a + b] = sign
    return W, c


_SHEPPERD_W, _SHEPPERD_C = _shepperd_matrices()
_DIAG = np.arange(4)


def transform_poses_from_result(
        result: HandResult, index: int = 0,
        cor2bh: Optional[np.ndarray] = None) -> Tuple[Tuple[int, ...], Optional[np.ndarray]]:
    """
    Return the TF transforms of one frame as numbers: CoR slots and pose rows.

    The same transforms as :func:`transforms_from_result` (which builds its messages from
    these numbers): ``{marker frame} -> {prefix}bh`` first, then ``{prefix}bh ->
    {prefix}cor_<cor>`` for the finite CoR frames of every valid digit.

    Parameters
    ----------
    result : HandResult
        From ``HandPipeline.process``.
    index : int
        Frame of ``result``.
    cor2bh : ndarray, shape (N, 15, 4, 4), optional
        The CoR frames in {BH} to publish; default ``result.cor2bh`` (the measured ones).
        The node passes the calibrated model's forward kinematics at the published angles
        (``pipeline.model_forward(cal, q, constant_offsets=True)``), i.e. the URDF's.

    Returns
    -------
    slots : tuple of int
        ``CORS`` index of every CoR transform, in message order (after the bh one).
    poses : ndarray, shape (1 + len(slots), 7)
        Translation x, y, z and rotation x, y, z, w (ROS order) of every transform.
        None (and ``slots`` empty) if the BH cluster is invalid.

    """
    if not result.bh_valid[index]:
        return (), None
    valid = result.digit_valid[index].tolist()
    slots = [c for j, d in enumerate(DIGITS) if valid[j] for c in DIGIT_COR_INDICES[d]]
    # One (1 + n, 4, 4) stack: {BH} in {marker frame}, then the CoR frames in {BH}.
    frames = np.empty((1 + len(slots), 4, 4))
    frames[0] = result.bh2w[index]
    if slots:
        frames[1:] = (result.cor2bh if cor2bh is None else cor2bh)[index, slots]
        finite = np.isfinite(frames[1:]).all(axis=(1, 2))
        if not finite.all():
            slots = [c for c, ok in zip(slots, finite) if ok]
            frames = frames[np.concatenate(([True], finite))]
    if _POSE_ROWS is not None:
        return tuple(slots), _POSE_ROWS(frames)
    poses = np.empty((len(frames), 7))
    poses[:, :3] = frames[:, :3, 3]
    poses[:, 3:] = quaternions_from_matrices(frames[:, :3, :3])
    return tuple(slots), poses


def _compiled_pose_rows():
    """Return ``kinematics.tf_kernel.pose_rows`` where the kernel loads, else None."""
    from hand_kinematics.compiled import kernel_available
    if not kernel_available():
        return None
    from hand_kinematics.kinematics.tf_kernel import pose_rows
    return pose_rows


#: The compiled pose rows of ``transform_poses_from_result`` (None: the numpy reference).
_POSE_ROWS = _compiled_pose_rows()


def warm_up_poses() -> None:
    """Compile (or load from numba's cache) the pose rows now, not on the first frame."""
    if _POSE_ROWS is not None:
        _POSE_ROWS(np.eye(4)[None])


__all__ = [
    'active_prefix', 'COLOURS', 'DEFAULT_FRAME', 'DIGIT_COR_INDICES', 'DIGIT_JOINT_SLICES',
    'marker_error_kind', 'NODE_NAME', 'node_topics', 'NodeTopics', 'quaternions_from_matrices',
    'SIZES', 'transform_poses_from_result', 'valid_joint_mask', 'warm_up_poses',
]
