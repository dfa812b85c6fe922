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
Time ``HandPipeline.process``: batch throughput and single-frame latency, one core.

Run with ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python3 benchmarks/bench_pipeline_profile.py``
(add ``--profile`` for a cProfile listing of the single-frame path).
"""

import argparse
import cProfile
import pstats
import time

from hand_kinematics.identification import identify
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.simulator import simulate
from hand_kinematics.tools import machine_description
import numpy as np


def main():
    """Print batch frames/s and single-frame median / p99 latency (us)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--frames', type=int, default=20000)
    parser.add_argument('--singles', type=int, default=1000)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--profile', action='store_true')
    args = parser.parse_args()
    print(f'machine: {machine_description()}')
    ref = simulate('S1')
    cal = identify(ref.markers, ref.hand_length, offsets=ref.offsets)
    pipe = HandPipeline(cal)
    m = simulate('D2', duration=40, rate=500).markers[:args.frames]
    pipe.process(m[:100])
    best = np.inf
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        pipe.process(m)
        best = min(best, time.perf_counter() - t0)
    print(f'batch: {len(m)} frames in {best * 1e3:.1f} ms = {len(m) / best:,.0f} frames/s')
    singles = m[:args.singles]
    for frame in singles[:50]:
        pipe.process(frame)
    times = np.empty(len(singles))
    for i, frame in enumerate(singles):
        t0 = time.perf_counter()
        pipe.process(frame)
        times[i] = time.perf_counter() - t0
    print(f'single frame: median {np.median(times) * 1e6:.0f} us, '
          f'p99 {np.percentile(times, 99) * 1e6:.0f} us')
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        for frame in singles[:200]:
            pipe.process(frame)
        prof.disable()
        pstats.Stats(prof).sort_stats('tottime').print_stats(25)


if __name__ == '__main__':
    main()
