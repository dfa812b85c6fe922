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
OpenSim benchmark: the same simulated trial through OpenSim's IK and through HandPipeline.

Run with the OpenSim venv (``bash benchmarks/opensim/setup_venv.sh`` once)::

    .venv-opensim/bin/python benchmarks/bench_opensim.py [--quick]

1. A subject is identified with our table method from a noise-free S1 of the simulated
   subject (as ``bench_core.py``'s speed table does), and an OpenSim model equivalent to the
   calibration is built (``benchmarks/opensim/osim_model.py``). Its forward kinematics is
   checked against ``pipeline.model_forward`` (the run fails if they differ by 1e-6 m).
2. The independent simulator's D2 grasp (100 Hz, 0.5 mm marker noise) goes to
   - OpenSim's ``InverseKinematicsSolver`` (accuracy 1e-8, frame by frame, each frame
     warm-started from the last, as the IK tool runs), on the free-base model (32
     coordinates: 26 joints + 6 of {BH}, 23 markers in {W}) and on the fixed-base model (26
     coordinates, the 20 model markers mapped into {BH} by our palm fit). Only ``track`` is
     timed;
   - ``HandPipeline(cal).process``, one call per frame and one batch call (with the numba
     kernel too where ``HandPipeline`` has a ``kernel`` option and the kernel loads).
   The single-frame calls are interleaved with the OpenSim solves in blocks of ``BLOCK``
   frames: OpenSim solves a block, then each of our pipelines processes the same block, one
   call per frame. Both see the same load of the shared machine, and both run warm, as
   OpenSim's solves do (they follow each other). The first of a pipeline's calls in a block
   comes after the OpenSim solves and the other pipeline's calls, with cold caches: those
   calls are reported apart. The kernel's batch on all cores (the issue's target) runs as
   ``ALL_CORES_SAMPLES`` calls of the trial repeated, spread over the same blocks, so that
   it too is timed at the same moments as the OpenSim solves; its rate is all their frames
   over their summed wall time, a mean, as OpenSim's frames/s is.
3. Side by side: ms per frame, frames/s, our speed over OpenSim's, joint-angle RMS against
   the simulator's truth (by joint name) and marker RMS over the 20 model markers, and the
   issue's targets (single frame >= 50x, batch >= 1000x converged OpenSim).

OpenSim minimises the marker error, so its marker RMS is the model's least-squares fit;
ours is the paper's independent validation error ``||X - X-hat||`` (not fitted). Times are
the thread's CPU time by default (``--clock cpu``; ``--clock wall`` for wall time), which the
other processes of a shared machine disturb less; they are still noisy (caches, a shared
core), and the benchmark never fails on a timing.
"""

import argparse
import inspect
import os
import sys
import time

# One BLAS/OpenMP thread: set before numpy is imported (below, hence the E402 waivers). numba
# keeps its threads: they are set to one at run time (``numba_threads``), and to all cores
# only for the all-cores batch.
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
             'NUMEXPR_NUM_THREADS', 'VECLIB_MAXIMUM_THREADS'):
    os.environ[_var] = '1'
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), 'opensim'))

from hand_kinematics import compiled  # noqa: E402
from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.kinematics.frames import bh_from_palm  # noqa: E402
from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index  # noqa: E402
from hand_kinematics.pipeline import (  # noqa: E402
    HandPipeline, HandResult, model_forward, RECONSTRUCTED)
from hand_kinematics.simulator import DEFAULT_HAND_LENGTH, simulate  # noqa: E402
from hand_kinematics.tools import machine_description, rms_max  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
from hand_kinematics.urdf import joint_limits  # noqa: E402
import numpy as np  # noqa: E402
import opensim as osim  # noqa: E402
from osim_model import check_equivalence, HandModel  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

SEED = 7
HL = DEFAULT_HAND_LENGTH
NOISE = 0.0005
RATE = 100.0
ACCURACY = 1e-8
EQUIVALENCE_TOLERANCE = 1e-6
RECON_IDX = [landmark_index(m) for m in RECONSTRUCTED]
#: Targets of issue 12 against converged OpenSim IK.
TARGET_SINGLE = 50.0
TARGET_BATCH = 1000.0
#: Timing clocks: the thread's CPU time (robust to other processes on a shared machine) or
#: wall time; ``clock()`` reads the one in use (``--clock``).
CLOCKS = {'cpu': time.thread_time, 'wall': time.perf_counter}
_CLOCK = {'name': 'cpu'}
#: The issue's baseline (OpenSim 4.6, 26 DoF, 25 markers, accuracy 1e-8), ms per frame.
ISSUE_BASELINE_MS = (4.7, 5.6)
#: Frames per block of the interleaved single-frame timing (OpenSim solves a block, then each
#: of our pipelines processes it).
BLOCK = 10
#: Frames of the all-cores batch (the trial repeated; ``--quick``: a quarter), run as
#: ``ALL_CORES_SAMPLES`` calls spread over the single-frame blocks (the same moments as the
#: OpenSim solves).
ALL_CORES_FRAMES = 200_000
ALL_CORES_SAMPLES = 10


def numba_threads(count):
    """Set numba's threads (the kernel's parallel batch) to ``count``; no-op without numba."""
    try:
        import numba
    except ImportError:
        return
    numba.set_num_threads(min(count, numba.config.NUMBA_NUM_THREADS))


def tiled(markers, frames):
    """Return ``markers`` (N, 25, 3) repeated to ``frames`` frames, C-contiguous."""
    return np.ascontiguousarray(np.tile(markers, (-(-frames // len(markers)), 1, 1))[:frames])


def all_cores_time(pipe, markers, out=None):
    """
    Return the wall times (s) of ``pipe.process`` batch calls on ``markers``, all cores.

    The first is a call into new arrays (the default); the second, with a HandResult
    ``out`` (None: not timed, NaN), a call into those arrays, reused from call to call.

    The issue's batch target is for both cores (``prange``): the kernel's threads are set to
    every core for these calls only. Two calls run back to back and the second is timed:
    steady batch processing, warm as OpenSim's consecutive solves are. (On this benchmark's
    VM, memory left free for a few seconds goes back to the host, and touching it again
    costs about 6 ms per MB, 25 times a touch of recently freed memory: a lone call on
    fresh memory times the VM's balloon, not the kernel.)
    """
    numba_threads(os.cpu_count() or 1)
    try:
        pipe.process(markers)
        t0 = time.perf_counter()
        pipe.process(markers)
        fresh = time.perf_counter() - t0
        into = np.nan
        if out is not None:
            t0 = time.perf_counter()
            pipe.process(markers, out=out)
            into = time.perf_counter() - t0
        return fresh, into
    finally:
        numba_threads(1)


def clock():
    """Return the time (s) of the clock in use (``--clock``)."""
    return CLOCKS[_CLOCK['name']]()


def markers_table(times, markers, labels):
    """
    Return an OpenSim ``TimeSeriesTableVec3`` of marker trajectories (m).

    Parameters
    ----------
    times : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, len(labels), 3)
        Marker positions (m).
    labels : sequence of str
        Column labels (the model's marker names).

    """
    out = osim.TimeSeriesTableVec3()
    out.setColumnLabels(osim.StdVectorString(list(labels)))
    for n, t in enumerate(times):
        row = osim.RowVectorVec3(len(labels))
        for k in range(len(labels)):
            x, y, z = (float(v) for v in markers[n, k])
            row[k] = osim.Vec3(x, y, z)
        out.appendRow(float(t), row)
    out.addTableMetaDataString('Units', 'm')
    return out


class OpenSimIK:
    """
    OpenSim's IK on one trial, one frame per ``step`` (the model's markers, in its ground).

    Parameters
    ----------
    hand : HandModel
        The OpenSim model.
    times : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, len(hand.markers), 3)
        Measured markers (m) in the model's ground, ``hand.markers`` order.
    accuracy : float
        The solver's accuracy (1e-8: converged).

    Attributes
    ----------
    q : ndarray, shape (N, 26)
        Joint angles (rad), ``JOINTS`` order, of the frames stepped so far.
    errors : ndarray, shape (N, len(hand.markers))
        Distance (m) of each model marker from its measured marker after the solve.
    solve : ndarray, shape (N,)
        Time (s) of each frame's solve: ``assemble`` for the first frame, then ``track``
        (warm-started from the previous frame, as the IK tool runs).

    """

    def __init__(self, hand, times, markers, accuracy=ACCURACY):
        self.hand = hand
        self.times = np.asarray(times, dtype=float)
        self.markers = markers
        weights = osim.SetMarkerWeights()
        for label in hand.markers:
            weights.cloneAndAppend(osim.MarkerWeight(label, 1.0))
        self._reference = osim.MarkersReference(markers_table(times, markers, hand.markers),
                                                weights)
        self._solver = osim.InverseKinematicsSolver(
            hand.model, self._reference, osim.SimTKArrayCoordinateReference(), float('inf'))
        self._solver.setAccuracy(accuracy)
        self._state = hand.model.initSystem()
        n = len(times)
        self.q = np.full((n, len(JOINTS)), np.nan)
        self.errors = np.full((n, len(hand.markers)), np.nan)
        self.solve = np.full(n, np.nan)

    def step(self, i):
        """Solve frame ``i`` (frames in order from 0); return the solve time (s)."""
        state = self._state
        state.setTime(float(self.times[i]))
        t0 = clock()
        if i == 0:
            self._solver.assemble(state)
        else:
            self._solver.track(state)
        elapsed = clock() - t0
        self.solve[i] = elapsed
        self.hand.model.realizePosition(state)
        self.q[i] = self.hand.get_q(state)
        self.errors[i] = np.linalg.norm(self.hand.marker_positions(state) - self.markers[i],
                                        axis=-1)
        return elapsed


def pipelines(cal):
    """Return ``[(label, HandPipeline)]``: the default, and each kernel where selectable."""
    has_kernel = 'kernel' in inspect.signature(HandPipeline).parameters
    if not has_kernel:
        note = 'numba kernel ' + ('loadable' if compiled.kernel_available() else
                                  f'unavailable: {compiled.kernel_unavailable_reason()}')
        return [(f'ours (HandPipeline; no kernel= option; {note})', HandPipeline(cal))], []
    out, skipped = [], []
    for kernel in ('numpy', 'numba'):
        if kernel == 'numba' and not compiled.kernel_available():
            skipped.append(f'numba: {compiled.kernel_unavailable_reason()}')
            continue
        try:
            out.append((f'ours (HandPipeline, kernel={kernel})', HandPipeline(cal, kernel=kernel)))
        except Exception as exc:  # noqa: BLE001 - reported, not fatal
            skipped.append(f'{kernel}: {exc.__class__.__name__}: {exc}')
    return out, skipped


def warm_up(pipe, markers):
    """Run ``pipe`` on a few frames, batch and single (a kernel compiles on first use)."""
    pipe.process(markers[:10])
    for i in range(min(50, len(markers))):
        pipe.process(markers[i])


def time_batch(pipe, markers, repeats):
    """Return (result, best time (s)) of ``repeats`` batch calls of ``pipe`` on ``markers``."""
    best = np.inf
    result = None
    for _ in range(repeats):
        t0 = clock()
        result = pipe.process(markers)
        best = min(best, clock() - t0)
    return result, best


def equivalence(cal, trial, n_random, seed):
    """Return ``[(base, postures, max distance m)]`` of the OpenSim models against ours."""
    limits = joint_limits()
    rng = np.random.default_rng(seed)
    random_q = np.array([[rng.uniform(*limits[j]) for j in JOINTS] for _ in range(n_random)])
    postures = np.vstack([np.zeros((1, len(JOINTS))), trial.q[::max(1, len(trial.q) // 50)],
                          random_q])
    out = []
    for base in ('free', 'fixed'):
        out.append((base, len(postures), check_equivalence(HandModel(cal, base), postures)))
    return out


def convergence(solver, frames):
    """
    Check that OpenSim's IK converged: polish its solutions with ``least_squares``.

    The fixed-base objective is the sum of squared distances of the 20 model markers, all
    weights 1, in {BH}: exactly ``model_forward(cal, q)`` against the mapped markers. Each
    frame's OpenSim solution is polished with Levenberg-Marquardt at tight tolerances.

    Parameters
    ----------
    solver : OpenSimIK
        A fixed-base run, already stepped through ``frames``.
    frames : sequence of int
        The frames to check.

    Returns
    -------
    cost : float
        Largest relative decrease of the objective the polish found.
    dq : float
        Largest change of a joint angle (deg).

    """
    cal = solver.hand.cal
    idx = [landmark_index(m) for m in solver.hand.markers]
    cost, dq = 0.0, 0.0
    for i in frames:
        target = solver.markers[i]

        def residual(q):
            return (model_forward(cal, q)[3][0, idx] - target).ravel()

        start = residual(solver.q[i])
        sol = least_squares(residual, solver.q[i], method='lm', xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        before, after = float(start @ start), float(sol.fun @ sol.fun)
        cost = max(cost, (before - after) / before)
        dq = max(dq, float(np.degrees(np.abs(sol.x - solver.q[i]).max())))
    return cost, dq


def digit_rms(q, truth):
    """Return the joint-angle RMS (deg) per digit, ``DIGITS`` order."""
    out = []
    for digit in DIGITS:
        cols = [k for k, name in enumerate(JOINTS) if name.startswith(digit + '_')]
        out.append(rms_max(np.degrees(q[:, cols] - truth[:, cols]))[0])
    return out


def met(ok):
    """Return ``'met'`` or ``'NOT met'``."""
    return 'met' if ok else 'NOT met'


def main(argv=None):
    """Run the benchmark and print the tables; return 0 (1 if the models disagree)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='2 s of data (about 30 s)')
    parser.add_argument('--duration', type=float, default=None,
                        help='trial duration (s); default 10, or 2 with --quick')
    parser.add_argument('--seed', type=int, default=SEED, help=f'trial seed (default {SEED})')
    parser.add_argument('--base', choices=('free', 'fixed', 'both'), default='both',
                        help='OpenSim model(s) to run (default both)')
    parser.add_argument('--clock', choices=tuple(CLOCKS), default='cpu',
                        help="time by the thread's CPU time (default: robust to the other "
                        'processes of a shared machine) or by wall time')
    parser.add_argument('--accuracy', type=float, default=ACCURACY,
                        help=f'OpenSim IK accuracy (default {ACCURACY:g}, converged)')
    parser.add_argument('--write-model', metavar='PATH',
                        help='also write the free-base OpenSim model (.osim) to PATH')
    args = parser.parse_args(argv)
    _CLOCK['name'] = args.clock
    duration = args.duration or (2.0 if args.quick else 10.0)
    t_start = time.perf_counter()
    print('hand_kinematics vs OpenSim IK' + (' (quick)' if args.quick else ''))
    numba_threads(1)
    print('machine:', machine_description(), '(benchmark uses 1 thread, but for the all-cores '
          'batch)')
    what = ('the thread CPU time, time.thread_time' if args.clock == 'cpu' else
            'wall time, time.perf_counter')
    print(f'clock: {args.clock} ({what}); load average '
          + ', '.join(f'{v:.2f}' for v in os.getloadavg()))
    numba_version = 'not installed'
    try:
        import numba
        numba_version = numba.__version__
    except ImportError:
        pass
    print(f'opensim {osim.__version__}, numba {numba_version}; kernel_available() = '
          f'{compiled.kernel_available()}')
    s1 = simulate('S1', duration=0.5, rate=RATE, noise=0.0, seed=args.seed + 100,
                  hand_length=HL)
    cal = identify(s1.markers, HL)
    trial = simulate('D2', duration=duration, rate=RATE, noise=NOISE, seed=args.seed,
                     hand_length=HL)
    n = len(trial.time)
    print(f'subject: simulated right hand, HL {HL * 1000:.1f} mm, table identification from '
          f'a noise-free S1 (seed {args.seed + 100}); trial D2, {duration:g} s at '
          f'{RATE:g} Hz = {n} frames, {NOISE * 1000:g} mm marker noise, seed {args.seed}\n')

    print('a. Model equivalence: OpenSim forward kinematics vs pipeline.model_forward')
    eq = equivalence(cal, trial, 20, args.seed)
    ok = all(d <= EQUIVALENCE_TOLERANCE for _, _, d in eq)
    print(table(['OpenSim model', 'postures', 'max marker distance (m)', 'check'],
                [[f'{b} base', str(p), f'{d:.2e}',
                  'ok' if d <= EQUIVALENCE_TOLERANCE else 'FAILED'] for b, p, d in eq]))
    print(f'(q = 0, every {max(1, n // 50)}th truth posture of the trial and 20 uniform '
          f'postures within the URDF limits; the 20 model markers and, free base, the BH '
          f'cluster; tolerance {EQUIVALENCE_TOLERANCE:g} m)')
    if args.write_model:
        HandModel(cal, 'free').model.printToXML(args.write_model)
        print(f'(free-base model written to {args.write_model})')

    truth = {name: trial.q[:, k] for k, name in enumerate(JOINTS)}
    bases = ('free', 'fixed') if args.base == 'both' else (args.base,)
    solvers = {}
    for base in bases:
        hand = HandModel(cal, base)
        idx = [landmark_index(m) for m in hand.markers]
        if base == 'free':
            markers = trial.markers[:, idx]
        else:   # {BH} by our palm fit, then the model markers in it
            bh2w, _ = bh_from_palm(trial.markers, cal.palm_template)
            R, t = bh2w[:, :3, :3], bh2w[:, :3, 3]
            markers = np.einsum('nji,nkj->nki', R, trial.markers[:, idx] - t[:, None])
        solvers[base] = OpenSimIK(hand, trial.time, markers, args.accuracy)
    ours, skipped = pipelines(cal)
    for _, pipe in ours:
        warm_up(pipe, trial.markers)
    # The all-cores batch of each kernel pipeline: ALL_CORES_SAMPLES calls, spread over the
    # blocks below, so that it is timed at the same moments as the OpenSim solves.
    all_frames = ALL_CORES_FRAMES // 4 if args.quick else ALL_CORES_FRAMES
    sample = tiled(trial.markers, all_frames // ALL_CORES_SAMPLES)
    batched = [k for k, (_, pipe) in enumerate(ours) if getattr(pipe, 'kernel', '') == 'numba']
    # Reused outputs (``process(..., out=)``) where this HandPipeline has that option.
    has_out = 'out' in inspect.signature(HandPipeline.process).parameters
    outs = {k: HandResult.empty(len(sample)) if has_out else None for k in batched}
    for k in batched:             # the parallel entry points warm, the reused outputs touched
        all_cores_time(ours[k][1], sample, outs[k])
    n_blocks = -(-n // BLOCK)
    sample_blocks = set(np.linspace(0, n_blocks - 1, ALL_CORES_SAMPLES).round().astype(int))
    samples = {k: [] for k in batched}
    # Single frames, interleaved in blocks: each block goes through every OpenSim solver and
    # then every one of our pipelines, so that all see the same load of the shared machine and
    # each runs warm, as its own frames follow each other. The first call of each block of
    # ours follows OpenSim's solves (cold caches): reported apart.
    single = np.empty((len(ours), n))
    for b, start in enumerate(range(0, n, BLOCK)):
        block = range(start, min(n, start + BLOCK))
        for solver in solvers.values():
            for i in block:
                solver.step(i)
        for k, (_, pipe) in enumerate(ours):
            for i in block:
                t0 = clock()
                pipe.process(trial.markers[i])
                single[k, i] = clock() - t0
        if b in sample_blocks:
            for k in batched:
                samples[k].append(all_cores_time(ours[k][1], sample, outs[k]))
    first = np.zeros(n, dtype=bool)
    first[::BLOCK] = True
    rows = []
    speed = {}
    per_digit = []
    for base, solver in solvers.items():
        hand = solver.hand
        recon = [k for k, m in enumerate(hand.markers) if m in RECONSTRUCTED]
        dq = np.degrees(np.stack([solver.q[:, JOINTS.index(j)] - truth[j] for j in JOINTS],
                                 axis=1))
        solve = solver.solve[1:]
        ms = np.median(solve) * 1e3
        fps = len(solve) / solve.sum()
        speed[base] = (ms, fps)
        label = (f'OpenSim IK, free base ({len(hand.coordinates)} coords, '
                 f'{len(hand.markers)} markers)' if base == 'free' else
                 f'OpenSim IK, fixed base ({len(hand.coordinates)} coords, '
                 f'{len(hand.markers)} markers in {{BH}})')
        per_digit.append([label] + digit_rms(solver.q, trial.q))
        rows.append([label, f'{ms:.3f}', f'{np.percentile(solve, 99) * 1e3:.3f}', '-',
                     f'{fps:,.0f}', '1x', '1x', *rms_max(dq),
                     *(v * 1000.0 for v in rms_max(solver.errors[:, recon]))])
    repeats = 3 if args.quick else 5
    # All cores: the frames of all samples over their summed wall time (a mean rate, as
    # OpenSim's frames/s), and the slowest and fastest sample; into new arrays, and into
    # reused ones.
    all_cores = {ours[k][0]: [(len(sample) * len(t) / sum(t), len(sample) / max(t),
                               len(sample) / min(t)) for t in zip(*times)]
                 for k, times in samples.items()}
    for k, (label, pipe) in enumerate(ours):
        result, batch = time_batch(pipe, trial.markers, repeats)
        dq = np.degrees(np.abs(result.q - trial.q))
        per_digit.append([label] + digit_rms(result.q, trial.q))
        warm, cold = single[k, ~first], single[k, first]
        ms, cold_ms = np.median(warm) * 1e3, np.median(cold) * 1e3
        fps = n / batch
        ratios = []
        for base in bases:
            o_ms, o_fps = speed[base]
            ratios.append((o_ms / ms, fps / o_fps, o_ms / cold_ms))
        rows.append([label, f'{ms:.4f}', f'{np.percentile(warm, 99) * 1e3:.4f}',
                     f'{cold_ms:.4f}', f'{fps:,.0f}',
                     ' / '.join(f'{r[0]:,.0f}x' for r in ratios),
                     ' / '.join(f'{r[1]:,.0f}x' for r in ratios), *rms_max(dq),
                     *(v * 1000.0 for v in rms_max(result.errors[:, RECON_IDX]))])
        speed[label] = ratios
    print('\nb. Speed and accuracy on the same frames')
    print(table(['path', 'single ms/frame (median)', 'p99 ms', 'first of block ms (cold)',
                 'batch frames/s',
                 'single speed-up', 'batch speed-up', 'q RMS deg', 'q max deg',
                 'X RMS mm', 'X max mm'], rows))
    vs = ' / '.join(f'{b} base' for b in bases)
    print(f'(speed-ups: ours over OpenSim ({vs}); OpenSim single = median solve time per '
          f'frame after the first (assemble), batch = frames per second of solve time, '
          f'frame by frame, accuracy {args.accuracy:g}; fixed base: the markers mapped '
          f'into {{BH}} by our palm fit beforehand, untimed; ours single = one process() '
          f'call on one (25, 3) frame, in blocks of {BLOCK} frames interleaved with the '
          f"OpenSim solves of the same frames (same load; both warm, as OpenSim's solves "
          f'follow each other): median and p99 of the calls after the first of each block, '
          f'and the median first call of a block, after the OpenSim solves and the other '
          f"pipeline's calls (cold caches); batch = one call on all {n} frames, best of "
          f'{repeats}; q against the simulator truth by '
          f'joint name, all 26 joints; X over the {len(RECONSTRUCTED)} model markers: '
          "OpenSim's fitted residual, our independent validation error)")
    for note in skipped:
        print(f'(not run: {note})')
    print('\njoint-angle RMS (deg) per digit against the truth')
    print(table(['path', *DIGITS], per_digit))
    if 'fixed' in solvers:
        frames = range(1, n, max(1, n // 20))
        cost, dq = convergence(solvers['fixed'], frames)
        print(f'OpenSim convergence (fixed base, {len(frames)} frames): polishing its '
              f'solutions with least_squares (LM, tolerances 1e-15) on the same objective '
              f'lowers the squared marker error by at most {cost:.1e} (relative) and moves '
              f'a joint angle by at most {dq:.1e} deg')
    print(f'(issue 12 baseline: OpenSim 4.6 IK, 26 DoF, 25 markers, accuracy 1e-8: '
          f'{ISSUE_BASELINE_MS[0]}-{ISSUE_BASELINE_MS[1]} ms per frame on its machine)')

    print(f'\nc. Targets of issue 12 (against OpenSim IK at accuracy {args.accuracy:g} on '
          'this machine)')
    trows = []
    for label, _ in ours:
        for base, (single_x, batch_x, cold_x) in zip(bases, speed[label]):
            cores = []
            for mean, slowest, fastest in all_cores.get(label, [(np.nan,) * 3] * 2):
                cores_x = mean / speed[base][1]
                cores.append('-' if not np.isfinite(mean) else
                             f'{cores_x:,.0f}x ({met(cores_x >= TARGET_BATCH)}; {mean:,.0f} '
                             f'frames/s, samples {slowest:,.0f}-{fastest:,.0f})')
            trows.append([label, f'{base} base',
                          f'{single_x:,.0f}x ({met(single_x >= TARGET_SINGLE)})',
                          f'{cold_x:,.0f}x ({met(cold_x >= TARGET_SINGLE)})',
                          f'{batch_x:,.0f}x ({met(batch_x >= TARGET_BATCH)})', *cores])
    print(table(['path', 'OpenSim model', f'single >= {TARGET_SINGLE:.0f}x (warm, as OpenSim)',
                 f'single >= {TARGET_SINGLE:.0f}x (cold, after OpenSim)',
                 f'batch >= {TARGET_BATCH:.0f}x (1 thread, {n} frames)',
                 f'batch >= {TARGET_BATCH:.0f}x (all {os.cpu_count()} cores, '
                 f'{ALL_CORES_SAMPLES} x {len(sample):,} frames)',
                 f'batch >= {TARGET_BATCH:.0f}x (all cores, into reused out=)'], trows))
    print(f'(single: OpenSim median solve over our median process() call, both in the same '
          f'blocks of {BLOCK} frames: warm, as OpenSim (its solves follow each other; the '
          f'target), or cold, the first call of a block, after the OpenSim solves. '
          f"Batch, all cores: the kernel's prange batch on the trial repeated, wall clock, "
          f'{ALL_CORES_SAMPLES} calls spread over the same blocks (the same moments as the '
          f"OpenSim solves): all their frames over their summed time, over OpenSim's "
          f"frames/s on one thread, as the issue's target; into new arrays (the default), "
          f'or into the same arrays each time (process(markers, out=...), '
          f'no fresh memory to fault in and zero))')
    print(f'\n(total benchmark time {time.perf_counter() - t_start:.1f} s)')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
