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
Benchmark of the retargeting methods, optionally side by side with dex-retargeting.

Usage::

    .venv/bin/python benchmarks/bench_retargeting.py [--robots allegro_right leap_right ...]
        [--robot-dir test/data/robot_hands] [--peer-python /tmp/dexvenv/bin/python]
        [--no-reference]

Per robot hand: the human motions (simulated D2 and D3 grasps, truth joint angles through the
default hand's model, 100 Hz; and the synthetic thumb-index pinch of
``keypoints.synthetic_pinch``) are retargeted by the project's task-space and joint-mapping
methods and, with ``--peer-python`` (an interpreter that has ``dex-retargeting``, e.g. a
scratch venv; never the project's), by dex-retargeting's DexPilot optimiser run in that
interpreter as a subprocess on the same motions, the same URDF and the MANO 21-keypoint layout
built from our CoRs and tips (``keypoints.mano21``), rotated into the robot's root frame, with
the same scale factor. Every metric is computed here with the project's FK on the returned
joint values:

* tip error (mm, mean / max): robot fingertip vs the scaled human tip ``s R h + t`` (the
  project's alignment, ``task_space.align_hands``), all fingers and frames of D2 + D3;
* pinch (%): of the pinch-motion frames where the human thumb and index tips are < 10 mm
  apart, those where the robot's are < 15 mm apart;
* limits: joint values beyond the URDF position limits by more than 1e-6 rad (count) and the
  largest excess (rad);
* step (rad): largest joint change between consecutive frames (after the first 10);
* time (ms per frame, median / p99), measured around each method's per-frame call; the
  task-space method runs twice, compiled (``retargeting.fk_kernel``: FK and solve, the
  default) and as its numpy reference (``--no-reference`` skips it), taking turns frame
  by frame, and a last line per
  robot gives the ratios of the medians measured in this run (the machine may be shared:
  compare ratios, not absolute times across runs; the peer runs in its own process, not
  interleaved) and the largest command difference between the two (from the same start,
  the trajectories drift apart by round-off only);
* open (rad): the flat human hand (S1) after a held fist, a held spread hand and a held
  flat hand (0.5 s each, then 0.5 s flat): the largest ``|q - rest|`` of any joint at the end
  of the flat holds (target <= 0.1);
* fist (%): a held human fist (0.5 s): for the least flexed robot finger, its joints' travel
  from ``rest`` as a share of their range in that direction (joints that move < 0.05 rad,
  such as spreads, not counted; target >= 40).

Then the lag of the input smoothing (``retargeting.smoothing``, the configurations' default
One-Euro filter) at a 100 Hz input: on the D2 + D3 joint angles, the delay (ms) that best
aligns the filtered angles with the raw ones (cross-correlation of the speeds, sub-sample by
parabolic fit), and the residual jitter of a held hand with 0.5 deg of noise.
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
URDFS = {
    'allegro': 'allegro_hand/allegro_hand_{side}.urdf',
    'leap': 'leap_hand/leap_hand_{side}.urdf',
    'svh': 'schunk_svh_hand/schunk_svh_hand_{side}.urdf',
    'shadow': 'shadow_hand/shadow_hand_{side}.urdf',
}
#: dex-retargeting DexPilot wrist links (from its shipped teleop configs).
PEER_WRIST = {'allegro': 'wrist', 'leap': 'base', 'svh': '{side}_hand_base_link',
              'shadow': 'palm'}
RATE = 100.0


def _motions(cal):
    from hand_kinematics.retargeting.keypoints import human_from_q, synthetic_pinch
    from hand_kinematics.simulator import simulate
    grasp = np.concatenate([simulate(t, side=cal.side, duration=6.0, rate=RATE, seed=1).q
                            for t in ('D2', 'D3')])
    return {'grasp': human_from_q(cal, grasp),
            'pinch': human_from_q(cal, synthetic_pinch(cal, rate=RATE))}


#: Held human postures (rad, JOINTS names): a fist with the thumb across, fingers spread.
FIST = {'thumb_cmc_abd': 0.6, 'thumb_cmc_flex': 0.6, 'thumb_mcp_flex': 0.6,
        'thumb_ip_flex': 0.8}
for _d in ('index', 'middle', 'ring', 'little'):
    FIST.update({f'{_d}_mcp_flex': 1.3, f'{_d}_pip_flex': 1.5, f'{_d}_dip_flex': 1.0})
SPREAD = {'index_mcp_abd': -0.3, 'middle_mcp_abd': 0.1, 'ring_mcp_abd': 0.2,
          'little_mcp_abd': 0.35, 'thumb_cmc_abd': 0.8}
HOLD = 0.5


def _posture(**values):
    from hand_kinematics.model.names import JOINTS
    q = np.zeros(len(JOINTS))
    for name, value in values.items():
        q[JOINTS.index(name)] = value
    return q


def _holds(rt, cal):
    """Return (open, fist): the flat-hand posture error after holds, the fist flexion."""
    from hand_kinematics.retargeting.keypoints import human_from_q
    rh = rt.robot
    n = int(HOLD * RATE)
    flat = human_from_q(cal, _posture())
    rt.reset()
    worst = 0.0
    fist_q = None
    for before in (_posture(**FIST), _posture(**SPREAD), _posture()):
        held = human_from_q(cal, before)
        for _ in range(n):
            q = rt.retarget(held)
        if fist_q is None:
            fist_q = q.copy()
        for _ in range(n):
            q = rt.retarget(flat)
        worst = max(worst, float(np.abs(q - rh.rest).max()))
    m = rh.model
    travel = fist_q - rh.rest
    room = np.where(travel >= 0, m.upper - rh.rest, rh.rest - m.lower)
    shares = []
    for f in rh.fingers:
        joints = rh.finger_joints[f.name] & (np.abs(travel) >= 0.05)
        if joints.any():
            shares.append(np.abs(travel[joints]).sum() / room[joints].sum())
        else:
            shares.append(0.0)
    return worst, float(min(shares) * 100)


def smoothing_lag(cal):
    """Print the default input filter's lag (ms, 100 Hz) and its noise reduction."""
    from hand_kinematics.retargeting.smoothing import OneEuroFilter, SMOOTHING_DEFAULTS
    from hand_kinematics.simulator import simulate
    q = np.concatenate([simulate(t, side=cal.side, duration=6.0, rate=RATE, seed=1).q
                        for t in ('D2', 'D3')])
    f = OneEuroFilter(SMOOTHING_DEFAULTS, q.shape[1])
    y = np.array([f(row, i / RATE) for i, row in enumerate(q)])
    v, w = np.diff(q, axis=0), np.diff(y, axis=0)
    lags = np.arange(0, 30)
    score = np.array([np.sum(v[:len(v) - k] * w[k:]) for k in lags])
    k = int(score.argmax())
    if 0 < k < len(lags) - 1:    # parabolic refinement of the peak
        a, b, c = score[k - 1:k + 2]
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    rng = np.random.default_rng(2)
    held = 0.4 + rng.normal(scale=np.radians(0.5), size=(500, q.shape[1]))
    f.reset()
    yh = np.array([f(row, i / RATE) for i, row in enumerate(held)])
    s = SMOOTHING_DEFAULTS
    print(f'input smoothing (One-Euro min_cutoff {s.min_cutoff:g} Hz, beta {s.beta:g}, '
          f'd_cutoff {s.d_cutoff:g} Hz) at {RATE:g} Hz: lag {k * 1e3 / RATE:.1f} ms on D2+D3; '
          f'held-hand jitter {np.degrees(held[100:].std()):.2f} -> '
          f'{np.degrees(yh[100:].std()):.2f} deg')


def _run_ours(rts, human):
    """
    Retarget ``human`` with each retargeter of ``rts``; return [(q, times)], one per.

    The retargeters take turns frame by frame, so that a shared machine's load falls on all
    of them alike and the ratios of their times are fair.
    """
    for rt in rts:
        rt.reset()
    q = [np.empty((len(human), rt.robot.model.n)) for rt in rts]
    times = [np.empty(len(human)) for _ in rts]
    for i in range(len(human)):
        frame = human.frame(i)
        for k, rt in enumerate(rts):
            t0 = time.perf_counter()
            q[k][i] = rt.retarget(frame)
            times[k][i] = time.perf_counter() - t0
    return list(zip(q, times))


def _metrics(rh, align, q_grasp, q_pinch, human, times):
    from hand_kinematics.model.names import DIGITS
    s, R, t = align
    idx = [DIGITS.index(f.human) for f in rh.fingers]
    names = [f.name for f in rh.fingers]
    tips = np.array([rh.tips(x) for x in q_grasp])
    target = s * human['grasp'].tips[:, idx] @ R.T + t
    err = np.linalg.norm(tips - target, axis=2) * 1e3
    hp = human['pinch'].tips
    pinched = np.linalg.norm(hp[:, 1] - hp[:, 0], axis=1) < 0.010
    ptips = np.array([rh.tips(x) for x in q_pinch])
    d_r = np.linalg.norm(ptips[:, names.index('index')] - ptips[:, names.index('thumb')],
                         axis=1)
    both = np.concatenate([q_grasp, q_pinch])
    m = rh.model
    excess = np.maximum(m.lower - both, both - m.upper)
    beyond = int((excess > 1e-6).sum())
    step = max(np.abs(np.diff(q_grasp[10:], axis=0)).max(),
               np.abs(np.diff(q_pinch[10:], axis=0)).max())
    return {
        'tip_mean': float(np.nanmean(err)), 'tip_max': float(np.nanmax(err)),
        'pinch': float((d_r[pinched] < 0.015).mean() * 100), 'beyond': beyond,
        'excess': float(max(excess.max(), 0.0)),
        'step': float(step), 'ms_med': float(np.median(times) * 1e3),
        'ms_p99': float(np.percentile(times, 99) * 1e3), 'nan': int(np.isnan(both).sum()),
    }


def _run_peer(python, rh, kind, side, urdf, align, human):
    from hand_kinematics.retargeting.keypoints import mano21
    s, R, _ = align
    Rb = rh.points._Rb          # root_R_base of the configured base link
    rot = Rb @ R                # {BH} -> robot root frame
    with tempfile.TemporaryDirectory(prefix='bench_peer_') as tmp:
        inp = Path(tmp) / 'in.npz'
        out = Path(tmp) / 'out.npz'
        meta = {
            'urdf': str(urdf), 'wrist': PEER_WRIST[kind].format(side=side),
            'tips': [f.tip_link for f in rh.fingers], 'scale': float(s),
            'joints': list(rh.joint_names), 'motions': list(human),
        }
        arrays = {k: mano21(h) @ rot.T for k, h in human.items()}
        np.savez(inp, meta=json.dumps(meta), **arrays)
        res = subprocess.run([python, __file__, '--peer-worker', str(inp), str(out)],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f'peer failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}')
        data = np.load(out)
        return ({k: data[f'q_{k}'] for k in human},
                np.concatenate([data[f't_{k}'] for k in human]))


def peer_worker(inp, out):
    """Run dex-retargeting's DexPilot on the keypoints of ``inp`` (in the peer interpreter)."""
    from dex_retargeting.retargeting_config import RetargetingConfig
    data = np.load(inp)
    meta = json.loads(str(data['meta']))
    cfg = RetargetingConfig.from_dict({
        'type': 'DexPilot', 'urdf_path': meta['urdf'], 'wrist_link_name': meta['wrist'],
        'finger_tip_link_names': meta['tips'], 'scaling_factor': meta['scale'],
        'target_joint_names': meta['joints'], 'low_pass_alpha': 0.2,
    })
    result = {}
    for motion in meta['motions']:
        retargeting = cfg.build()
        names = retargeting.joint_names
        col = [names.index(j) for j in meta['joints']]
        indices = retargeting.optimizer.target_link_human_indices
        keypoints = data[motion]
        q = np.empty((len(keypoints), len(col)))
        times = np.empty(len(keypoints))
        for i, kp in enumerate(keypoints):
            ref = kp[indices[1]] - kp[indices[0]]
            t0 = time.perf_counter()
            qpos = retargeting.retarget(ref)
            times[i] = time.perf_counter() - t0
            q[i] = qpos[col]
        result[f'q_{motion}'] = q
        result[f't_{motion}'] = times
    np.savez(out, **result)
    return 0


ROW = ('{robot:<14} {method:<24} {tip_mean:>8.1f} {tip_max:>8.1f} {pinch:>8.1f} {beyond:>7d} '
       '{excess:>9.1e} {step:>7.3f} {ms_med:>8.3f} {ms_p99:>8.3f} {open:>7} {fist:>6}')


def main(argv=None):
    """Run the benchmark and print the table; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+',
                        default=[f'{r}_{s}' for r in URDFS for s in ('right', 'left')])
    parser.add_argument('--robot-dir', default=str(REPO / 'test' / 'data' / 'robot_hands'))
    parser.add_argument('--peer-python', default=None,
                        help='interpreter with dex-retargeting installed (else: not run)')
    parser.add_argument('--no-reference', action='store_true',
                        help='skip the task-space run on the numpy reference')
    parser.add_argument('--peer-worker', nargs=2, metavar=('IN', 'OUT'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.peer_worker:
        return peer_worker(*args.peer_worker)
    from hand_kinematics.identification import default_calibration
    from hand_kinematics.retargeting import load_robot_hand, make_retargeter
    from hand_kinematics.retargeting.task_space import align_hands
    from hand_kinematics.retargeting.keypoints import human_from_q
    from hand_kinematics.tools import machine_description
    print(f'machine: {machine_description()}')
    header = (f'{"robot":<14} {"method":<24} {"tip mean":>8} {"tip max":>8} {"pinch %":>8} '
              f'{"beyond":>7} {"excess":>9} {"step":>7} {"ms med":>8} {"ms p99":>8} '
              f'{"open":>7} {"fist %":>6}')
    print('tip error (mm) vs the scaled human tips; pinch: robot < 15 mm when human < 10 mm; '
          'beyond: joint values > 1e-6 rad outside the limits, excess: the largest (rad); '
          'step: max joint change per frame (rad, 100 Hz); open: flat hand after holds, '
          'max |q - rest| (rad, target <= 0.1); fist: least flexed finger (% of range, '
          'target >= 40)')
    print(header)
    print('-' * len(header))
    cals = {}
    for robot in args.robots:
        kind, side = robot.rsplit('_', 1)
        urdf = Path(args.robot_dir) / URDFS[kind].format(side=side)
        rh = load_robot_hand(robot, urdf)
        if side not in cals:
            cals[side] = default_calibration(side=side)
        cal = cals[side]
        human = _motions(cal)
        align = align_hands(rh, human_from_q(cal, np.zeros(26)))
        # (label, retargeters run side by side): the task-space method compiled and its
        # numpy reference (FK and solver) take turns frame by frame.
        runs = [('task_space', [make_retargeter(rh, 'task_space', cal)]),
                ('joint_mapping', [make_retargeter(rh, 'joint_mapping', cal)])]
        if not args.no_reference and rh.points.kernel == 'numba':
            ref = load_robot_hand(robot, urdf, kernel='numpy')
            runs[0][1].append(make_retargeter(ref, 'task_space', cal))
        medians, commands = {}, {}
        for method, rts in runs:
            grasp = _run_ours(rts, human['grasp'])
            pinch = _run_ours(rts, human['pinch'])
            for k, rt in enumerate(rts):
                label = method if k == 0 else f'{method} numpy'
                (qg, tg), (qp, tp) = grasp[k], pinch[k]
                m = _metrics(rh, align, qg, qp, human, np.concatenate([tg, tp]))
                worst, fist = _holds(rt, cal)
                medians[label], commands[label] = m['ms_med'], np.concatenate([qg, qp])
                print(ROW.format(robot=robot, method=f'ours {label}', open=f'{worst:.3f}',
                                 fist=f'{fist:.0f}', **m))
        if args.peer_python:
            q, times = _run_peer(args.peer_python, rh, kind, side, urdf, align, human)
            m = _metrics(rh, align, q['grasp'], q['pinch'], human, times)
            medians['dex-retargeting'] = m['ms_med']
            print(ROW.format(robot=robot, method='dex-retargeting DexPilot', open='-',
                             fist='-', **m))
        else:
            print(f'{robot:<14} {"dex-retargeting":<24} peer not run (give --peer-python)')
        ours = medians['task_space']
        parts = [f'task_space ({rh.points.kernel}) median {ours:.3f} ms']
        if 'task_space numpy' in medians:
            same = np.abs(commands['task_space'] - commands['task_space numpy']).max()
            parts.append(f'numpy reference {medians["task_space numpy"] / ours:.2f}x slower '
                         f'(same commands: max |dq| {same:.1e} rad)')
        if 'dex-retargeting' in medians:
            parts.append(f'dex-retargeting {medians["dex-retargeting"] / ours:.2f}x slower')
        print(f'{robot:<14} same-run speed: ' + '; '.join(parts))
        sys.stdout.flush()
    smoothing_lag(next(iter(cals.values())))
    return 0


if __name__ == '__main__':
    sys.exit(main())
