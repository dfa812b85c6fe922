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
The calibration protocol: which motions a lab records, and checks that a recording covers it.

Units: radians and metres (degrees only in messages). The protocol (docs/protocol.md) is a
still reference posture S1 and four short motions, each of which separates parameters that a
grasp moves together:

- ``MCP``: each finger flexes at the MCP with straight IPs (MCP centres, proximal phalanges,
  MCP and PIP skin offsets);
- ``CURL``: each finger curls its PIP and DIP with the MCP still (middle and distal
  phalanges, PIP and DIP offsets);
- ``SPREAD``: the fingers spread and close (ab/adduction: where each MCP centre sits across
  the finger);
- ``THUMB``: thumb opposition and circumduction (the thumb's CMC centre, metacarpal and
  phalanges), with the palm cupping (ring and little CMC).

Coverage is judged on the closed-form joint angles of the recording: a requirement is a
number of frames in which some joints are past a flexion while others stay still.
"""

from dataclasses import dataclass
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index
import numpy as np

_DEG = np.pi / 180.0
#: Frames a requirement needs (about 0.3 s at 100 Hz).
MIN_FRAMES = 30


@dataclass(frozen=True)
class Requirement:
    """
    One thing a recording must show.

    Attributes
    ----------
    task : str
        The protocol task that provides it (``PROTOCOL_TASKS``).
    digit : str
        The digit it concerns.
    description : str
        What the subject does, for messages.
    moving : tuple of (str, float)
        Joints that must be past these angles (rad; the sign gives the side: a negative
        bound means below it, for ab/adduction ranges use ``span``).
    still : tuple of (str, float)
        Joints that must stay within +- these angles (rad) in the same frames.
    span : tuple of (str, float)
        Joints whose range over the whole recording must reach this (rad).

    """

    task: str
    digit: str
    description: str
    moving: Tuple[Tuple[str, float], ...] = ()
    still: Tuple[Tuple[str, float], ...] = ()
    span: Tuple[Tuple[str, float], ...] = ()

    def frames(self, q: np.ndarray) -> int:
        """Return how many frames of q (N, 26) satisfy ``moving`` and ``still``."""
        if not self.moving and not self.still:
            return len(q)
        ok = np.ones(len(q), dtype=bool)
        with np.errstate(invalid='ignore'):
            for name, bound in self.moving:
                ok &= q[:, JOINTS.index(name)] > bound
            for name, bound in self.still:
                ok &= np.abs(q[:, JOINTS.index(name)]) < bound
        return int(ok.sum())

    def spans(self, q: np.ndarray) -> Dict[str, float]:
        """Return the range (rad) of each ``span`` joint over q (N, 26)."""
        out = {}
        for name, _ in self.span:
            v = q[:, JOINTS.index(name)]
            v = v[np.isfinite(v)]
            out[name] = float(np.ptp(v)) if len(v) else 0.0
        return out

    def met(self, q: np.ndarray) -> bool:
        """Whether q (N, 26) covers this requirement."""
        spans = self.spans(q)
        return (self.frames(q) >= MIN_FRAMES
                and all(spans[n] >= bound for n, bound in self.span))


def _requirements():
    out = []
    for d in ('index', 'middle', 'ring', 'little'):
        out.append(Requirement(
            'MCP', d, f'{d} flexes at the MCP past 40 deg with the PIP and DIP straight',
            moving=((f'{d}_mcp_flex', 40 * _DEG),),
            still=((f'{d}_pip_flex', 15 * _DEG), (f'{d}_dip_flex', 15 * _DEG))))
        out.append(Requirement(
            'CURL', d, f'{d} curls the PIP past 45 deg with the MCP still',
            moving=((f'{d}_pip_flex', 45 * _DEG), (f'{d}_dip_flex', 20 * _DEG)),
            still=((f'{d}_mcp_flex', 15 * _DEG),)))
    for d in ('index', 'ring', 'little'):
        out.append(Requirement('SPREAD', d, f'{d} spreads and closes through 15 deg',
                               span=((f'{d}_mcp_abd', 15 * _DEG),)))
    out.append(Requirement(
        'THUMB', 'thumb', 'the thumb circumducts and opposes (CMC, MCP and IP through 20 deg)',
        span=(('thumb_cmc_abd', 20 * _DEG), ('thumb_cmc_flex', 20 * _DEG),
              ('thumb_mcp_flex', 20 * _DEG), ('thumb_ip_flex', 20 * _DEG))))
    return tuple(out)


#: Everything the protocol asks for.
REQUIREMENTS = _requirements()
#: The protocol's dynamic tasks, in recording order.
PROTOCOL_TASKS = ('MCP', 'CURL', 'SPREAD', 'THUMB')


@dataclass(frozen=True)
class Coverage:
    """
    What a recording covers of the protocol.

    Attributes
    ----------
    met : tuple of Requirement
    missing : tuple of Requirement

    """

    met: Tuple[Requirement, ...]
    missing: Tuple[Requirement, ...]

    @property
    def complete(self) -> bool:
        """Whether every requirement is met."""
        return not self.missing

    def missing_tasks(self) -> Tuple[str, ...]:
        """Return the protocol tasks that would supply what is missing, in protocol order."""
        tasks = {r.task for r in self.missing}
        return tuple(t for t in PROTOCOL_TASKS if t in tasks)

    def summary(self) -> str:
        """Return a one-paragraph account for people."""
        if self.complete:
            return f'the recording covers the calibration protocol ({len(self.met)} checks)'
        return ('the recording does not cover the calibration protocol: missing '
                + '; '.join(r.description for r in self.missing)
                + ' (record task(s) ' + ', '.join(self.missing_tasks()) + ')')


def coverage(q: np.ndarray) -> Coverage:
    """
    Judge which protocol requirements joint angles q (N, 26) (rad) cover.

    Parameters
    ----------
    q : ndarray, shape (N, 26)
        Closed-form joint angles of the dynamic trials (NaN where a digit is invalid).

    """
    q = np.asarray(q, dtype=float).reshape(-1, len(JOINTS))
    met = tuple(r for r in REQUIREMENTS if r.met(q))
    return Coverage(met, tuple(r for r in REQUIREMENTS if r not in met))


#: Total joint motion below which a set of dynamic trials is "too little motion" (rad).
MIN_MOTION = 10 * _DEG
#: Fewest valid dynamic frames.
MIN_DYNAMIC_FRAMES = 100


def motion_amount(q: np.ndarray) -> float:
    """
    Return the largest range (rad) any flexion joint covers in q (N, 26).

    The range is between the 5th and 95th percentiles, so that noise on a still hand (a few
    degrees on the short distal segments, occasionally more) does not count as motion.
    """
    flex = [j for j, n in enumerate(JOINTS) if n.endswith('_flex')]
    ranges = []
    for j in flex:
        v = q[:, j]
        v = v[np.isfinite(v)]
        ranges.append(float(np.subtract(*np.percentile(v, [95, 5]))) if len(v) else 0.0)
    return float(max(ranges)) if ranges else 0.0


# ------------------------------------------------------------------- trial consistency

#: A marker whose median closed-form error over a trial, with the reference's table-based
#: model, exceeds this (m) does not fit its digit (labels swapped between digits, a marker
#: on the wrong segment). The table model of a real subject errs by a few mm, so the bar is
#: high; ``MAX_MEDIAN_RESIDUAL`` checks again after the bundle adjustment.
MAX_MEDIAN_MARKER_ERROR = 0.015
#: After the bundle adjustment, a marker whose median residual over a trial exceeds this (m)
#: does not fit its digit.
MAX_MEDIAN_RESIDUAL = 0.004
#: The palm markers fit their reference template to within this RMS (m) on the same hand.
MAX_PALM_MISFIT = 0.004
#: A digit valid in less than this fraction of a trial's frames is reported as occluded.
MIN_VALID_FRACTION = 0.8


def quiet_nanmedian(values: np.ndarray, axis: int = 0) -> np.ndarray:
    """Return ``np.nanmedian`` without its warning for all-NaN slices (they give NaN)."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        return np.nanmedian(values, axis=axis)


def mirrored_fingers(X: np.ndarray) -> np.ndarray:
    """
    Count, per frame, the fingers whose tip marker lies dorsal of its MCP-DIP marker line.

    Joint markers sit on the back of the finger and the tip marker on the skeletal end
    point, so a tip lies volar of that line in any posture of the same hand; the other hand
    (a mirror image) puts every tip on the dorsal side.

    Parameters
    ----------
    X : ndarray, shape (N, 25, 3)
        Markers in right-hand-normalised {BH} of the side the trial is processed as.

    Returns
    -------
    ndarray of int, shape (N,)
        0 ... 4 (NaN markers count as not dorsal).

    """
    count = np.zeros(len(X), dtype=int)
    for k in (2, 3, 4, 5):
        mcp, dip, tip = (X[:, landmark_index(f'{j}{k}')] for j in ('MCP', 'DIP', 'Tip'))
        axis = dip - mcp
        axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
        off = tip - mcp
        off = off - (off * axis).sum(axis=-1, keepdims=True) * axis
        with np.errstate(invalid='ignore'):
            count += np.nan_to_num(off[:, 2]) > 0.0     # volar is -z in normalised {BH}
    return count


class HandProblem(NamedTuple):
    """
    Why a trial is not of the reference's hand (:func:`hand_problem`).

    Attributes
    ----------
    kind : str
        ``'other hand'`` (the trial is of the other hand) or ``'palm'`` (its palm markers do
        not match the reference's: another subject, moved markers or swapped palm labels).
    message : str
        The one-line explanation, naming the trial.

    """

    kind: str
    message: str


def hand_problem(name: str, markers: np.ndarray, result, template: np.ndarray,
                 side: str) -> Optional[HandProblem]:
    """
    Check that a trial is of the reference's hand: the same side and the same palm.

    Parameters
    ----------
    name : str
        The trial's name, for messages.
    markers : ndarray, shape (N, 25, 3)
        The trial (m) in {W}.
    result : HandResult
        Its result with the reference calibration (``bh_valid``, ``bh2w`` are used).
    template : ndarray, shape (5, 3)
        The reference's palm template (``Calibration.palm_template``).
    side : str
        The reference's side.

    Returns
    -------
    HandProblem or None
        None when the trial is of that hand (or has no valid {BH} to judge by).

    """
    from hand_kinematics.kinematics.frames import SIDE_REFLECTION
    from hand_kinematics.pipeline import to_bh
    ok = result.bh_valid
    if not ok.any():
        return None
    other = 'left' if side == 'right' else 'right'
    with np.errstate(invalid='ignore'):
        mirrored = mirrored_fingers(to_bh(markers[ok], result.bh2w[ok], side))
    if np.median(mirrored) >= 3:
        return HandProblem('other hand', (
            f'{name}: this trial is of a {other} hand (its fingertips lie on the back of the '
            f'fingers for a {side} hand); record it with the same hand as the reference'))
    # The palm markers in {BH}: the same hand matches the template; the other hand (whose
    # {BH} is mirrored through the palm plane) matches the template mirrored.
    palm = [landmark_index(n) for n in ('BH0', 'BHx', 'BHy', 'MCP2', 'MCP3')]
    bh2w = result.bh2w[ok]
    local = np.einsum('nji,nkj->nki', bh2w[:, :3, :3], markers[ok][:, palm] - bh2w[:, None, :3, 3])
    with np.errstate(invalid='ignore'):
        misfit = quiet_nanmedian(np.linalg.norm(local - template, axis=-1), axis=0)
        mirrored = template @ SIDE_REFLECTION['left']
        misfit_mirror = quiet_nanmedian(np.linalg.norm(local - mirrored, axis=-1), axis=0)
    if np.nanmax(misfit[3:]) > MAX_PALM_MISFIT:
        if np.nanmax(misfit_mirror[3:]) < MAX_PALM_MISFIT:
            return HandProblem('other hand', (
                f'{name}: this trial is of a {other} hand (its palm is the mirror image of the '
                f'{side} reference); record it with the same hand'))
        worst = ('MCP2', 'MCP3')[int(np.nanargmax(misfit[3:]))]
        return HandProblem('palm', (
            f'{name}: the palm markers do not match the reference (marker {worst} is '
            f'{np.nanmax(misfit[3:]) * 1e3:.1f} mm from its reference place in {{BH}}): '
            'another subject, moved markers or swapped palm labels'))
    return None


def trial_problems(name: str, markers: np.ndarray, result, template: np.ndarray,
                   side: str, pipeline=None) -> Tuple[List[str], List[str]]:
    """
    Check one dynamic trial against the reference, from its closed-form result.

    Parameters
    ----------
    name : str
        The trial's name, for messages.
    markers : ndarray, shape (N, 25, 3)
        The trial (m) in {W}.
    result : HandResult
        Its closed-form result with the reference calibration.
    template : ndarray, shape (5, 3)
        The reference's palm template (``Calibration.palm_template``).
    side : str
        The reference's side.
    pipeline : HandPipeline, optional
        The pipeline that made ``result``; with it, labels suspected to be swapped between
        two digits are tried swapped back, to name the pair.

    Returns
    -------
    errors : list of str
        Problems that refuse identification (other hand, swapped labels, no valid frame).
    warnings : list of str
        Problems identification works around (occluded stretches, dropped frames).

    """
    errors, warnings = [], []
    ok = result.bh_valid
    if not ok.any():
        return [f'{name}: the BH cluster (BH0, BHx, BHy) is missing or degenerate in every '
                'frame'], []
    if ok.mean() < MIN_VALID_FRACTION:
        warnings.append(f'{name}: the BH cluster is missing or degenerate in '
                        f'{(~ok).sum()} of {len(ok)} frames; those frames are not used')
    problem = hand_problem(name, markers, result, template, side)
    if problem is not None:
        errors.append(problem.message)
        return errors, warnings
    for c, digit in enumerate(DIGITS):
        valid = result.digit_valid[:, c]
        if not valid.any():
            errors.append(f'{name}: the {digit} has a marker missing in every frame')
            continue
        if valid.mean() < MIN_VALID_FRACTION:
            warnings.append(f'{name}: the {digit} is occluded (a marker missing) in '
                            f'{(~valid).sum()} of {len(valid)} frames; those frames are '
                            'not used for it')
    with np.errstate(invalid='ignore'):
        median = quiet_nanmedian(result.errors, axis=0)
    misfit = misfitting_markers(name, median, MAX_MEDIAN_MARKER_ERROR)
    if misfit:
        if pipeline is not None:
            misfit += swapped_pair(markers, median, pipeline)
        errors.append(misfit)
    return errors, warnings


#: The landmark kinds a label swap between two digits can exchange.
_SWAPPABLE = {0: ('MCP', 'IP', 'Tip'), 1: ('MCP', 'PIP', 'DIP', 'Tip')}


def _landmark(kind: str, digit: int) -> str:
    return f'{kind}{digit + 1}'


def swapped_pair(markers: np.ndarray, median: np.ndarray, pipeline) -> str:
    """
    Return ``' (X and Y look swapped)'`` if exchanging two labels makes a trial fit.

    The digits with misfitting markers are tried in pairs: for each kind of marker both
    carry (MCP, PIP, ...), the two columns are exchanged and the trial processed again; the
    exchange that brings every marker of both digits under ``MAX_MEDIAN_MARKER_ERROR`` is
    named. Empty when none does.
    """
    from hand_kinematics.model.names import LANDMARKS
    bad = sorted({_digit_of(LANDMARKS[i]) for i in np.flatnonzero(
        np.nan_to_num(median) > MAX_MEDIAN_MARKER_ERROR)})
    for a_i, a in enumerate(bad):
        for b in bad[a_i + 1:]:
            kinds = set(_SWAPPABLE[min(a, 1)]) & set(_SWAPPABLE[min(b, 1)])
            for kind in sorted(kinds):
                ia = landmark_index(_landmark(kind, a))
                ib = landmark_index(_landmark(kind, b))
                trial = markers.copy()
                trial[:, [ia, ib]] = trial[:, [ib, ia]]
                with np.errstate(invalid='ignore'):
                    med = quiet_nanmedian(pipeline.process(trial).errors, axis=0)
                involved = [i for i in range(len(LANDMARKS))
                            if np.isfinite(med[i]) and _digit_of(LANDMARKS[i]) in (a, b)
                            and not LANDMARKS[i].startswith(('BH', 'BT'))]
                if involved and np.nanmax(med[involved]) < MAX_MEDIAN_MARKER_ERROR:
                    return f' ({LANDMARKS[ia]} and {LANDMARKS[ib]} look swapped)'
    return ''


def misfitting_markers(name: str, median: np.ndarray, limit: float) -> str:
    """
    Return the message for markers whose median error over a trial exceeds ``limit``.

    Parameters
    ----------
    name : str
        The trial's name.
    median : ndarray, shape (25,)
        Median marker error (m) per landmark over the trial (NaN where not modelled).
    limit : float
        Largest acceptable median (m).

    Returns
    -------
    str
        Empty when every marker fits.

    """
    from hand_kinematics.model.names import LANDMARKS
    bad = [(LANDMARKS[i], median[i]) for i in np.flatnonzero(np.nan_to_num(median) > limit)]
    if not bad:
        return ''
    digits = sorted({DIGITS[_digit_of(lm)] for lm, _ in bad}, key=DIGITS.index)
    hint = ('markers swapped between the ' + ' and '.join(digits)
            if len(digits) > 1 else f'a mislabelled or moved marker on the {digits[0]}')
    return (f'{name}: markers do not fit their digit: '
            + ', '.join(f'{lm} (median error {e * 1e3:.1f} mm)' for lm, e in bad)
            + f'; {hint}? Check the labels of this trial')


def _digit_of(landmark: str) -> int:
    """Return the DIGITS index a chain landmark belongs to (its trailing digit number)."""
    if landmark.startswith('BT'):
        return 0
    return int(landmark[-1]) - 1


def check_trials(names: Sequence[str], trials: Sequence[np.ndarray], results,
                 template: np.ndarray, side: str,
                 pipeline=None) -> Tuple[List[str], List[str]]:
    """Run ``trial_problems`` on every trial; return all errors and warnings."""
    errors, warnings = [], []
    for name, markers, result in zip(names, trials, results):
        e, w = trial_problems(name, markers, result, template, side, pipeline)
        errors += e
        warnings += w
    return errors, warnings
