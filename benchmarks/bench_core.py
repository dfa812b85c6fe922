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
Core benchmark: accuracy against the simulator's truth, paper comparisons and speed.

Run ``.venv/bin/python benchmarks/bench_core.py [--quick]``. Everything is measured against
the independent simulator's ground truth (``hand_kinematics.simulator``); unless a row says
otherwise the subject is identified from a noise-free S1 of the same simulated subject (same
seed, hand length and bone lengths), without dynamic trials.

Tables
------
a. Accuracy per condition and task: CoR error, PIP/DIP flexion error, all-joint error and the
   paper's marker error ||X - X-hat|| (RMS/max, mm and deg).
b. Paper comparisons: palm arc static vs 2-DoF (S2), thumb 4/5/6 DoF (D3, S2).
c. Speed on one core: ``HandPipeline.process`` batch and single frame, against a generic
   optimisation IK baseline (``scipy.optimize.least_squares`` on the same calibrated forward
   model). Timings are reported against the targets; the benchmark never fails on a timing.
d. Unknown subject: a simulated subject with its own bones and skin offsets and a ruler-measured
   hand length, identified by the paper's table-based method (S1) and from motion (S1, the
   protocol and ROM, ``subject.identify_subject``; closed form and refined), judged on other
   motions and seeds (``benchmarks/bench_identification.py``, which runs the full study).

"""

import argparse
import os
import sys
import time

# One BLAS/OpenMP thread: set before numpy is imported (below, hence the E402 waivers).
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
             'NUMEXPR_NUM_THREADS', 'VECLIB_MAXIMUM_THREADS'):
    os.environ[_var] = '1'

from bench_identification import unknown_subject_table  # noqa: E402
from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.kinematics.frames import bh_from_markers  # noqa: E402
from hand_kinematics.model.anthropometry import BONE_FRACTIONS  # noqa: E402
from hand_kinematics.model.names import JOINTS, landmark_index, LANDMARKS  # noqa: E402
from hand_kinematics.pipeline import HandPipeline, model_forward, RECONSTRUCTED  # noqa: E402
from hand_kinematics.simulator import DEFAULT_HAND_LENGTH, simulate  # noqa: E402
from hand_kinematics.tools import machine_description, rms_max  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

SEED = 7
HL = DEFAULT_HAND_LENGTH
NOISE = 0.0005
TASKS = ('S1', 'D1', 'D2', 'D3')
RECON_IDX = [landmark_index(m) for m in RECONSTRUCTED]
FLEX_IDX = [JOINTS.index(j) for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]
BH_IDX = [landmark_index(m) for m in ('BH0', 'BHx', 'BHy')]
TARGET_BATCH_FPS = 50_000.0
TARGET_SINGLE_US = 200.0
MARKER_GOAL_MM = 1.0


def all_bones(factor):
    """Return a ``bone_mismatch`` dict multiplying every bone length by ``factor``."""
    return {(d, b): factor for d, bones in BONE_FRACTIONS.items() for b in bones}


def same_bones(trial):
    """Return a ``bone_mismatch`` dict reproducing ``trial``'s bone lengths exactly."""
    from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
    nominal = bone_lengths_from_hand_length(trial.hand_length)
    return {(d, b): trial.bone_lengths[d][b] / nominal[d][b]
            for d, bones in BONE_FRACTIONS.items() for b in bones}


def sim(task, quick, **kw):
    """Simulate a task of the benchmark subject (shorter trials with ``quick``)."""
    if quick:
        kw.setdefault('duration', 0.5 if task in ('S1', 'S2') else 2.0)
        kw.setdefault('rate', 50.0)
    kw.setdefault('seed', SEED)
    kw.setdefault('hand_length', HL)
    return simulate(task, **kw)


def accuracy(result, trial):
    """
    Return the accuracy figures of one processed trial against its truth.

    Only the first ``len(result.q)`` frames of ``trial`` are compared.

    Returns
    -------
    tuple of float
        CoR RMS/max (mm), PIP/DIP flexion RMS/max (deg), all-joint RMS/max (deg), marker
        error RMS/max (mm).

    """
    n = len(result.q)
    cor = np.linalg.norm(result.cors - trial.cors[:n], axis=-1) * 1000.0
    dq = np.degrees(np.abs(result.q - trial.q[:n]))
    err = result.errors[:, RECON_IDX] * 1000.0
    return rms_max(cor) + rms_max(dq[:, FLEX_IDX]) + rms_max(dq) + rms_max(err)


def table_accuracy(quick):
    """Table a: accuracy per condition and task; return (text, marker RMS at 0.5 mm)."""
    conditions = [
        ('noise-free', {}, {}, False),
        ('0.5 mm noise (S1 noisy too)', {'noise': NOISE}, {'noise': NOISE}, False),
        ('0.5 mm noise, S1 noise-free', {'noise': NOISE}, {}, False),
        ('0.5 mm noise, BH cluster clean', {'noise': NOISE}, {}, 'bh_clean'),
        ('bone mismatch +5 %', {'bone_mismatch': all_bones(1.05)}, None, False),
        ('bone mismatch -5 %', {'bone_mismatch': all_bones(0.95)}, None, False),
        ('random +-5 % per bone', {'bone_mismatch': 0.05}, None, False),
        ('left hand, noise-free', {'side': 'left'}, None, False),
        ('left hand, 0.5 mm noise', {'side': 'left', 'noise': NOISE}, None, False),
    ]
    rows = []
    goal = []
    for name, trial_kw, s1_kw, special in conditions:
        if s1_kw is None:  # the same subject: same side, noise-free S1
            s1_kw = {k: v for k, v in trial_kw.items() if k not in ('noise', 'bone_mismatch')}
        side = trial_kw.get('side', 'right')
        trials = {task: sim(task, quick, **trial_kw) for task in TASKS}
        # The same subject: the S1 bones are exactly the trials' (a random mismatch is drawn
        # from the seed, and the S1 uses another seed for its pose and noise).
        s1 = sim('S1', quick, seed=SEED + 100, bone_mismatch=same_bones(trials['S1']),
                 **s1_kw)
        cal = identify(s1.markers, HL, side=side)
        pipe = HandPipeline(cal)
        for task in TASKS:
            trial = trials[task]
            markers = trial.markers
            if special == 'bh_clean':
                clean = sim(task, quick, **{k: v for k, v in trial_kw.items() if k != 'noise'})
                markers = markers.copy()
                markers[:, BH_IDX] = clean.markers[:, BH_IDX]
            figures = accuracy(pipe.process(markers), trial)
            rows.append([name, task] + list(figures))
            if name.startswith('0.5 mm noise (S1'):
                goal.append((task, figures[6]))
    text = table(['condition', 'task', 'CoR RMS', 'CoR max', 'PIP/DIP RMS', 'PIP/DIP max',
                  'q RMS', 'q max', 'X RMS', 'X max'], rows)
    text += ('\n(CoR and marker error X vs X-hat in mm; angles in deg, absolute; the S1 of '
             'each identification is simulated with another seed (pose, noise) but the same '
             'bones; "BH cluster clean": noise on every marker but BH0/BHx/BHy)')
    return text, goal


def marker_max(result, labels):
    """Return the max marker error (mm) of each label."""
    return [float(np.nanmax(result.errors[:, landmark_index(m)]) * 1000.0) for m in labels]


def table_paper(quick):
    """Table b: palm arc static vs 2-DoF on S2; thumb 4/5/6 DoF on D3 and S2."""
    s1 = sim('S1', quick, seed=SEED + 100)
    s2 = sim('S2', quick)
    d3 = sim('D3', quick)
    little = ('MCP5', 'PIP5', 'DIP5', 'Tip5')
    rows = []
    for arc in ('static', '2dof'):
        cal = identify(s1.markers, HL, palm_arc=arc)
        rows.append([f'palm arc {arc}'] + marker_max(HandPipeline(cal).process(s2.markers),
                                                     little))
    out = table(['model (S2)'] + [f'{m} max' for m in little], rows)
    out += '\n(paper: up to 65 mm at MCP5 with a static arc, sub-millimetre with the 2-DoF arc)'
    thumb = ('MCP1', 'IP1', 'Tip1')
    rows = []
    for dof in (4, 5, 6):
        cal = identify(s1.markers, HL, thumb_dof=dof)
        pipe = HandPipeline(cal)
        rows.append([f'thumb {dof} DoF'] + marker_max(pipe.process(d3.markers), thumb)
                    + marker_max(pipe.process(s2.markers), thumb))
    out += '\n\n' + table(['model', 'D3 MCP1', 'D3 IP1', 'D3 Tip1', 'S2 MCP1', 'S2 IP1',
                           'S2 Tip1'], rows)
    pron = np.degrees(np.abs(d3.q[:, JOINTS.index('thumb_ip_pron')]).max())
    pron2 = np.degrees(np.abs(s2.q[:, JOINTS.index('thumb_ip_pron')]).max())
    out += (f'\n(max marker error, mm; thumb IP pronation in the truth: up to {pron:.1f} deg '
            f'in D3, {pron2:.1f} deg in S2)')
    return out


class BaselineIK:
    """
    Generic optimisation IK: ``least_squares`` of the 26 q on the reconstructed markers.

    The residual is ``model_forward(cal, q)`` markers minus the measured markers, both in
    the real {BH} (the measured ones mapped with the inverse of ``bh_from_markers``), for the
    20 ``RECONSTRUCTED`` labels (60 residuals). Each frame is warm-started from the previous
    frame's solution. The Jacobian is by forward differences, evaluated as ONE batched
    ``model_forward`` call of 27 q vectors (the model is batch-first), which is the fair
    fast way to use it; Levenberg-Marquardt (``method='lm'``).
    """

    def __init__(self, cal, step=1e-6):
        """Set up the fit of ``cal``'s model; ``step`` is the difference step (rad)."""
        self.cal = cal
        self.step = step
        self.q = np.zeros(len(JOINTS))

    def _model(self, qs):
        return model_forward(self.cal, qs)[3][:, RECON_IDX]

    def frame(self, markers):
        """
        Fit one marker frame, shape (25, 3), in {W}.

        Returns
        -------
        q : ndarray, shape (26,)
            Fitted joint angles (rad).
        model : ndarray, shape (20, 3)
            Model markers of ``RECONSTRUCTED`` in {BH} (m).
        measured : ndarray, shape (20, 3)
            The measured markers in {BH} (m).

        """
        bh2w, ok = bh_from_markers(markers[None])
        if not ok[0]:
            nan = np.full((len(RECON_IDX), 3), np.nan)
            return np.full(len(JOINTS), np.nan), nan, nan
        rot, t = bh2w[0, :3, :3], bh2w[0, :3, 3]
        target = (markers[RECON_IDX] - t) @ rot
        present = np.isfinite(target).all(axis=1)
        eye = np.eye(len(JOINTS)) * self.step

        def fun(q):
            return (self._model(q[None])[0] - target)[present].ravel()

        def jac(q):
            m = self._model(np.vstack([q[None], q + eye]))[:, present].reshape(
                len(JOINTS) + 1, -1)
            return ((m[1:] - m[0]) / self.step).T

        sol = least_squares(fun, self.q, jac=jac, method='lm')
        self.q = sol.x
        return sol.x, self._model(sol.x[None])[0], target


def time_calls(fn, n):
    """Call ``fn(i)`` for i in range(n); return the per-call times (s)."""
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t0
    return out


def table_speed(quick):
    """Table c: speed of our batch and single-frame paths against the optimisation IK."""
    n_batch = 5_000 if quick else 20_000
    n_single = 2_000
    n_base = 60 if quick else 300
    s1 = sim('S1', False, seed=SEED + 100, duration=0.5)
    cal = identify(s1.markers, HL)
    pipe = HandPipeline(cal)
    trial = simulate('D2', duration=n_batch / 100.0, rate=100.0, noise=NOISE, seed=SEED,
                     hand_length=HL)
    markers = trial.markers[:n_batch]
    pipe.process(markers[:100])  # warm-up
    batch_times = []
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        result = pipe.process(markers)
        batch_times.append(time.perf_counter() - t0)
    batch_fps = n_batch / min(batch_times)
    single = time_calls(lambda i: pipe.process(markers[i % n_batch]), n_single)
    single_med, single_p99 = np.median(single) * 1e6, np.percentile(single, 99) * 1e6
    # Baseline over the first n_base frames (sequential by construction: warm starts).
    base = BaselineIK(cal)
    qs, errs = [], []
    t_base = np.empty(n_base)
    for i in range(n_base):
        t0 = time.perf_counter()
        q, hat, target = base.frame(markers[i])
        t_base[i] = time.perf_counter() - t0
        qs.append(q)
        errs.append(np.linalg.norm(hat - target, axis=-1))
    qs = np.array(qs)
    base_med = np.median(t_base) * 1e6
    base_fps = n_base / t_base.sum()
    ours = accuracy(result, trial)  # on all n_batch frames
    ours_head = result.errors[:n_base][:, RECON_IDX] * 1000.0
    dq_base = np.degrees(np.abs(qs - trial.q[:n_base]))
    dq_ours = np.degrees(np.abs(result.q[:n_base] - trial.q[:n_base]))
    batch_ok = 'met' if batch_fps >= TARGET_BATCH_FPS else 'NOT met'
    single_ok = 'met' if single_med <= TARGET_SINGLE_US else 'NOT met'
    rows = [
        ['ours, batch', f'{batch_fps:,.0f}', '-', '-', f'{batch_fps / base_fps:,.0f}x',
         f'>= {TARGET_BATCH_FPS:,.0f} fps: {batch_ok}'],
        ['ours, single frame', f'{1e6 / single_med:,.0f}', f'{single_med:,.1f}',
         f'{single_p99:,.1f}', f'{base_med / single_med:,.1f}x',
         f'<= {TARGET_SINGLE_US:.0f} us median: {single_ok}'],
        ['baseline IK (least_squares)', f'{base_fps:,.1f}', f'{base_med:,.1f}',
         f'{np.percentile(t_base, 99) * 1e6:,.1f}', '1x', '-'],
    ]
    out = table(['path', 'frames/s', 'median us', 'p99 us', 'speed vs baseline', 'target'],
                rows)
    out += (f'\n(batch: {n_batch} frames of D2 with 0.5 mm noise, best of '
            f'{len(batch_times)}; single: {n_single} calls on one (25, 3) frame each; '
            f'baseline: {n_base} frames, warm-started, one thread)')
    be = np.array(errs) * 1000.0
    acc = [['ours (same frames)'] + list(rms_max(ours_head)) + list(rms_max(dq_ours)),
           ['baseline IK'] + list(rms_max(be)) + list(rms_max(dq_base))]
    out += '\n\n' + table(['accuracy on the baseline frames', 'X RMS mm', 'X max mm',
                           'q RMS deg', 'q max deg'], acc)
    out += (f'\n(ours over all {n_batch} frames: X RMS {ours[6]:.3f} mm, max {ours[7]:.3f} mm; '
            'the baseline minimises X - X-hat directly, warm-started with few iterations, so '
            'fully converged it would bound the marker error of the model from below; a lower '
            'marker error is not a sign of better joint angles)')
    return out


def main(argv=None):
    """Run the benchmark and print the tables; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='fewer and shorter trials (about 30 s)')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    print('hand_kinematics core benchmark' + (' (quick)' if args.quick else ''))
    print('machine:', machine_description(), '(benchmark uses 1 thread)')
    print(f'subject: simulated right hand, HL {HL * 1000:.1f} mm, seed {SEED}; '
          f'{len(LANDMARKS)} markers, {len(JOINTS)} DoF\n')
    print('a. Accuracy against the simulator truth')
    text, goal = table_accuracy(args.quick)
    print(text)
    worst = max(v for _, v in goal)
    print(f'goal: marker RMS < {MARKER_GOAL_MM:.1f} mm at 0.5 mm noise -> '
          + ', '.join(f'{t} {v:.3f} mm' for t, v in goal)
          + (': met' if worst < MARKER_GOAL_MM else ': NOT met'))
    print('\nb. Paper comparisons (simulated data)')
    print(table_paper(args.quick))
    print('\nc. Speed on one core')
    print(table_speed(args.quick))
    print('\nd. Unknown subject: table-based (paper) vs identification from motion')
    print(unknown_subject_table(args.quick))
    print(f'\n(total benchmark time {time.perf_counter() - t0:.1f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
