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
Identification benchmark: an unknown subject, identified from motion, judged on other trials.

Run ``.venv/bin/python benchmarks/bench_identification.py [--quick]``. Everything is measured
against the independent simulator's truth (``hand_kinematics.simulator``). Each simulated
subject (``random_subject``: its own bone lengths, skin offsets and, in D, oblique joint
axes; hand length drawn per seed) is identified from about 80 s of 100 Hz data: the reference
S1 (2 s), the four protocol tasks MCP, CURL, SPREAD, THUMB and one ROM trial (default
durations), with the hand length measured by a ruler (truth + a seeded uniform error within
+-3 mm). It is judged on trials never used for identification: other motions AND other seeds
(a grasp sequence D2+D3 and another ROM trial, 46 s).

Methods side by side: the paper's table-based identification (``identification.identify``
on S1 and the given hand length, closed form), and the identification from motion
(``subject.identify_subject``) processed by the closed form (``refine_steps=0``) and with the
per-frame refinement (``refine_steps=refinement.DEFAULT_ITERATIONS``).

Conditions (seeds 1, 2, 3 x right and left hand; ``--quick``: seed 1 right, seed 2 left)
---------------------------------------------------------------------------------------------
A. unknown bones (bone_sd 0.06) and offsets (offset_sd 2 mm), 0.3 mm marker noise on the
   identification and the judging trials.
B. the same subjects, no noise.
C. table bones and default offsets (the truth is what the paper assumes), 0.3 mm noise; the
   table-based identification is given the exact hand length and the true offsets (the
   paper's best case), the motion one the exact hand length.
D. oblique joint axes, unknown bones and offsets, no noise.
E. noise floor: the calibration of B (noise-free identification data of the same subject),
   judged on A's noisy trials: what the noise alone costs.
F. the refinement against a converged least-squares IK of the same unknowns on the same
   model (``scipy.optimize.least_squares``, 'lm', cold start from each frame's closed form):
   joint angles against the truth, cost, and speed, side by side on one thread.
G. identification time: ``identify_subject`` on two minutes of 100 Hz trials.

The CoR error is over all 15 CoRs, PIP/DIP over the 8 finger PIP/DIP flexions; the marker
error is the paper's ||X - X-hat|| of the 20 reconstructed markers (with refinement a FITTED
residual, small by construction) and, as a check, X-hat against the noise-free markers. RMS
columns are the mean over runs (seed x hand), "worst" the worst run's RMS, max the largest
error of all runs. Timings are reported against their targets; the benchmark never fails on a
timing, and exits 0.
"""

import argparse
import os
import sys
import time

# One BLAS/OpenMP thread: set before numpy is imported (below, hence the E402 waivers).
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
             'NUMEXPR_NUM_THREADS', 'VECLIB_MAXIMUM_THREADS'):
    os.environ[_var] = '1'

from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.kinematics.frames import SIDE_REFLECTION  # noqa: E402
from hand_kinematics.kinematics.hand_model import HandModel  # noqa: E402
from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index  # noqa: E402
from hand_kinematics.pipeline import HandPipeline, RECONSTRUCTED, to_bh  # noqa: E402
from hand_kinematics.refinement import (  # noqa: E402
    cluster_template, DEFAULT_ITERATIONS, geometries_from_calibration)
from hand_kinematics.simulator import (  # noqa: E402
    DEFAULT_DURATIONS, PROTOCOL_TASKS, random_subject, simulate, simulate_sequence)
from hand_kinematics.subject import identify_subject  # noqa: E402
from hand_kinematics.tools import machine_description, rms_max  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

SEEDS = (1, 2, 3)
HANDS = ('right', 'left')
QUICK_RUNS = ((1, 'right'), (2, 'left'))
NOISE = 0.0003
RULER_ERROR = 0.003
BONE_SD = 0.06
OFFSET_SD = 0.002
#: Hand length of the subject of each seed: uniform in this range (m), seeded.
HAND_LENGTHS = (0.170, 0.200)
#: Identification data: the reference, the protocol and one ROM trial (default durations).
IDENT_TASKS = ('S1',) + PROTOCOL_TASKS + ('ROM',)
#: Judging trials (other motions, other seeds).
JUDGE_TRIALS = (('D2', 'D3'), ('ROM',))
#: Seed offsets of the trials of one run (``trial_seed``).
IDENT_SEED, JUDGE_SEED, EXTRA_SEED = 0, 50, 60
G_SECONDS = 120.0
TARGET_IDENT_SECONDS = 30.0
TARGET_SPEEDUP = 20.0
TARGET_ACCURACY_RATIO = 1.10

RECON_IDX = [landmark_index(m) for m in RECONSTRUCTED]
FLEX_IDX = [JOINTS.index(j) for j in JOINTS if j.endswith(('_pip_flex', '_dip_flex'))]

TABLE = 'table-based (paper)'
MOTION_CF = 'motion, closed form'
MOTION_REF = f'motion, refined ({DEFAULT_ITERATIONS})'

#: Metrics of a judged run: key -> (column label, unit).
METRICS = {'cor': ('CoR', 'mm'), 'flex': ('PIP/DIP', 'deg'), 'q': ('q', 'deg'),
           'x': ('X', 'mm'), 'xt': ('X-hat vs true', 'mm')}

#: Per condition: title, targets {metric: RMS limit} and the rows they are judged on.
CONDITIONS = {
    'A': ('unknown bones and offsets, 0.3 mm noise',
          {'cor': 1.0, 'flex': 1.5, 'x': 0.7}),
    'B': ('unknown bones and offsets, no noise', {'cor': 0.2}),
    'C': ('table bones, default offsets, 0.3 mm noise ("no worse than today")',
          {'cor': 0.55}),
    'D': ('oblique joint axes, unknown bones and offsets, no noise',
          {'cor': 1.5, 'flex': 2.0}),
    'E': ('noise floor: calibration from noise-free data, judged on the noisy trials of A',
          {}),
}


def hand_length(seed):
    """Return the true hand length (m) of the subject of ``seed``."""
    return float(np.random.default_rng([seed, 11]).uniform(*HAND_LENGTHS))


def ruler(seed, side):
    """Return the hand length error (m) of a ruler measurement of one run, uniform +-3 mm."""
    rng = np.random.default_rng([seed, HANDS.index(side), 12])
    return float(rng.uniform(-RULER_ERROR, RULER_ERROR))


def trial_seed(seed, side, k):
    """Return the simulation seed of trial ``k`` of the run (seed, side)."""
    return 1000 * seed + 100 * HANDS.index(side) + k


class Trials:
    """The identification trials and the judging trials (noisy and noise-free) of one run."""

    def __init__(self, subject, seed, side, noise):
        """Simulate every trial of the run (seed, side) of ``subject`` with ``noise`` (m)."""
        def sim(task, k, noise):
            kw = {'side': side, 'noise': noise, 'seed': trial_seed(seed, side, k),
                  'subject': subject}
            if len(task) > 1:
                return simulate_sequence(task, **kw)
            return simulate(task[0], **kw)
        self.ident = {task: sim((task,), IDENT_SEED + k, noise)
                      for k, task in enumerate(IDENT_TASKS)}
        self.judge = [sim(t, JUDGE_SEED + k, noise) for k, t in enumerate(JUDGE_TRIALS)]
        self.clean = (self.judge if noise == 0.0 else
                      [sim(t, JUDGE_SEED + k, 0.0) for k, t in enumerate(JUDGE_TRIALS)])

    @property
    def reference(self):
        """Return the S1 markers."""
        return self.ident['S1'].markers

    @property
    def dynamic(self):
        """Return the dynamic identification trials' markers and names."""
        names = [t for t in IDENT_TASKS if t != 'S1']
        return [self.ident[t].markers for t in names], names


def identify_motion(trials, hl, side, log):
    """
    Identify from motion; return (calibration or None, seconds, warnings).

    An identification error is reported (``log``) and gives None: a core problem, not a
    reason to stop the benchmark.
    """
    dynamic, names = trials.dynamic
    t0 = time.perf_counter()
    try:
        result = identify_subject(trials.reference, dynamic, hl, side=side, names=names)
    except Exception as exc:  # noqa: B902 (reported; the benchmark goes on)
        log.append(f'identify_subject FAILED: {type(exc).__name__}: {exc}')
        return None, time.perf_counter() - t0, ()
    return result.calibration, time.perf_counter() - t0, tuple(result.warnings)


def judge(cal, steps, trials):
    """
    Return the figures of a calibration on judging trials.

    ``trials`` is a ``Trials`` (its judging trials) or a list of (trial, noise-free trial).

    Returns
    -------
    dict
        ``{metric: (RMS, max)}`` over both judging trials (``METRICS``), and ``'missing'``:
        the fraction of non-finite joint angles. All NaN for a failed identification.

    """
    if cal is None:
        out = {k: (float('nan'), float('nan')) for k in METRICS}
        out['missing'] = 1.0
        return out
    pipe = HandPipeline(cal, refine_steps=steps)
    parts = {k: [] for k in METRICS}
    missing, total = 0, 0
    pairs = list(zip(trials.judge, trials.clean)) if isinstance(trials, Trials) else trials
    for trial, clean in pairs:
        r = pipe.process(trial.markers)
        parts['cor'].append((np.linalg.norm(r.cors - trial.cors, axis=-1) * 1000.0).ravel())
        dq = np.degrees(np.abs(r.q - trial.q))
        parts['flex'].append(dq[:, FLEX_IDX].ravel())
        parts['q'].append(dq.ravel())
        parts['x'].append((r.errors[:, RECON_IDX] * 1000.0).ravel())
        parts['xt'].append((np.linalg.norm(r.markers_hat[:, RECON_IDX]
                                           - clean.markers[:, RECON_IDX], axis=-1)
                            * 1000.0).ravel())
        missing += int((~np.isfinite(r.q)).sum())
        total += r.q.size
    out = {k: rms_max(np.concatenate(v)) for k, v in parts.items()}
    out['missing'] = missing / max(total, 1)
    return out


def run_subject(seed, side):
    """
    Run conditions A-E for one seed and hand.

    Returns
    -------
    figures : dict
        ``{condition: {row: judge figures}}``.
    info : dict
        Hand lengths, identification seconds and warnings, log lines, and (for F) the
        calibration of A and its noisy trials.

    """
    hl = hand_length(seed)
    given = hl + ruler(seed, side)
    log = []
    info = {'hl': hl, 'given': given, 'seconds': {}, 'warnings': {}, 'log': log}
    figures = {}
    # A, B, E: unknown bones and offsets.
    subject = random_subject(seed, hl, bone_sd=BONE_SD, offset_sd=OFFSET_SD)
    noisy = Trials(subject, seed, side, NOISE)
    clean = Trials(subject, seed, side, 0.0)
    cal_a, sec, warn = identify_motion(noisy, given, side, log)
    info['seconds']['A'] = sec
    info['warnings']['A'] = warn
    cal_b, sec, warn = identify_motion(clean, given, side, log)
    info['seconds']['B'] = sec
    info['warnings']['B'] = warn
    info['A'] = (cal_a, noisy)
    figures['A'] = {
        TABLE: judge(identify(noisy.reference, given, side=side), 0, noisy),
        MOTION_CF: judge(cal_a, 0, noisy),
        MOTION_REF: judge(cal_a, DEFAULT_ITERATIONS, noisy)}
    figures['B'] = {
        TABLE: judge(identify(clean.reference, given, side=side), 0, clean),
        MOTION_CF: judge(cal_b, 0, clean),
        MOTION_REF: judge(cal_b, DEFAULT_ITERATIONS, clean)}
    figures['E'] = {
        'noise-free calibration, closed form': judge(cal_b, 0, noisy),
        f'noise-free calibration, refined ({DEFAULT_ITERATIONS})':
            judge(cal_b, DEFAULT_ITERATIONS, noisy)}
    # C: the paper's assumptions hold (table bones of the true hand length, default offsets).
    subject = random_subject(seed, hl, bone_sd=0.0, offset_sd=0.0)
    noisy = Trials(subject, seed, side, NOISE)
    cal_c, sec, warn = identify_motion(noisy, hl, side, log)
    info['seconds']['C'] = sec
    info['warnings']['C'] = warn
    figures['C'] = {
        'table-based, true offsets': judge(
            identify(noisy.reference, hl, side=side, offsets=dict(subject.offsets)), 0, noisy),
        MOTION_CF: judge(cal_c, 0, noisy),
        MOTION_REF: judge(cal_c, DEFAULT_ITERATIONS, noisy)}
    # D: oblique axes.
    subject = random_subject(seed, hl, bone_sd=BONE_SD, offset_sd=OFFSET_SD, oblique=True)
    clean = Trials(subject, seed, side, 0.0)
    cal_d, sec, warn = identify_motion(clean, given, side, log)
    info['seconds']['D'] = sec
    info['warnings']['D'] = warn
    figures['D'] = {
        TABLE: judge(identify(clean.reference, given, side=side), 0, clean),
        MOTION_CF: judge(cal_d, 0, clean),
        MOTION_REF: judge(cal_d, DEFAULT_ITERATIONS, clean)}
    return figures, info


def label(seed, side):
    """Return a short run label, e.g. ``'s1 R'``."""
    return f's{seed} {side[0].upper()}'


def aggregate(runs, cond, row):
    """
    Return ``{metric: (mean RMS, worst RMS, worst run label, max)}`` of a row over runs.

    ``runs`` is ``[(seed, side, figures)]``; NaN RMS values (failed runs) count as worst.
    """
    out = {}
    for k in METRICS:
        rms = np.array([f[cond][row][k][0] for _, _, f in runs])
        mx = np.array([f[cond][row][k][1] for _, _, f in runs])
        bad = np.where(np.isfinite(rms), rms, np.inf)
        w = int(np.argmax(bad))
        out[k] = (float(np.mean(rms)), float(rms[w]), label(*runs[w][:2]),
                  float(np.max(mx)))
    out['missing'] = max(f[cond][row]['missing'] for _, _, f in runs)
    return out


def condition_table(runs, cond):
    """Return the text of one condition: the table and the target lines."""
    rows_text = []
    rows = list(runs[0][2][cond])
    agg = {row: aggregate(runs, cond, row) for row in rows}
    for row in rows:
        a = agg[row]
        cells = [row]
        for k in ('cor', 'flex', 'x'):
            cells += [a[k][0], f'{a[k][1]:.3f} ({a[k][2]})', a[k][3]]
        rows_text.append(cells + [a['q'][0], a['xt'][0]])
    out = table(['method', 'CoR RMS', 'worst', 'max', 'PIP/DIP RMS', 'worst', 'max',
                 'X RMS', 'worst', 'max', 'q RMS', 'X-hat vs true'], rows_text)
    for row in rows:
        if agg[row]['missing'] > 0:
            out += (f'\nNOTE {row}: {agg[row]["missing"] * 100:.2f} % of the joint angles are '
                    'not finite (invalid frames or a failed identification)')
    for k, limit in CONDITIONS[cond][1].items():
        name, unit = METRICS[k]
        parts = []
        for row in rows:
            mean, worst = agg[row][k][0], agg[row][k][1]
            ok = 'met' if mean <= limit else 'NOT met'
            wok = 'met' if worst <= limit else 'NOT met'
            parts.append(f'{row} {mean:.3f} {ok} (worst {worst:.3f} {wok})')
        out += f'\ntarget {name} RMS <= {limit:g} {unit}: ' + '; '.join(parts)
    return out, agg


def warnings_text(infos, cond):
    """Return the distinct identification warnings of a condition, with the runs."""
    seen = {}
    for (seed, side), info in infos:
        for w in info['warnings'].get(cond, ()):
            seen.setdefault(w, []).append(label(seed, side))
    if not seen:
        return 'identification warnings: none'
    return 'identification warnings:\n' + '\n'.join(
        f'  [{", ".join(v)}] {w}' for w, v in seen.items())


# --------------------------------------------------------------------------- F: baseline IK

class LeastSquaresIK:
    """
    A converged generic IK through the calibrated model: ``least_squares`` per frame.

    The unknowns of a frame are the same as the refinement's: the rotation vector and
    translation of a rigid {BH} correction E (6) and the raw D-H angles of every row the
    model variant does not lock. The residual is ``E . X-hat(theta) - X`` of every observed
    modelled marker (the BH cluster and the digits' markers, ``HandModel.evaluate``) in the
    closed form's normalised {BH}, i.e. the same objective as ``refinement.fit_frames``, which
    this class does not use. Each frame starts cold from its own closed form (E = identity),
    never from the previous frame; Levenberg-Marquardt (MINPACK, ``method='lm'``) with
    ``xtol = ftol = gtol = 1e-12``; the Jacobian by forward differences, evaluated as ONE
    batched ``HandModel.evaluate`` of 1 + U parameter vectors.
    """

    def __init__(self, calibration, step=1e-7):
        """Set up the fit of ``calibration``'s model; ``step`` is the difference step."""
        self.side = calibration.side
        self.refl = SIDE_REFLECTION[self.side]
        locked = {d: calibration.locked_rows(d) for d in DIGITS}
        self.model = HandModel(geometries_from_calibration(calibration),
                               cluster_template(calibration), locked)
        self.offset = np.concatenate([np.asarray(calibration.digits[d].skeletal_theta_offset,
                                                 dtype=float) for d in DIGITS])
        self.free = np.concatenate([np.arange(s.joint_slice.start, s.joint_slice.stop)[
            s.free_rows] for s in self.model.slots.values()])
        self.size = 6 + len(self.free)
        self.step = step
        self.closed = HandPipeline(calibration)
        self.eye = np.eye(self.size) * step

    def _residuals(self, U, theta0, X, observed):
        """Return the residuals (k, M) of parameter vectors U (k, size)."""
        theta = np.repeat(theta0[None], len(U), axis=0)
        theta[:, self.free] = U[:, 6:]
        E_R = Rotation.from_rotvec(U[:, :3]).as_matrix()
        ev = self.model.evaluate(theta, E_R, U[:, 3:6])
        return (ev.markers[:, observed] - X[observed]).reshape(len(U), -1)

    def start(self, markers):
        """Return (theta0, X, observed, bh2w) of one frame (25, 3) from its closed form."""
        r = self.closed.process(markers)
        X = to_bh(markers[None], r.bh2w, self.side)[0]
        observed = np.isfinite(X).all(axis=-1) & self.model.modelled
        theta0 = r.q[0] + self.offset
        theta0 = np.where(np.isfinite(theta0), theta0, self.offset)
        return theta0, X, observed, r.bh2w[0]

    def cost(self, u, theta0, X, observed):
        """Return the sum of squared residuals (m^2) at ``u``."""
        r = self._residuals(u[None], theta0, X, observed)[0]
        return float(r @ r)

    def frame(self, markers):
        """
        Fit the markers (25, 3) of one frame in {W}.

        Returns
        -------
        q : ndarray, shape (26,)
            Joint angles (rad).
        cost : float
            Final sum of squared residuals (m^2).
        nfev : int
            Function evaluations (each Jacobian is one more batched evaluation).

        """
        theta0, X, observed, _ = self.start(markers)
        u0 = np.zeros(self.size)
        u0[6:] = theta0[self.free]

        def fun(u):
            return self._residuals(u[None], theta0, X, observed)[0]

        def jac(u):
            r = self._residuals(np.vstack([u[None], u + self.eye]), theta0, X, observed)
            return ((r[1:] - r[0]) / self.step).T

        sol = least_squares(fun, u0, jac=jac, method='lm', xtol=1e-12, ftol=1e-12,
                            gtol=1e-12)
        theta = theta0.copy()
        theta[self.free] = sol.x[6:]
        return theta - self.offset, 2.0 * float(sol.cost), int(sol.nfev)

    def ours_cost(self, markers, q, bh2w_refined):
        """Return the objective (m^2) at the refined pipeline's solution of one frame."""
        theta0, X, observed, bh2w = self.start(markers)
        E = np.linalg.solve(bh2w, bh2w_refined)
        E_R = self.refl @ E[:3, :3] @ self.refl
        u = np.zeros(self.size)
        u[:3] = Rotation.from_matrix(E_R).as_rotvec()
        u[3:6] = E[:3, 3] @ self.refl
        u[6:] = (q + self.offset)[self.free]
        return self.cost(u, theta0, X, observed)


def time_calls(fn, n):
    """Call ``fn(i)`` for i in range(n); return the per-call times (s)."""
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t0
    return out


def table_baseline(cal, trials, quick):
    """F: the refinement against a converged least-squares IK, accuracy and speed."""
    markers = np.concatenate([t.markers for t in trials.judge])
    q_true = np.concatenate([t.q for t in trials.judge])
    n_all = len(markers)
    n_base = 60 if quick else 300
    n_single = 300 if quick else 1000
    rows = np.linspace(0, n_all - 1, n_base).round().astype(int)
    pipe = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS)
    pipe.process(markers[:100])  # warm-up
    batch_times = []
    for _ in range(1 if quick else 3):
        t0 = time.perf_counter()
        result = pipe.process(markers)
        batch_times.append(time.perf_counter() - t0)
    batch_fps = n_all / min(batch_times)
    single_rows = np.linspace(0, n_all - 1, n_single).round().astype(int)
    single = time_calls(lambda i: pipe.process(markers[single_rows[i]]), n_single)
    single_med = float(np.median(single))
    base = LeastSquaresIK(cal)
    base.frame(markers[0])  # warm-up
    q_base = np.empty((n_base, len(JOINTS)))
    cost_base, cost_ours, nfev = np.empty(n_base), np.empty(n_base), np.empty(n_base)
    t_base = np.empty(n_base)
    for i, row in enumerate(rows):
        t0 = time.perf_counter()
        q_base[i], cost_base[i], nfev[i] = base.frame(markers[row])
        t_base[i] = time.perf_counter() - t0
        cost_ours[i] = base.ours_cost(markers[row], result.q[row], result.bh2w[row])
    base_med = float(np.median(t_base))
    dq_ours = np.degrees(np.abs(result.q[rows] - q_true[rows]))
    dq_base = np.degrees(np.abs(q_base - q_true[rows]))
    ours_q, base_q = rms_max(dq_ours), rms_max(dq_base)
    ours_f, base_f = rms_max(dq_ours[:, FLEX_IDX]), rms_max(dq_base[:, FLEX_IDX])
    acc = [['ours (refine_steps=%d)' % DEFAULT_ITERATIONS, *ours_q, *ours_f],
           ['baseline least_squares', *base_q, *base_f],
           ['ratio ours / baseline', ours_q[0] / base_q[0], ours_q[1] / base_q[1],
            ours_f[0] / base_f[0], ours_f[1] / base_f[1]]]
    out = table(['joint angles vs truth', 'q RMS deg', 'q max deg', 'PIP/DIP RMS deg',
                 'PIP/DIP max deg'], acc)
    worst = max(ours_q[0] / base_q[0], ours_f[0] / base_f[0])
    out += (f'\ntarget: ours within {(TARGET_ACCURACY_RATIO - 1) * 100:.0f} % of the baseline '
            f'(RMS ratio <= {TARGET_ACCURACY_RATIO:.2f}): all 26 {ours_q[0] / base_q[0]:.3f}, '
            f'PIP/DIP {ours_f[0] / base_f[0]:.3f}: '
            + ('met' if worst <= TARGET_ACCURACY_RATIO else 'NOT met'))
    excess = cost_ours / cost_base - 1.0
    out += (f'\nobjective at the solution, ours / baseline - 1: median {np.median(excess):.2e}, '
            f'95th percentile {np.percentile(excess, 95):.2e}, max {excess.max():.2e}; '
            f'ours lower or equal (within 1e-9) in {(excess <= 1e-9).sum()} of {n_base} '
            f'frames; baseline: median {np.median(nfev):.0f} evaluations per frame')
    base_fps = 1.0 / np.mean(t_base)
    sp_batch = batch_fps / (1.0 / base_med)
    sp_single = base_med / single_med
    speed = [
        ['ours, batch', f'{batch_fps:,.0f}', f'{1e6 / batch_fps:,.1f}', '-', f'{sp_batch:,.0f}x',
         f'>= {TARGET_SPEEDUP:.0f}x: ' + ('met' if sp_batch >= TARGET_SPEEDUP else 'NOT met')],
        ['ours, single frame', f'{1.0 / single_med:,.0f}', f'{single_med * 1e6:,.1f}',
         f'{np.percentile(single, 99) * 1e6:,.1f}', f'{sp_single:,.1f}x',
         f'>= {TARGET_SPEEDUP:.0f}x: ' + ('met' if sp_single >= TARGET_SPEEDUP else 'NOT met')],
        ['baseline least_squares', f'{base_fps:,.1f}', f'{base_med * 1e6:,.1f}',
         f'{np.percentile(t_base, 99) * 1e6:,.1f}', '1x', '-'],
    ]
    out += '\n\n' + table(['path', 'frames/s', 'median us', 'p99 us', 'speed vs baseline',
                           'target'], speed)
    out += (f'\n(batch: all {n_all} judging frames (D2+D3 and ROM, 0.3 mm noise), best of '
            f'{len(batch_times)}, us = per frame; single: {n_single} calls on one (25, 3) frame '
            f'each; baseline: {n_base} frames evenly spaced, each cold-started from its closed '
            'form (the closed form included in its time, as in ours); speed vs baseline = '
            'baseline median per frame / ours per frame; one thread)')
    return out


# ------------------------------------------------------------------- G: identification time

def table_ident_time(runs_seconds):
    """
    G: ``identify_subject`` on two minutes of 100 Hz trials (seed 1, right, 0.3 mm).

    ``runs_seconds`` is ``{condition: [seconds of each run]}`` of the runs above.
    """
    seed, side = 1, 'right'
    hl = hand_length(seed)
    subject = random_subject(seed, hl, bone_sd=BONE_SD, offset_sd=OFFSET_SD)
    trials = Trials(subject, seed, side, NOISE)
    dynamic, names = trials.dynamic
    seconds = sum(DEFAULT_DURATIONS[t] for t in IDENT_TASKS)
    extra = G_SECONDS - seconds
    dynamic = dynamic + [simulate('ROM', side=side, noise=NOISE, duration=extra,
                                  seed=trial_seed(seed, side, EXTRA_SEED),
                                  subject=subject).markers]
    names = names + [f'ROM {extra:.0f} s']
    recorded = (len(trials.reference) + sum(len(d) for d in dynamic)) / 100.0
    t0 = time.perf_counter()
    try:
        result = identify_subject(trials.reference, dynamic, hl + ruler(seed, side), side=side,
                                  names=names)
        frames = result.frames
    except Exception as exc:  # noqa: B902 (reported; the benchmark goes on)
        return f'identify_subject FAILED: {type(exc).__name__}: {exc}'
    sec = time.perf_counter() - t0
    ok = 'met' if sec <= TARGET_IDENT_SECONDS else 'NOT met'
    out = (f'identify_subject on {recorded:.0f} s of 100 Hz trials (S1 + '
           f'{" + ".join(names)}; {frames["reference"]} reference and {frames["dynamic"]} of '
           f'{frames["dynamic_recorded"]} dynamic frames enter the bundle adjustment): '
           f'{sec:.1f} s, one thread; target <= {TARGET_IDENT_SECONDS:.0f} s: {ok}')
    if runs_seconds:
        out += (f'\n(the identifications of A-D above, {seconds:.0f} s of data each, mean / max '
                's: ' + ', '.join(f'{c} {np.mean(v):.1f} / {np.max(v):.1f}'
                                  for c, v in runs_seconds.items())
                + '; D has oblique axes)')
    return out


# ------------------------------------------------------------- bench_core's table d

def unknown_subject_table(quick=False):
    """
    Return bench_core's table d: one unknown subject (A), table-based vs motion, per trial.

    Seed 1, right hand (and the left hand unless ``quick``); identification data and judging
    trials as in this benchmark's condition A.
    """
    sides = ('right',) if quick else HANDS
    seed = 1
    rows = []
    for side in sides:
        hl = hand_length(seed)
        given = hl + ruler(seed, side)
        subject = random_subject(seed, hl, bone_sd=BONE_SD, offset_sd=OFFSET_SD)
        trials = Trials(subject, seed, side, NOISE)
        log = []
        cal, sec, _ = identify_motion(trials, given, side, log)
        methods = ((TABLE, identify(trials.reference, given, side=side), 0),
                   (MOTION_CF, cal, 0), (MOTION_REF, cal, DEFAULT_ITERATIONS))
        for name, c, steps in methods:
            for k, task in enumerate(JUDGE_TRIALS):
                f = judge(c, steps, [(trials.judge[k], trials.clean[k])])
                rows.append([f'{side}: {name}', '+'.join(task)]
                            + [v for m in ('cor', 'flex', 'q', 'x') for v in f[m]])
        for line in log:
            rows.append([f'{side}: {line}', '-'] + [float('nan')] * 8)
    text = table(['hand: method', 'trial', 'CoR RMS', 'CoR max', 'PIP/DIP RMS', 'PIP/DIP max',
                  'q RMS', 'q max', 'X RMS', 'X max'], rows)
    text += (f'\n(subject random_subject(1): bones sd {BONE_SD * 100:.0f} %, offsets sd '
             f'{OFFSET_SD * 1e3:.0f} mm, HL {hand_length(seed) * 1e3:.1f} mm given with a ruler '
             f'error; {NOISE * 1e3:.1f} mm noise; identified on S1 + protocol + ROM (about '
             f'{sum(DEFAULT_DURATIONS[t] for t in IDENT_TASKS):.0f} s), judged on other '
             'motions and seeds; the refined X is a fitted residual; full study: '
             'benchmarks/bench_identification.py)')
    return text


# ------------------------------------------------------------------------------------ main

def main(argv=None):
    """Run the benchmark and print the tables; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='one seed per hand, fewer baseline frames (a few minutes)')
    args = parser.parse_args(argv)
    t_start = time.perf_counter()
    print('hand_kinematics identification benchmark' + (' (quick)' if args.quick else ''))
    print('machine:', machine_description(), '(benchmark uses 1 thread)')
    print('load average at start: %.2f %.2f %.2f (other processes share the cores: timings '
          'vary with it)' % os.getloadavg())
    runs_spec = QUICK_RUNS if args.quick else [(s, h) for s in SEEDS for h in HANDS]
    ident_s = sum(DEFAULT_DURATIONS[t] for t in IDENT_TASKS)
    judge_s = sum(DEFAULT_DURATIONS[t] for task in JUDGE_TRIALS for t in task)
    print(f'runs (seed, hand): {", ".join(label(*r) for r in runs_spec)}; identification: '
          f'{" + ".join(IDENT_TASKS)} = {ident_s:.0f} s at 100 Hz, hand length = truth + '
          f'U(+-{RULER_ERROR * 1e3:.0f} mm); judging: D2+D3 and ROM ({judge_s:.0f} s, other '
          f'seeds); noise {NOISE * 1e3:.1f} mm per coordinate where noisy')
    print('columns: CoR over the 15 CoRs (mm), PIP/DIP over the 8 finger flexions (deg), X = '
          '||X - X-hat|| of the 20 reconstructed markers (mm; the validation of the paper, with '
          'refinement a FITTED residual), q = all 26 joints (deg), X-hat vs true = X-hat against '
          'the noise-free markers (mm); RMS = mean over runs, worst = RMS of the worst run, '
          'max = over all runs; targets on the mean RMS')
    runs, infos = [], []
    for seed, side in runs_spec:
        t0 = time.perf_counter()
        figures, info = run_subject(seed, side)
        runs.append((seed, side, figures))
        infos.append(((seed, side), info))
        print(f'  run {label(seed, side)}: HL {info["hl"] * 1e3:.1f} mm, given '
              f'{info["given"] * 1e3:.1f} mm; identification seconds '
              + ', '.join(f'{c} {s:.1f}' for c, s in info['seconds'].items())
              + f'; run {time.perf_counter() - t0:.0f} s', flush=True)
        for line in info['log']:
            print(f'  run {label(seed, side)}: {line}')
    aggs = {}
    for cond in 'ABCDE':
        title = CONDITIONS[cond][0]
        print(f'\n{cond}. {title}')
        text, aggs[cond] = condition_table(runs, cond)
        print(text)
        if cond != 'E':
            print(warnings_text(infos, cond))
    # E beside A.
    floor = aggs['E'][f'noise-free calibration, refined ({DEFAULT_ITERATIONS})']
    a = aggs['A'][MOTION_REF]
    print('A (motion, refined) against the floor E (refined): ' + '; '.join(
        f'{METRICS[k][0]} RMS {a[k][0]:.3f} vs {floor[k][0]:.3f} {METRICS[k][1]} '
        f'({(a[k][0] / floor[k][0] - 1) * 100:+.0f} %)' for k in ('cor', 'flex', 'q', 'x')))
    per_run = []
    for (seed, side), f in zip(runs_spec, [r[2] for r in runs]):
        per_run.append([label(seed, side)] + [f[c][MOTION_REF][k][0] for c in 'ABCD'
                                              for k in ('cor', 'flex')])
    print('\nper run (motion, refined): RMS')
    print(table(['run'] + [f'{c} {m}' for c in 'ABCD' for m in ('CoR mm', 'PIP/DIP deg')],
                per_run))
    print('\nF. Refinement vs a converged least-squares IK (A, run s1 R, 0.3 mm noise)')
    cal, trials = infos[0][1]['A']
    if cal is None:
        print('skipped: the identification of A failed')
    else:
        print(table_baseline(cal, trials, args.quick))
    print('\nG. Identification time (one thread)')
    print(table_ident_time({c: [info['seconds'][c] for _, info in infos] for c in 'ABCD'}))
    print('load average at the end: %.2f %.2f %.2f' % os.getloadavg())
    print(f'\n(total benchmark time {time.perf_counter() - t_start:.1f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
