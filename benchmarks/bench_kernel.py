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
Compiled kernel against the numpy reference: single frame, batch, compile and start-up.

Run ``.venv/bin/python benchmarks/bench_kernel.py [--quick] [--threads N]``. Both run the
same ``HandPipeline`` (default model: palm fit, one proximal CoR pass, the plausibility
gate) on the same seeded simulator frames (D1-D3, 0.5 mm noise), side by side in one run:

- single frame: ``process`` on one (25, 3) frame per call, median and 99th percentile (us);
- batch: ``process`` on (N, 25, 3), best of several runs (frames/s); the kernel's batch runs
  on numba's threads (``--threads``, default all cores), the reference on one BLAS thread;
- the kernel's cold compile (an empty numba cache) and cached start-up: ``HandPipeline``
  construction in a fresh process, which compiles or loads the kernel (``warm_up``).

Timings are reported against the targets (single frame <= 100 us, batch >= 200,000
frames/s on 2 cores); the benchmark never fails on a timing. It also checks that both give
the same numbers (1e-9), so that the figures compare like with like.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

# One BLAS/OpenMP thread for the reference: set before numpy is imported (hence E402).
for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
             'NUMEXPR_NUM_THREADS', 'VECLIB_MAXIMUM_THREADS'):
    os.environ[_var] = '1'

from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.simulator import simulate  # noqa: E402
from hand_kinematics.tools import machine_description  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
import numpy as np  # noqa: E402

SEED = 11
TARGET_SINGLE_US = 100.0
TARGET_BATCH_FPS = 200_000.0

#: The start-up probe run in a fresh process: imports and loading a calibration file, then
#: the construction of a pipeline, which compiles or loads the kernel (s). Identification
#: is not run there: it builds pipelines of its own.
_STARTUP = """
import sys, time
t0 = time.perf_counter()
from hand_kinematics.calibration import load_calibration
from hand_kinematics.pipeline import HandPipeline
cal = load_calibration(sys.argv[1])
t1 = time.perf_counter()
pipe = HandPipeline(cal, kernel='numba')
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def startup(cache_dir, calibration_file):
    """Return (imports + calibration file, construction) seconds in a fresh process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, '-c', _STARTUP, calibration_file], env=env,
                         check=True, capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def frames(n_target):
    """Return the benchmark's calibration and about ``n_target`` seeded marker frames."""
    s1 = simulate('S1', duration=1.0, rate=50.0, seed=SEED)
    cal = identify(s1.markers, s1.hand_length, offsets=s1.offsets)
    parts = [simulate(task, duration=10.0, rate=100.0, noise=0.0005, seed=SEED + i).markers
             for i, task in enumerate(('D1', 'D2', 'D3'))]
    markers = np.concatenate(parts)
    reps = max(1, -(-n_target // len(markers)))
    return cal, np.ascontiguousarray(np.concatenate([markers] * reps)[:n_target])


def single_us(pipe, markers, calls):
    """Return the median and 99th percentile (us) of one-frame ``process`` calls."""
    times = np.empty(calls)
    for i in range(calls):
        frame = markers[i % len(markers)]
        t0 = time.perf_counter()
        pipe.process(frame)
        times[i] = time.perf_counter() - t0
    return np.median(times) * 1e6, np.percentile(times, 99) * 1e6


def batch_fps(pipe, markers, runs, out=None):
    """Return the best frames/s of ``runs`` batch ``process`` calls (into ``out`` if given)."""
    into = {} if out is None else {'out': out}
    best = np.inf
    for _ in range(runs):
        t0 = time.perf_counter()
        pipe.process(markers, **into)
        best = min(best, time.perf_counter() - t0)
    return len(markers) / best


def serial_cpu_us(pipe, markers, runs):
    """
    Return the kernel's serial batch per frame (us) on this thread's CPU clock (best).

    The thread's CPU clock is less disturbed by other jobs on a shared machine than the wall
    clock: it is the kernel's own cost per frame on one core.
    """
    from hand_kinematics.kinematics import kernel
    best = np.inf
    for _ in range(runs):
        t0 = time.thread_time()
        kernel._solve_serial(markers, *pipe._constants)
        best = min(best, time.thread_time() - t0)
    return best / len(markers) * 1e6


def same(a, b):
    """Return the largest difference between two HandResults (NaN places must agree)."""
    worst = 0.0
    for name, x in vars(a).items():
        y = getattr(b, name)
        if name == 'fitted' or x is None:
            continue
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if (np.isnan(x) != np.isnan(y)).any():
            return np.inf
        if np.isfinite(y).any():
            worst = max(worst, float(np.nanmax(np.abs(x - y))))
    return worst


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--quick', action='store_true', help='fewer calls and frames')
    parser.add_argument('--no-startup', action='store_true',
                        help='skip the cold compile and cached start-up probes')
    parser.add_argument('--threads', type=int, default=None,
                        help="numba threads of the kernel's batch (default all cores)")
    args = parser.parse_args()
    from hand_kinematics.compiled import kernel_available
    from hand_kinematics.pipeline import HandPipeline
    import numba
    if not kernel_available():
        sys.exit('the compiled kernel is unavailable (see the log): nothing to compare')
    if args.threads:
        numba.set_num_threads(args.threads)
    print(machine_description())
    print(f'numba {numba.__version__}, {numba.get_num_threads()} numba threads '
          f'(threading layer {numba.config.THREADING_LAYER}); load average '
          f'{os.getloadavg()[0]:.2f} at start')
    quick = args.quick
    n_kernel, n_numpy = (20_000, 5_000) if quick else (200_000, 20_000)
    calls_kernel, calls_numpy = (2_000, 300) if quick else (20_000, 2_000)
    runs = 3 if quick else 7

    from hand_kinematics.calibration import save_calibration
    cal, markers = frames(n_kernel)
    cold = warm = (np.nan, np.nan)
    if not args.no_startup:
        with tempfile.TemporaryDirectory() as cache:
            path = os.path.join(cache, 'calibration.yaml')
            save_calibration(cal, path)
            cold = startup(cache, path)
            warm = startup(cache, path)

    fast = HandPipeline(cal, kernel='numba')
    slow = HandPipeline(cal, kernel='numpy')
    check = same(fast.process(markers[:n_numpy]), slow.process(markers[:n_numpy]))
    s_fast = single_us(fast, markers, calls_kernel)
    s_slow = single_us(slow, markers, calls_numpy)
    b_fast = batch_fps(fast, markers, runs)
    b_slow = batch_fps(slow, markers[:n_numpy], max(2, runs // 2))
    out = fast.process(markers)             # outputs to reuse, already touched
    b_into = batch_fps(fast, markers, runs, out)
    out = slow.process(markers[:n_numpy])
    b_into_slow = batch_fps(slow, markers[:n_numpy], max(2, runs // 2), out)
    del out
    cpu = serial_cpu_us(fast, markers[:n_numpy], runs)
    single_ok = 'met' if s_fast[0] <= TARGET_SINGLE_US else 'NOT met'
    batch_ok = 'met' if b_fast >= TARGET_BATCH_FPS else 'NOT met'
    rows = [
        ['single frame, median (us)', f'{s_fast[0]:,.1f}', f'{s_slow[0]:,.1f}',
         f'{s_slow[0] / s_fast[0]:,.1f}x', f'<= {TARGET_SINGLE_US:.0f}: {single_ok}'],
        ['single frame, p99 (us)', f'{s_fast[1]:,.1f}', f'{s_slow[1]:,.1f}',
         f'{s_slow[1] / s_fast[1]:,.1f}x', ''],
        ['batch (frames/s)', f'{b_fast:,.0f}', f'{b_slow:,.0f}', f'{b_fast / b_slow:,.1f}x',
         f'>= {TARGET_BATCH_FPS:,.0f}: {batch_ok}'],
        ['batch into reused outputs, out= (frames/s)', f'{b_into:,.0f}', f'{b_into_slow:,.0f}',
         f'{b_into / b_into_slow:,.1f}x', ''],
        ['kernel serial batch, thread CPU (us/frame)', f'{cpu:,.2f}', '', '',
         f'{1e6 / cpu:,.0f} frames/s per core'],
    ]
    print()
    print(table(['', 'kernel (numba)', 'numpy reference', 'ratio', 'target'], rows))
    print(f'\nbatch: kernel {len(markers):,} frames, reference {n_numpy:,} frames, best of '
          f'{runs} / {max(2, runs // 2)}; single: {calls_kernel:,} / {calls_numpy:,} calls '
          f'on one (25, 3) frame each. Kernel == reference: largest difference {check:.1e} '
          f'on {n_numpy:,} frames.')
    print(f'kernel start-up in a fresh process (HandPipeline construction; imports and '
          f'calibration file {cold[0]:.1f} s before it): cold compile (empty numba cache) '
          f'{cold[1]:.1f} s, from the cache {warm[1]:.2f} s')
    print(f'load average {os.getloadavg()[0]:.2f} at the end')


if __name__ == '__main__':
    main()
