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
Safety check of a robot joint trajectory: limit margins, joint speed, fingertip contacts.

Pure numpy (no ROS); ``hand_kinematics_tool retarget --check`` is its command line and
docs/retargeting.md, "Safety check (``retarget --check``)", its description. Three checks
on a trajectory ``q`` (N, n) rad at times ``time`` (N,) s, in the robot's independent joint
order:

* **limit margins** (:func:`check_limits`): per joint the smallest distance (rad) to its
  lower and upper limit over the trial, and the frames within ``margin`` of a limit. A limit
  on which the joint's rest (open) posture lies -- a *rest stop*, e.g. every SVH lower limit
  -- is counted apart and does not fail: the open hand sits there by design. Any other limit
  fails when a frame comes within ``margin`` of it; ``margin = 0`` fails only beyond it.
  Mimic joints (URDF ``<mimic>``) are checked against their own limits too, at
  ``multiplier * q[master] + offset``: the retargeting clips only the commanded joints, so a
  master inside its range may drive a mimic joint past its own (the SVH right middle distal
  mimic ``right_hand_j15`` reaches 1.395 rad against its 1.334 limit). A frame beyond a limit
  (by more than ``BEYOND_TOLERANCE``) fails even at a rest stop.
* **joint speed** (:func:`check_velocity`): per joint ``max |dq/dt|`` (rad/s) between
  consecutive frames, against the limit that ``hand_retargeting_node`` enforces, the smaller
  of ``max_velocity`` (its parameter, default :data:`DEFAULT_MAX_VELOCITY`) and the URDF's
  ``<limit velocity>``. A frame above it fails: the node would clamp the command there (the
  robot then lags the human).
* **fingertip contacts** (:func:`check_tips`): every tip link (configuration
  ``fingers.*.tip_link``) is a sphere of ``radius`` (m) centred on the link's origin; two
  tips overlap when their centres are closer than ``2 radius``. The URDF's collision meshes
  are never read (``robot_model`` ignores them), so this simple check is always the one used.
  Thumb-finger overlaps are pinches, which the retargeting aims for: they are counted apart
  and never fail. Finger-finger overlaps fail.
"""

from dataclasses import dataclass
import itertools
import math
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

#: ``hand_retargeting_node``'s ``max_velocity`` default (rad/s).
DEFAULT_MAX_VELOCITY = 3.0
#: Default limit margin (rad), about 1.1 degrees.
DEFAULT_MARGIN = 0.02
#: Default fingertip sphere radius (m).
DEFAULT_TIP_RADIUS = 0.01
#: A limit within this of the rest posture (rad) is the joint's rest stop.
REST_STOP_TOLERANCE = 1e-6
#: A joint more than this beyond a limit (rad) fails, rest stop or not.
BEYOND_TOLERANCE = 1e-6
#: Relative tolerance of the velocity comparison (float round-off of dq / dt).
VELOCITY_TOLERANCE = 1e-9
#: The robot finger whose contacts with the others are pinches.
THUMB = 'thumb'


def frame_ranges(mask: np.ndarray) -> Tuple[Tuple[int, int], ...]:
    """
    Return the runs of True in ``mask`` as inclusive ``(first, last)`` frame indices.

    Parameters
    ----------
    mask : ndarray of bool, shape (N,)
        One flag per frame.

    Returns
    -------
    tuple of (int, int)
        In order; empty when no frame is True.

    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return ()
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return tuple((int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2]))


class _PerFrameResult:
    """A joint's result whose failing frames are ``failed_frames`` (ranges, inclusive)."""

    @property
    def passed(self) -> bool:
        """Return True when no frame failed."""
        return not self.failed_frames

    @property
    def failed_count(self) -> int:
        """Return the number of failing frames."""
        return frame_count(self.failed_frames)


class _PerJointCheck:
    """A check made of per-joint results ``joints`` (each with ``joint`` and ``passed``)."""

    @property
    def passed(self) -> bool:
        """Return True when every joint passed."""
        return all(j.passed for j in self.joints)

    @property
    def failed(self) -> Tuple[str, ...]:
        """Return the names of the joints that failed."""
        return tuple(j.joint for j in self.joints if not j.passed)


def frame_count(ranges: Sequence[Tuple[int, int]]) -> int:
    """Return the number of frames in inclusive frame ranges ``[(a, b), ...]``."""
    return sum(b - a + 1 for a, b in ranges)


def ranges_text(ranges: Sequence[Tuple[int, int]], most: int = 3) -> str:
    """Return ``'12-15, 40'`` for frame ranges (at most ``most`` of them, then ``...``)."""
    if not ranges:
        return '-'
    parts = [f'{a}' if a == b else f'{a}-{b}' for a, b in ranges[:most]]
    if len(ranges) > most:
        parts.append('...')
    return ', '.join(parts)


# --------------------------------------------------------------------------- limits

@dataclass(frozen=True)
class JointMargin(_PerFrameResult):
    """
    Limit margins of one joint over a trial.

    Attributes
    ----------
    joint : str
    lower, upper : float
        The URDF limits (rad; m for a prismatic joint; -inf/inf when absent).
    to_lower, to_upper : float
        Smallest ``q - lower`` and ``upper - q`` over the trial (rad); negative beyond the
        limit; inf for an absent limit.
    near_lower, near_upper : int
        Frames with ``q - lower < margin`` (resp. ``upper - q < margin``).
    rest_stop_lower, rest_stop_upper : bool
        The rest posture lies on that limit: its frames are counted but do not fail (unless
        beyond it).
    failed_frames : tuple of (int, int)
        Frame ranges near a limit that is not a rest stop, or beyond any limit
        (:func:`frame_ranges`).
    master : str
        For a mimic joint, the commanded joint that drives it; '' for a commanded joint.

    """

    joint: str
    lower: float
    upper: float
    to_lower: float
    to_upper: float
    near_lower: int
    near_upper: int
    rest_stop_lower: bool
    rest_stop_upper: bool
    failed_frames: Tuple[Tuple[int, int], ...]
    master: str = ''


@dataclass(frozen=True)
class LimitCheck(_PerJointCheck):
    """
    The limit-margin check (:func:`check_limits`).

    Attributes
    ----------
    margin : float
        rad.
    joints : tuple of JointMargin
        Robot joint order, then the mimic joints (URDF order) when checked.

    """

    margin: float
    joints: Tuple[JointMargin, ...]


def _check_margin(margin: float) -> float:
    margin = float(margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f'limit margin must be a finite angle >= 0 (rad), got {margin!r}')
    return margin


def _trajectory(q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(names):
        raise ValueError(f'joint trajectory: expected shape (N, {len(names)}) for joints '
                         f'{list(names)}, got {q.shape}')
    if not len(q):
        raise ValueError('joint trajectory: no frames')
    bad = ~np.isfinite(q)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f'joint trajectory: joint {names[j]!r} is not finite in frame {i} '
                         f'({int(bad.sum())} cells in all)')
    return q


def check_limits(q: np.ndarray, names: Sequence[str], lower: np.ndarray, upper: np.ndarray,
                 rest: Optional[np.ndarray] = None,
                 margin: float = DEFAULT_MARGIN,
                 masters: Optional[Sequence[str]] = None) -> LimitCheck:
    """
    Check how close each joint comes to its position limits.

    Parameters
    ----------
    q : ndarray, shape (N, n)
        Joint trajectory (rad).
    names : sequence of str, length n
        Joint names.
    lower, upper : ndarray, shape (n,)
        Position limits (rad; -inf/inf for none).
    rest : ndarray, shape (n,), optional
        Rest posture (rad); a limit it lies on (within ``REST_STOP_TOLERANCE``) is a rest
        stop, which does not fail. None: no rest stops.
    margin : float
        rad, >= 0: a frame with ``q - lower < margin`` or ``upper - q < margin`` is near.
    masters : sequence of str, length n, optional
        Per joint, the joint driving it when it is a mimic joint, else '' (the report says
        which joints are mimic). None: all ''.

    Returns
    -------
    LimitCheck

    Raises
    ------
    ValueError
        For a negative or non-finite margin, shapes that do not match ``names``, or a
        non-finite joint value (naming the joint and the frame).

    """
    margin = _check_margin(margin)
    q = _trajectory(q, names)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    to_lower = q - lower
    to_upper = upper - q
    near_lo = to_lower < margin
    near_hi = to_upper < margin
    if rest is None:
        stop_lo = stop_hi = np.zeros(len(names), dtype=bool)
    else:
        rest = np.asarray(rest, dtype=float)
        stop_lo = np.abs(rest - lower) <= REST_STOP_TOLERANCE
        stop_hi = np.abs(upper - rest) <= REST_STOP_TOLERANCE
    masters = [''] * len(names) if masters is None else [str(m) for m in masters]
    if len(masters) != len(names):
        raise ValueError(f'masters: expected {len(names)} names, got {len(masters)}')
    beyond = (to_lower < -BEYOND_TOLERANCE) | (to_upper < -BEYOND_TOLERANCE)
    fails = (near_lo & ~stop_lo) | (near_hi & ~stop_hi) | beyond
    joints = tuple(JointMargin(
        str(name), float(lower[j]), float(upper[j]), float(to_lower[:, j].min()),
        float(to_upper[:, j].min()), int(near_lo[:, j].sum()), int(near_hi[:, j].sum()),
        bool(stop_lo[j]), bool(stop_hi[j]), frame_ranges(fails[:, j]), masters[j])
        for j, name in enumerate(names))
    return LimitCheck(margin, joints)


# --------------------------------------------------------------------------- velocity

@dataclass(frozen=True)
class JointSpeed(_PerFrameResult):
    """
    Joint speed of one joint over a trial.

    Attributes
    ----------
    joint : str
    limit : float
        The effective limit (rad/s): the smaller of ``max_velocity`` and the URDF's.
    urdf_limit : float
        The URDF's ``<limit velocity>`` (rad/s; inf when absent).
    max_speed : float
        Largest ``|q[i] - q[i-1]| / (t[i] - t[i-1])`` (rad/s).
    frame_of_max : int
        The frame ``i`` where it occurs.
    failed_frames : tuple of (int, int)
        Frame ranges ``i`` whose speed from frame ``i - 1`` exceeds the limit.

    """

    joint: str
    limit: float
    urdf_limit: float
    max_speed: float
    frame_of_max: int
    failed_frames: Tuple[Tuple[int, int], ...]


@dataclass(frozen=True)
class VelocityCheck(_PerJointCheck):
    """
    The joint-speed check (:func:`check_velocity`).

    Attributes
    ----------
    max_velocity : float
        The configured limit (rad/s), before the URDF's.
    rate : float
        The trial's frame rate (Hz): 1 / the median time step.
    joints : tuple of JointSpeed

    """

    max_velocity: float
    rate: float
    joints: Tuple[JointSpeed, ...]


def effective_velocity_limit(max_velocity: float, urdf_velocity: np.ndarray) -> np.ndarray:
    """
    Return the velocity limit (n,) rad/s that ``hand_retargeting_node`` enforces.

    Parameters
    ----------
    max_velocity : float
        The node's ``max_velocity`` (rad/s), > 0.
    urdf_velocity : ndarray, shape (n,)
        The URDF's ``<limit velocity>`` (rad/s; inf when absent), ``RobotModel.velocity``.

    """
    max_velocity = float(max_velocity)
    if not (math.isfinite(max_velocity) and max_velocity > 0):
        raise ValueError(f'max_velocity must be a finite speed > 0 (rad/s), got {max_velocity!r}')
    return np.minimum(max_velocity, np.asarray(urdf_velocity, dtype=float))


def check_velocity(q: np.ndarray, time: np.ndarray, names: Sequence[str],
                   urdf_velocity: np.ndarray,
                   max_velocity: float = DEFAULT_MAX_VELOCITY) -> VelocityCheck:
    """
    Check the joint speeds between consecutive frames against the node's velocity limit.

    Parameters
    ----------
    q : ndarray, shape (N, n)
        Joint trajectory (rad), N >= 2.
    time : ndarray, shape (N,)
        Frame times (s), strictly increasing.
    names : sequence of str, length n
        Joint names.
    urdf_velocity : ndarray, shape (n,)
        The URDF's velocity limits (rad/s; inf for none).
    max_velocity : float
        rad/s; the effective limit is the smaller of this and the URDF's.

    Returns
    -------
    VelocityCheck

    Raises
    ------
    ValueError
        For fewer than 2 frames, times that do not increase (naming the frame), or a
        non-positive ``max_velocity``.

    """
    q = _trajectory(q, names)
    time = np.asarray(time, dtype=float).reshape(-1)
    if len(time) != len(q):
        raise ValueError(f'joint trajectory: {len(time)} times for {len(q)} frames')
    if len(q) < 2:
        raise ValueError('joint trajectory: the velocity check needs at least 2 frames')
    dt = np.diff(time)
    bad = ~(dt > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0]) + 1
        raise ValueError(f'joint trajectory: time does not increase at frame {i} '
                         f'({time[i - 1]!r} s then {time[i]!r} s)')
    urdf_velocity = np.asarray(urdf_velocity, dtype=float)
    limit = effective_velocity_limit(max_velocity, urdf_velocity)
    speed = np.abs(np.diff(q, axis=0)) / dt[:, None]
    over = speed > limit * (1 + VELOCITY_TOLERANCE)
    over = np.vstack([np.zeros((1, len(names)), dtype=bool), over])    # frame i: i-1 -> i
    joints = tuple(JointSpeed(str(name), float(limit[j]), float(urdf_velocity[j]),
                              float(speed[:, j].max()),
                              int(np.argmax(speed[:, j])) + 1, frame_ranges(over[:, j]))
                   for j, name in enumerate(names))
    return VelocityCheck(float(max_velocity), float(1.0 / np.median(dt)), joints)


# --------------------------------------------------------------------------- fingertips

@dataclass(frozen=True)
class TipPair:
    """
    Two fingertip spheres over a trial.

    Attributes
    ----------
    first, second : str
        Robot finger names (configuration order).
    pinch : bool
        One of them is the thumb: an overlap is a pinch, intended, and never fails.
    min_distance : float
        Smallest distance between the tip centres (m).
    frame_of_min : int
    overlap_frames : tuple of (int, int)
        Frame ranges where the spheres overlap (centres closer than twice the radius).

    """

    first: str
    second: str
    pinch: bool
    min_distance: float
    frame_of_min: int
    overlap_frames: Tuple[Tuple[int, int], ...]

    @property
    def name(self) -> str:
        """Return ``'first-second'``."""
        return f'{self.first}-{self.second}'

    @property
    def overlap_count(self) -> int:
        """Return the number of overlapping frames."""
        return frame_count(self.overlap_frames)

    @property
    def passed(self) -> bool:
        """Return True for a pinch pair or a pair that never overlaps."""
        return self.pinch or not self.overlap_frames


@dataclass(frozen=True)
class TipCheck:
    """
    The fingertip-contact check (:func:`check_tips`).

    Attributes
    ----------
    radius : float
        Sphere radius (m).
    pairs : tuple of TipPair
        Every pair of fingers, configuration order.
    finger_overlap_frames, pinch_frames : int
        Frames where any finger-finger pair (resp. any thumb-finger pair) overlaps.

    """

    radius: float
    pairs: Tuple[TipPair, ...]
    finger_overlap_frames: int
    pinch_frames: int

    @property
    def passed(self) -> bool:
        """Return True when no finger-finger pair overlaps."""
        return all(p.passed for p in self.pairs)

    @property
    def failed(self) -> Tuple[str, ...]:
        """Return the names of the finger-finger pairs that overlap."""
        return tuple(p.name for p in self.pairs if not p.passed)

    @property
    def closest(self) -> Optional[TipPair]:
        """Return the pair that comes nearest; None with fewer than two fingers."""
        return min(self.pairs, key=lambda p: p.min_distance) if self.pairs else None


def check_tips(tips: np.ndarray, fingers: Sequence[str],
               radius: float = DEFAULT_TIP_RADIUS, thumb: str = THUMB) -> TipCheck:
    """
    Check the fingertip spheres for overlaps, pinches (with ``thumb``) apart.

    Parameters
    ----------
    tips : ndarray, shape (N, F, 3)
        Fingertip positions (m) per frame, in one frame of reference.
    fingers : sequence of str, length F
        Robot finger names.
    radius : float
        Sphere radius (m), >= 0.
    thumb : str
        The finger whose pairs are pinches.

    Returns
    -------
    TipCheck

    Raises
    ------
    ValueError
        For a negative or non-finite radius, or a shape that does not match ``fingers``.

    """
    radius = float(radius)
    if not (math.isfinite(radius) and radius >= 0):
        raise ValueError(f'tip radius must be a finite length >= 0 (m), got {radius!r}')
    tips = np.asarray(tips, dtype=float)
    if tips.ndim != 3 or tips.shape[1:] != (len(fingers), 3):
        raise ValueError(f'fingertips: expected shape (N, {len(fingers)}, 3) for fingers '
                         f'{list(fingers)}, got {tips.shape}')
    pairs = []
    finger_any = np.zeros(len(tips), dtype=bool)
    pinch_any = np.zeros(len(tips), dtype=bool)
    for a, b in itertools.combinations(range(len(fingers)), 2):
        d = np.linalg.norm(tips[:, a] - tips[:, b], axis=1)
        overlap = d < 2 * radius
        pinch = thumb in (fingers[a], fingers[b])
        (pinch_any if pinch else finger_any)[overlap] = True
        k = int(np.argmin(d))
        pairs.append(TipPair(str(fingers[a]), str(fingers[b]), pinch, float(d[k]), k,
                             frame_ranges(overlap)))
    return TipCheck(radius, tuple(pairs), int(finger_any.sum()), int(pinch_any.sum()))


# --------------------------------------------------------------------------- the report

@dataclass(frozen=True)
class SafetyReport:
    """
    The three checks of one trial (:func:`check_trajectory`).

    Attributes
    ----------
    robot : str
        Configuration name.
    source : str
        Where the trajectory came from (for the report's heading).
    frames : int
    duration : float
        s, last time minus first.
    limits : LimitCheck
    velocity : VelocityCheck
    tips : TipCheck
    time : tuple of float
        The frame times (s), for the report's "at frame" cells.

    """

    robot: str
    source: str
    frames: int
    duration: float
    limits: LimitCheck
    velocity: VelocityCheck
    tips: TipCheck
    time: Tuple[float, ...] = ()

    def at(self, frame: int) -> str:
        """Return ``'37 (0.74 s)'``: a frame index and, when known, its time."""
        if 0 <= frame < len(self.time):
            return f'{frame} ({self.time[frame]:.2f} s)'
        return str(frame)

    @property
    def passed(self) -> bool:
        """Return True when all three checks passed."""
        return self.limits.passed and self.velocity.passed and self.tips.passed

    def verdict(self) -> str:
        """Return the one-line verdict: ``PASS: ...`` or ``FAIL: ...`` naming what failed."""
        if self.passed:
            return (f'PASS: {self.robot}: all checks passed (limit margin '
                    f'{self.limits.margin:g} rad, velocity, tip radius {self.tips.radius:g} m)')
        parts = []
        if not self.limits.passed:
            parts.append(f'limit margin {self.limits.margin:g} rad ('
                         + ', '.join(self.limits.failed) + ')')
        if not self.velocity.passed:
            parts.append('velocity (' + ', '.join(self.velocity.failed) + ')')
        if not self.tips.passed:
            parts.append('fingertip overlap (' + ', '.join(self.tips.failed) + ')')
        return f'FAIL: {self.robot}: ' + '; '.join(parts)

    def to_dict(self) -> Dict[str, Any]:
        """Return the report as plain JSON-able data (rad, rad/s, m; frame ranges inclusive)."""
        def ranges(r):
            return [list(x) for x in r]

        def number(x):
            return x if math.isfinite(x) else None     # JSON has no inf: null = no limit

        return {
            'robot': self.robot, 'source': self.source, 'frames': self.frames,
            'duration_s': self.duration, 'passed': self.passed, 'verdict': self.verdict(),
            'limits': {
                'passed': self.limits.passed, 'margin_rad': self.limits.margin,
                'joints': [{
                    'joint': j.joint, 'mimic_of': j.master or None,
                    'lower': number(j.lower), 'upper': number(j.upper),
                    'to_lower': number(j.to_lower), 'to_upper': number(j.to_upper),
                    'near_lower': j.near_lower, 'near_upper': j.near_upper,
                    'rest_stop_lower': j.rest_stop_lower, 'rest_stop_upper': j.rest_stop_upper,
                    'failed_frames': ranges(j.failed_frames), 'passed': j.passed}
                    for j in self.limits.joints]},
            'velocity': {
                'passed': self.velocity.passed, 'max_velocity': self.velocity.max_velocity,
                'rate_hz': self.velocity.rate,
                'joints': [{
                    'joint': j.joint, 'limit': number(j.limit),
                    'urdf_limit': number(j.urdf_limit), 'max_speed': j.max_speed,
                    'frame_of_max': j.frame_of_max, 'failed_frames': ranges(j.failed_frames),
                    'passed': j.passed} for j in self.velocity.joints]},
            'tips': {
                'passed': self.tips.passed, 'radius_m': self.tips.radius,
                'finger_overlap_frames': self.tips.finger_overlap_frames,
                'pinch_frames': self.tips.pinch_frames,
                'pairs': [{
                    'pair': p.name, 'pinch': p.pinch, 'min_distance': p.min_distance,
                    'frame_of_min': p.frame_of_min, 'overlap_frames': ranges(p.overlap_frames),
                    'passed': p.passed} for p in self.tips.pairs]},
        }


class MimicTrajectory(NamedTuple):
    """
    The mimic joints' values along a trajectory (:func:`mimic_trajectory`).

    Attributes
    ----------
    names : tuple of str
        Mimic joints, URDF order.
    masters : tuple of str
        The commanded joint driving each.
    q : ndarray, shape (N, k)
        ``multiplier * q[master] + offset`` (rad; m for a prismatic joint).
    lower, upper : ndarray, shape (k,)
        The mimic joints' own URDF limits.

    """

    names: Tuple[str, ...]
    masters: Tuple[str, ...]
    q: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def mimic_trajectory(model, q: np.ndarray) -> MimicTrajectory:
    """
    Return the values and limits of a robot's mimic joints along a trajectory.

    Parameters
    ----------
    model : hand_kinematics.retargeting.robot_model.RobotModel
        The robot (mimic map, joint limits).
    q : ndarray, shape (N, n)
        Commanded (independent) joints, ``model.joint_names`` order (rad).

    Returns
    -------
    MimicTrajectory
        Empty (k = 0) for a robot without mimic joints.

    """
    q = np.asarray(q, dtype=float)
    items = list(model.mimic_joints.items())
    cols = [model.joint_names.index(master) for _, (master, _, _) in items]
    mult = np.array([m for _, (_, m, _) in items])
    off = np.array([o for _, (_, _, o) in items])
    values = q[:, cols] * mult + off if items else np.zeros((len(q), 0))
    return MimicTrajectory(
        tuple(name for name, _ in items), tuple(master for _, (master, _, _) in items),
        values, np.array([model.joint(name).lower for name, _ in items]),
        np.array([model.joint(name).upper for name, _ in items]))


def check_trajectory(robot, time: np.ndarray, q: np.ndarray, margin: float = DEFAULT_MARGIN,
                     max_velocity: float = DEFAULT_MAX_VELOCITY,
                     tip_radius: float = DEFAULT_TIP_RADIUS, source: str = '') -> SafetyReport:
    """
    Run the three checks on a robot joint trajectory.

    The limit check covers the mimic joints too (:func:`mimic_trajectory`).

    Parameters
    ----------
    robot : hand_kinematics.retargeting.config.RobotHand
        The robot (limits, velocity limits, rest posture, fingertip links).
    time : ndarray, shape (N,)
        s, strictly increasing.
    q : ndarray, shape (N, n)
        rad, ``robot.joint_names`` order.
    margin : float
        Limit margin (rad).
    max_velocity : float
        rad/s (the node's ``max_velocity``).
    tip_radius : float
        Fingertip sphere radius (m).
    source : str
        Where ``q`` came from, for the report.

    Returns
    -------
    SafetyReport

    """
    model = robot.model
    names = list(robot.joint_names)
    q = _trajectory(q, names)
    time = np.asarray(time, dtype=float).reshape(-1)
    mimic = mimic_trajectory(model, q)
    rest_mimic = mimic_trajectory(model, robot.rest[None])
    limits = check_limits(np.hstack([q, mimic.q]), names + list(mimic.names),
                          np.concatenate([model.lower, mimic.lower]),
                          np.concatenate([model.upper, mimic.upper]),
                          np.concatenate([robot.rest, rest_mimic.q[0]]), margin,
                          [''] * len(names) + list(mimic.masters))
    velocity = check_velocity(q, time, names, model.velocity, max_velocity)
    tips = np.array([robot.tips(x) for x in q])
    contacts = check_tips(tips, [f.name for f in robot.fingers], tip_radius)
    return SafetyReport(robot.config.name, source, len(q), float(time[-1] - time[0]), limits,
                        velocity, contacts, tuple(float(t) for t in time))


def _table(header: List[str], rows: List[List[str]]) -> List[str]:
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]

    def line(cells):
        return '  '.join(c.ljust(w) if i in (0, len(cells) - 1) else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    return [line(header), line(['-' * w for w in widths])] + [line(r) for r in rows]


def _num(x: float, fmt: str) -> str:
    return format(x, fmt) if math.isfinite(x) else ('inf' if x > 0 else '-inf')


def format_report(report: SafetyReport) -> str:
    """
    Return the plain-text report: a heading, one table per check and the verdict line.

    Parameters
    ----------
    report : SafetyReport
        From :func:`check_trajectory`.

    Returns
    -------
    str
        Ends with the verdict line (``PASS: ...`` or ``FAIL: ...``) and a newline.

    """
    lim, vel, tip = report.limits, report.velocity, report.tips
    out = [f'safety check: {report.robot}, {report.source}, {report.frames} frames, '
           f'{report.duration:.2f} s at {vel.rate:.4g} Hz', '']
    out.append(f'limit margins (rad; near = frames within {lim.margin:g} rad of the limit; '
               '* = rest stop: counted, fails only beyond it; "(mimic of J)": a mimic joint, '
               'driven by the commanded joint J)')
    rows = []
    for j in lim.joints:
        stop_lo = '*' if j.rest_stop_lower else ''
        stop_hi = '*' if j.rest_stop_upper else ''
        name = f'{j.joint} (mimic of {j.master})' if j.master else j.joint
        rows.append([name, _num(j.lower, '.3f'), _num(j.upper, '.3f'),
                     _num(j.to_lower, '.4f') + stop_lo, _num(j.to_upper, '.4f') + stop_hi,
                     f'{j.near_lower}{stop_lo}', f'{j.near_upper}{stop_hi}',
                     'ok' if j.passed else f'FAIL frames {ranges_text(j.failed_frames)}'])
    out += _table(['joint', 'lower', 'upper', 'to lower', 'to upper', 'near lo', 'near hi',
                   'result'], rows)
    out += ['', f'joint velocity (rad/s; limit = min(max_velocity {vel.max_velocity:g}, URDF); '
            'frame i is the step from i-1)']
    rows = [[j.joint, _num(j.urdf_limit, '.3f'), _num(j.limit, '.3f'), f'{j.max_speed:.3f}',
             report.at(j.frame_of_max),
             str(j.failed_count),
             'ok' if j.passed else f'FAIL frames {ranges_text(j.failed_frames)}']
            for j in vel.joints]
    out += _table(['joint', 'URDF', 'limit', 'max |dq/dt|', 'at frame', 'frames over',
                   'result'], rows)
    out += ['', f'fingertip spheres (radius {tip.radius:g} m, overlap below '
            f'{2000 * tip.radius:g} mm between centres; thumb pairs are pinches: counted, '
            'never fail)']
    rows = [[p.name, 'pinch' if p.pinch else 'finger', f'{1000 * p.min_distance:.1f}',
             report.at(p.frame_of_min), str(p.overlap_count),
             'ok' if not p.overlap_frames else
             (f'pinch frames {ranges_text(p.overlap_frames)}' if p.pinch else
              f'FAIL frames {ranges_text(p.overlap_frames)}')]
            for p in tip.pairs]
    out += _table(['pair', 'kind', 'min dist (mm)', 'at frame', 'overlap frames', 'result'],
                  rows)
    closest = tip.closest
    if closest is not None:
        out.append(f'closest pair: {closest.name} {1000 * closest.min_distance:.1f} mm at '
                   f'frame {report.at(closest.frame_of_min)}; frames with a finger-finger '
                   f'overlap: {tip.finger_overlap_frames}, with a pinch: {tip.pinch_frames}')
    out += ['', report.verdict()]
    return '\n'.join(out) + '\n'


__all__ = ['BEYOND_TOLERANCE', 'check_limits', 'check_tips', 'check_trajectory',
           'check_velocity', 'DEFAULT_MARGIN', 'DEFAULT_MAX_VELOCITY', 'DEFAULT_TIP_RADIUS',
           'effective_velocity_limit', 'format_report', 'frame_count', 'frame_ranges',
           'JointMargin', 'JointSpeed', 'LimitCheck', 'mimic_trajectory', 'MimicTrajectory',
           'ranges_text', 'SafetyReport', 'TipCheck', 'TipPair', 'VelocityCheck']
