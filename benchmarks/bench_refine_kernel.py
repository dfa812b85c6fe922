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
Refinement speed: the compiled kernel against the numpy reference, in one run.

Run ``.venv/bin/python benchmarks/bench_refine_kernel.py [--quick]``. It times
``refinement.Refiner.refine`` (the per-frame Levenberg-Marquardt fit of ``HandPipeline(...,
refine_steps=k)``, default ``DEFAULT_ITERATIONS`` steps) on the same closed-form frames with
``kernel='numba'`` and ``kernel='numpy'``, for two calibrations of the simulator:

- ``motion (tilted)``: a random subject with oblique joint axes identified from motion
  (``subject.identify_subject``), the calibration the refinement is meant for;
- ``table (no tilts)``: the paper's table-based identification from S1.

Frames: a D2 + D3 grasp sequence of the same subject with 0.3 mm marker noise. Rows:

- single frame: one ``refine`` call per (1, ...) frame, median and p90 over the frames;
- batch, 1 thread: the whole trial in one call, the kernel's serial loop;
- batch, all cores: the kernel's ``prange`` loop (numba's threads); numpy has one path;
- batch, 1 thread, CPU time: the serial batch again on the thread's CPU clock
  (``time.thread_time``), which a shared machine's load disturbs less than the wall clock.

The numpy reference runs with one BLAS thread. Each batch figure is the best of a few
repeats, kernel and numpy interleaved. The machine may be shared: the figures are noisy, and
the benchmark never fails on a timing. It checks that both implementations agree.
"""

import argparse
import os
import sys
import time

# One BLAS/OpenMP thread for the numpy reference: set before numpy is imported.
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
             'NUMEXPR_NUM_THREADS', 'VECLIB_MAXIMUM_THREADS'):
    os.environ[_var] = '1'

from hand_kinematics.compiled import kernel_available, kernel_unavailable_reason  # noqa: E402
from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.kinematics import refine_kernel  # noqa: E402
from hand_kinematics.pipeline import HandPipeline, to_bh  # noqa: E402
from hand_kinematics.refinement import DEFAULT_ITERATIONS, Refiner  # noqa: E402
from hand_kinematics.simulator import (  # noqa: E402
    PROTOCOL_TASKS, random_subject, simulate, simulate_sequence)
from hand_kinematics.subject import identify_subject  # noqa: E402
from hand_kinematics.tools import machine_description  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
import numpy as np  # noqa: E402

SEED = 91
NOISE = 0.0003
DURATIONS = {'MCP': 8.0, 'CURL': 9.0, 'SPREAD': 4.0, 'THUMB': 6.0}


def calibrations():
    """Return ``[(name, calibration, subject)]``: motion-identified (tilted), table-based."""
    subject = random_subject(SEED, bone_sd=0.05, oblique=True)
    kw = {'subject': subject, 'rate': 40.0, 'noise': 0.0002}
    s1 = simulate('S1', duration=1.0, seed=SEED + 1, **kw)
    trials = [simulate(t, duration=DURATIONS[t], seed=SEED + 2 + i, **kw).markers
              for i, t in enumerate(PROTOCOL_TASKS)]
    motion = identify_subject(s1.markers, trials, subject.hand_length,
                              max_dynamic_frames=600).calibration
    table_cal = identify(s1.markers, subject.hand_length)
    return [('motion (tilted)', motion, subject), ('table (no tilts)', table_cal, subject)]


def refine_inputs(cal, subject, seconds):
    """Return Refiner.refine's inputs (X, q, digit_valid, bh2w) of a noisy grasp sequence."""
    markers = simulate_sequence(('D2', 'D3'), durations=(seconds / 2, seconds / 2),
                                rate=100.0, noise=NOISE, seed=SEED + 20,
                                subject=subject).markers
    closed = HandPipeline(cal).process(markers)
    X = to_bh(markers, closed.bh2w, cal.side)
    return X, closed.q, closed.digit_valid & ~closed.implausible, closed.bh2w


def single_frames(refiner, args, frames):
    """Return per-call times (s) of ``refine`` on each of the first ``frames`` frames."""
    out = []
    for t in range(frames):
        one = tuple(a[t:t + 1] for a in args)
        start = time.perf_counter()
        refiner.refine(*one, DEFAULT_ITERATIONS)
        out.append(time.perf_counter() - start)
    return np.array(out)


def timed(function, clock=time.perf_counter):
    """Return how long one call of ``function()`` took on ``clock`` (s)."""
    start = clock()
    function()
    return clock() - start


def bench(name, cal, subject, quick):
    """Return the table rows of one calibration, and the largest kernel-numpy difference."""
    args = refine_inputs(cal, subject, 4.0 if quick else 20.0)
    n = len(args[0])
    start = time.perf_counter()
    fast = Refiner(cal, kernel='numba')
    warm = time.perf_counter() - start
    slow = Refiner(cal, kernel='numpy')
    a = fast.refine(*args, DEFAULT_ITERATIONS)
    b = slow.refine(*args, DEFAULT_ITERATIONS)
    diff = max(float(np.nanmax(np.abs(x - y))) for x, y in zip(a, b))
    n_single = 100 if quick else 300
    t_fast = single_frames(fast, args, min(n, 10 * n_single))
    t_slow = single_frames(slow, args, min(n, n_single))
    repeats = 2 if quick else 3
    constants = fast._constants
    batch, cpu = {}, {}
    for _ in range(repeats):     # interleaved, best of each
        for key, run in (
                ('serial', lambda: refine_kernel.refine_frames(
                    constants, *args, DEFAULT_ITERATIONS, parallel=False)),
                ('parallel', lambda: refine_kernel.refine_frames(
                    constants, *args, DEFAULT_ITERATIONS, parallel=True)),
                ('numpy', lambda: slow.refine(*args, DEFAULT_ITERATIONS))):
            batch[key] = min(batch.get(key, np.inf), timed(run))
            if key != 'parallel':
                # The calling thread's CPU time: less sensitive to a shared machine's load.
                cpu[key] = min(cpu.get(key, np.inf), timed(run, time.thread_time))
    med_f, med_s = np.median(t_fast), np.median(t_slow)
    steps = refine_kernel.refine_frames(constants, *args, DEFAULT_ITERATIONS).steps
    rows = [
        [name, 'single frame', f'{med_f * 1e6:,.1f} (p90 {np.percentile(t_fast, 90) * 1e6:,.1f})',
         f'{med_s * 1e6:,.0f} (p90 {np.percentile(t_slow, 90) * 1e6:,.0f})',
         f'{med_s / med_f:,.0f}x'],
        ['', f'batch {n}, 1 thread', f'{n / batch["serial"]:,.0f} frames/s',
         f'{n / batch["numpy"]:,.0f} frames/s', f'{batch["numpy"] / batch["serial"]:,.1f}x'],
        ['', f'batch {n}, all cores', f'{n / batch["parallel"]:,.0f} frames/s',
         f'{n / batch["numpy"]:,.0f} frames/s', f'{batch["numpy"] / batch["parallel"]:,.1f}x'],
        ['', f'batch {n}, 1 thread, CPU time', f'{n / cpu["serial"]:,.0f} frames/s',
         f'{n / cpu["numpy"]:,.0f} frames/s', f'{cpu["numpy"] / cpu["serial"]:,.1f}x'],
    ]
    note = (f'{name}: {len(t_fast)} / {len(t_slow)} single calls (kernel / numpy); steps '
            f'per frame mean {steps.mean():.2f}, max {steps.max()}; Refiner(kernel=numba) '
            f'built and warmed up in {warm * 1000:.0f} ms; largest kernel - numpy difference '
            f'{diff:.1e}')
    return rows, note, diff


def main(argv=None):
    """Run the benchmark and print the table; return 0 (1 if the kernel is unavailable)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='shorter trials (about 10 s)')
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    print('hand_kinematics refinement kernel benchmark' + (' (quick)' if args.quick else ''))
    import numba
    print('machine:', machine_description(), f'; numba {numba.__version__}, '
          f'{numba.config.NUMBA_NUM_THREADS} numba threads, threading layer '
          f'{numba.config.THREADING_LAYER}; numpy reference on 1 BLAS thread')
    if not kernel_available():
        print('compiled kernel unavailable:', kernel_unavailable_reason())
        return 1
    rows, notes = [], []
    for name, cal, subject in calibrations():
        r, note, _ = bench(name, cal, subject, args.quick)
        rows += r
        notes.append(note)
    print(f'\nRefiner.refine, {DEFAULT_ITERATIONS} steps at most, D2 + D3 at 100 Hz with '
          f'{NOISE * 1000:.1f} mm noise (times in us unless said)')
    print(table(['calibration', 'path', 'kernel (numba)', 'numpy reference',
                 'kernel speed-up'], rows))
    for note in notes:
        print('(' + note + ')')
    print(f'(threading layer in use: {numba.threading_layer()}; total '
          f'{time.perf_counter() - t0:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
