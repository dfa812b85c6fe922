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
r"""
``hand_kinematics_tool retarget``: offline teleoperation demo (see docs/retargeting.md).

Simulates a task, identifies the subject from a simulated S1 trial, processes the markers,
retargets every frame to the robot and writes a picture sequence of the human skeleton
(CoRs and tips, scaled and rotated into the robot's palm frame by the task-space alignment)
beside the robot skeleton (its link origins from the palm to each fingertip)::

    hand_kinematics_tool retarget --robot allegro_right \\
        --robot-urdf test/data/robot_hands/allegro_hand/allegro_hand_right.urdf \\
        --task D2 --method task_space --output out/

Writes ``retarget_<robot>_<task>.gif`` (matplotlib's PillowWriter, when Pillow is installed)
or ``frame_NNNN.png`` files otherwise (``--png`` forces them), plus ``joints.csv`` with the
robot commands (rad).
"""

import logging
from pathlib import Path

import numpy as np

HELP = 'retarget a simulated task to a robot hand and draw both hands (GIF or PNGs)'

_LOG = logging.getLogger(__name__)


def add_arguments(parser):
    """Add the arguments of ``retarget`` to an ``argparse`` (sub)parser."""
    parser.add_argument('--robot', required=True,
                        help='retargeting configuration: allegro_right, leap_left, svh_right, '
                             '... or a YAML path')
    parser.add_argument('--robot-urdf', required=True, metavar='ROBOT.urdf',
                        help="the robot hand's URDF")
    parser.add_argument('--task', default='D2', help='simulated task (S1 S2 D1 D2 D3)')
    parser.add_argument('--method', default='task_space',
                        choices=('task_space', 'joint_mapping'))
    parser.add_argument('--duration', type=float, default=None, help='task duration (s)')
    parser.add_argument('--rate', type=float, default=50.0, help='sample rate (Hz)')
    parser.add_argument('--frames', type=int, default=40,
                        help='pictures to draw (evenly spaced over the trial)')
    parser.add_argument('--png', action='store_true', help='write PNG files, not a GIF')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--output', '-o', required=True, metavar='DIR', help='output folder')


def _digit_chains(human_kp):
    """Human polylines: wrist + per digit its CoRs and tip, from a MANO 21 array (21, 3)."""
    return [np.vstack([human_kp[0], human_kp[1 + 4 * d:5 + 4 * d]]) for d in range(5)]


def _robot_chains(rh, q):
    """Robot polylines: link origins from the base link to every fingertip, (k, 3) each."""
    model = rh.model
    T = model.link_transforms(q)
    base = rh.config.base_link
    Tb = np.linalg.inv(T[base])
    chains = []
    for f in rh.fingers:
        link, pts = f.tip_link, []
        while True:
            pts.append((Tb @ T[link])[:3, 3])
            if link in (base, model.root):
                break
            link = model._by_child[link].parent
        chains.append(np.array(pts[::-1]))
    return chains


def _draw(fig, human_chains, robot_chains, title, limits):
    fig.clear()
    for k, (chains, name, colour) in enumerate(((human_chains, 'human (scaled)', 'tab:blue'),
                                               (robot_chains, 'robot', 'tab:orange'))):
        ax = fig.add_subplot(1, 2, k + 1, projection='3d')
        for c in chains:
            c = c[np.isfinite(c).all(axis=1)]
            ax.plot(c[:, 0], c[:, 1], c[:, 2], '-o', color=colour, markersize=3)
        lo, hi = limits
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(hi - lo)
        ax.set_title(name)
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        ax.set_zlabel('z (m)')
        ax.view_init(elev=20, azim=-150)
    fig.suptitle(title)


def run(args):
    """Simulate, identify, process, retarget and draw; return 0."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from hand_kinematics.identification import identify
    from hand_kinematics.pipeline import HandPipeline
    from hand_kinematics.retargeting import load_robot_hand, make_retargeter
    from hand_kinematics.retargeting.keypoints import human_from_q, mano21
    from hand_kinematics.retargeting.task_space import align_hands
    from hand_kinematics.simulator import simulate, TASKS

    if args.task not in TASKS:
        raise ValueError(f'unknown task {args.task!r} (one of {list(TASKS)})')
    if args.frames < 1:
        raise ValueError('--frames must be >= 1')
    rh = load_robot_hand(args.robot, args.robot_urdf)
    side = rh.config.side
    s1 = simulate('S1', side=side, duration=1.0, rate=args.rate, seed=args.seed)
    cal = identify(s1.markers, s1.hand_length, side, offsets=s1.offsets)
    trial = simulate(args.task, side=side, duration=args.duration, rate=args.rate,
                     seed=args.seed + 1)
    q_human = HandPipeline(cal).process(trial.markers).q
    human = human_from_q(cal, q_human)
    rt = make_retargeter(rh, args.method, cal)
    q_robot = np.atleast_2d(rt.retarget(human))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    header = 'time,' + ','.join(rh.joint_names)
    np.savetxt(out / 'joints.csv', np.column_stack([trial.time, q_robot]), delimiter=',',
               header=header, comments='')
    s, R, t = align_hands(rh, human_from_q(cal, np.zeros(26)))
    kp = mano21(human) * s @ R.T + t
    picks = np.unique(np.linspace(0, len(q_robot) - 1, args.frames).round().astype(int))
    robots = [_robot_chains(rh, q_robot[i]) for i in picks]
    humans = [_digit_chains(kp[i]) for i in picks]
    pts = np.vstack([np.vstack(c) for c in robots + humans])
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0) - 0.01, pts.max(axis=0) + 0.01
    fig = plt.figure(figsize=(10, 5))
    name = f'{rh.config.name}, {args.method}, task {args.task}'
    try:
        from matplotlib.animation import PillowWriter
        import PIL  # noqa: F401 - PillowWriter needs it
        gif = not args.png
    except ImportError:
        gif = False
    if gif:
        path = out / f'retarget_{rh.config.name}_{args.task}.gif'
        writer = PillowWriter(fps=max(1, min(20, int(args.frames / 4))))
        with writer.saving(fig, str(path), dpi=80):
            for k, i in enumerate(picks):
                _draw(fig, humans[k], robots[k], f'{name}, t = {trial.time[i]:.2f} s',
                      (lo, hi))
                writer.grab_frame()
        print(f'wrote {path} ({len(picks)} frames) and {out / "joints.csv"}')
    else:
        for k, i in enumerate(picks):
            _draw(fig, humans[k], robots[k], f'{name}, t = {trial.time[i]:.2f} s', (lo, hi))
            fig.savefig(out / f'frame_{k:04d}.png', dpi=80)
        print(f'wrote {len(picks)} PNG files and joints.csv to {out}')
    plt.close(fig)
    return 0
