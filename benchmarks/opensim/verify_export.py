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
Verify the OpenSim export with real OpenSim: the files a user gets, through OpenSim's own tools.

Run with the OpenSim venv (``bash benchmarks/opensim/setup_venv.sh`` once)::

    .venv-opensim/bin/python benchmarks/opensim/verify_export.py [--quick] [--side left]

1. A simulated subject is identified (table method, noise-free S1) and saved; the tool
   (``hand_kinematics_tool opensim --ik-setup``) writes the ``.osim`` and an IK setup.
2. ``opensim.Model(path).initSystem()`` loads the model; its forward kinematics is compared
   with ``pipeline.model_forward`` (q = 0 and 20 random postures within the URDF limits; the
   20 chain markers and the BH cluster).
3. A D2 grasp (100 Hz, 0.5 mm marker noise, BTx missing in some frames) is written with
   ``write_trc`` (mm) and solved by OpenSim's ``InverseKinematicsTool`` from that setup file.
4. The same trial goes through ``HandPipeline`` (refined, as ``process`` does by default, and
   the closed form); our q is written with ``write_mot`` and read back by OpenSim.
5. OpenSim's q against our q by coordinate name: the RMS over all 26 joints and frames must
   be within ``TARGET_DEG`` (0.5 deg) for the refined pipeline; the exit status is 1 if not,
   or if the model does not load or its markers differ from ours by more than 1e-6 m.
"""

import argparse
import os
import sys
import tempfile
import time

for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS', 'NUMBA_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from hand_kinematics.calibration import save_calibration  # noqa: E402
from hand_kinematics.identification import identify  # noqa: E402
from hand_kinematics.io.opensim_files import (  # noqa: E402
    JointMotion, MarkerTrajectories, write_mot, write_trc)
from hand_kinematics.model.names import DIGITS, JOINTS, landmark_index  # noqa: E402
from hand_kinematics.pipeline import HandPipeline  # noqa: E402
from hand_kinematics.refinement import DEFAULT_ITERATIONS  # noqa: E402
from hand_kinematics.simulator import DEFAULT_HAND_LENGTH, simulate  # noqa: E402
from hand_kinematics.tools import cmd_opensim, machine_description, rms_max  # noqa: E402
from hand_kinematics.tools import text_table as table  # noqa: E402
from hand_kinematics.urdf import joint_limits  # noqa: E402
import numpy as np  # noqa: E402
import opensim as osim  # noqa: E402
from osim_model import check_equivalence, HandModel  # noqa: E402

#: Target of issue 14: OpenSim IK on the exported model and .trc reproduces our q.
TARGET_DEG = 0.5
EQUIVALENCE_TOLERANCE = 1e-6
NOISE = 0.0005
RATE = 100.0


def opensim_table(path):
    """Return ``(time (N,), {column: values (N,)})`` of a .mot/.sto read by OpenSim."""
    tab = osim.TimeSeriesTable(path)
    times = np.array([tab.getIndependentColumn()[i] for i in range(tab.getNumRows())])
    cols = {}
    for k in range(tab.getNumColumns()):
        label = tab.getColumnLabel(k)
        col = tab.getDependentColumnAtIndex(k)
        cols[label] = np.array([col[i] for i in range(col.size())])
    return times, cols


def digit_rms(dq):
    """Return the RMS (deg) of ``dq`` (N, 26) per digit, ``DIGITS`` order."""
    return [rms_max(dq[:, [k for k, n in enumerate(JOINTS) if n.startswith(d + '_')]])[0]
            for d in DIGITS]


def main(argv=None):
    """Run the verification and print the tables; return 0 if every check passes."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='2 s of data (default 10 s)')
    parser.add_argument('--side', choices=('right', 'left'), default='right')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--keep', metavar='DIR', default=None,
                        help='write the files to DIR (kept) instead of a temporary folder')
    args = parser.parse_args(argv)
    t_start = time.perf_counter()
    duration = 2.0 if args.quick else 10.0
    print('hand_kinematics OpenSim export, verified with OpenSim', osim.__version__)
    print('machine:', machine_description())
    hl = DEFAULT_HAND_LENGTH
    s1 = simulate('S1', side=args.side, duration=0.5, rate=RATE, noise=0.0,
                  seed=args.seed + 100, hand_length=hl)
    cal = identify(s1.markers, hl, side=args.side)
    trial = simulate('D2', side=args.side, duration=duration, rate=RATE, noise=NOISE,
                     seed=args.seed, hand_length=hl)
    markers = np.array(trial.markers)
    gap = slice(10, 20)
    markers[gap, landmark_index('BTx')] = np.nan   # blank fields in the .trc
    n = len(trial.time)
    print(f'subject: simulated {args.side} hand, table identification from a noise-free S1; '
          f'trial D2 {duration:g} s at {RATE:g} Hz = {n} frames, {NOISE * 1000:g} mm noise, '
          f'seed {args.seed}; BTx missing in frames {gap.start}-{gap.stop - 1}\n')
    ok = True
    with tempfile.TemporaryDirectory(prefix='hk_osim_verify_') as tmp:
        folder = args.keep or tmp
        os.makedirs(folder, exist_ok=True)
        paths = {k: os.path.join(folder, v) for k, v in (
            ('cal', 'calib.yaml'), ('osim', 'subject.osim'), ('setup', 'ik_setup.xml'),
            ('trc', 'd2.trc'), ('ik', 'subject_ik.mot'), ('ours', 'ours.mot'))}
        save_calibration(cal, paths['cal'])
        command = ['opensim', '--calibration', paths['cal'], '--output', paths['osim'],
                   '--ik-setup', paths['setup'], '--trc', paths['trc']]
        print('$ hand_kinematics_tool ' + ' '.join(command))
        # The subcommand itself (the whole CLI imports modules this venv lacks, e.g. lxml).
        sub = argparse.ArgumentParser(prog='hand_kinematics_tool opensim')
        cmd_opensim.add_arguments(sub)
        status = cmd_opensim.run(sub.parse_args(command[1:]))
        if status != 0:
            print(f'FAILED: the tool exited with {status}')
            return 1

        # a. The model loads and equals our model.
        model = osim.Model(paths['osim'])
        model.initSystem()
        print(f'\na. opensim.Model(...).initSystem(): {model.getNumCoordinates()} coordinates, '
              f'{model.getNumBodies()} bodies, {model.getMarkerSet().getSize()} markers')
        limits = joint_limits()
        rng = np.random.default_rng(args.seed)
        postures = np.vstack([np.zeros((1, len(JOINTS))),
                              [[rng.uniform(*limits[j]) for j in JOINTS] for _ in range(20)]])
        worst = check_equivalence(HandModel(cal, 'free'), postures)
        ok &= worst <= EQUIVALENCE_TOLERANCE
        print(f'   forward kinematics vs pipeline.model_forward, {len(postures)} postures: '
              f'max marker distance {worst:.2e} m '
              f'({"ok" if worst <= EQUIVALENCE_TOLERANCE else "FAILED"})')

        # b. OpenSim's IK tool from the written setup on the written .trc.
        write_trc(paths['trc'], MarkerTrajectories(trial.time, markers), units='mm')
        # Paths in the setup are relative to its folder: run from there, as opensim-cmd does.
        cwd = os.getcwd()
        os.chdir(folder)
        try:
            tool = osim.InverseKinematicsTool(os.path.basename(paths['setup']))
            t0 = time.perf_counter()
            tool.run()
            ik_seconds = time.perf_counter() - t0
        finally:
            os.chdir(cwd)
        ik_time, ik_cols = opensim_table(paths['ik'])
        names = [f'{cal.side[0]}h_{j}' for j in JOINTS]
        q_osim = np.radians(np.stack([ik_cols[c] for c in names], axis=1))
        print(f'\nb. InverseKinematicsTool(ik_setup.xml).run(): {len(ik_time)} frames in '
              f'{ik_seconds:.1f} s (accuracy {tool.get_accuracy():g})')

        # c. Ours, written as .mot and read back by OpenSim.
        rows, per_digit = [], []
        for label, steps in (('refined', DEFAULT_ITERATIONS), ('closed form', 0)):
            result = HandPipeline(cal, refine_steps=steps).process(markers)
            if steps:
                dropped = write_mot(paths['ours'], JointMotion(trial.time, result.q,
                                                               result.bh2w, cal.side))
                _, ours_cols = opensim_table(paths['ours'])
                back = np.radians(np.stack([ours_cols[c] for c in names], axis=1))
                valid = np.isfinite(result.q).all(axis=1)
                err = float(np.abs(back - result.q[valid]).max()) if dropped == 0 else np.nan
                print(f'\nc. write_mot of our q read back by OpenSim (TimeSeriesTable): '
                      f'{len(back)} frames, columns = the model coordinates, largest '
                      f'difference {np.degrees(err):.1e} deg')
                storage = osim.Storage(paths['ours'])
                print(f'   opensim.Storage (the GUI reader): {storage.getSize()} rows, '
                      f'inDegrees {storage.isInDegrees()}')
            if len(ik_time) != n or np.abs(ik_time - trial.time).max() > 1e-9:
                print('FAILED: OpenSim did not solve every frame of the trial')
                return 1
            dq = np.degrees(q_osim - result.q)
            rms, mx = rms_max(dq)
            truth_rms = rms_max(np.degrees(result.q - trial.q))[0]
            passed = rms <= TARGET_DEG
            if steps:
                ok &= passed
            rows.append([f'ours {label} vs OpenSim IK', rms, mx, truth_rms,
                         ('met' if passed else 'NOT met') if steps else '(reference)'])
            per_digit.append([f'ours {label}'] + digit_rms(dq))
        osim_truth = rms_max(np.degrees(q_osim - trial.q))[0]
        print(f'\nd. OpenSim q against our q (all 26 coordinates, all {n} frames; deg)')
        print(table(['comparison', 'RMS deg', 'max deg', 'ours vs truth RMS deg',
                     f'target <= {TARGET_DEG} deg'], rows))
        print(f'(OpenSim vs the simulator truth: {osim_truth:.3f} deg RMS; the IK objective is '
              'the 23 modelled markers at weight 1, BTx/BTy at 0: the objective of the refined '
              'pipeline)')
        print('\nRMS (deg) of OpenSim q - our q per digit')
        print(table(['path', *DIGITS], per_digit))
        if args.keep:
            print(f'\n(files kept in {folder})')
    print(f'\nverdict: {"PASS" if ok else "FAIL"} (total {time.perf_counter() - t_start:.1f} s)')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
