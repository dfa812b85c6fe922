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

The trial is simulated (``--task``) unless one is given: ``--input`` a marker trial (CSV, C3D
or rosbag2, processed as ``process`` does) or ``--result`` a result CSV of ``process``, each
with ``--calibration``; or, for ``--check`` only, ``--joints`` a robot joint CSV (``time`` and
the robot's joint names, as ``joints.csv``: the commands are checked as they are).

``--check``: the safety check (``hand_kinematics.retargeting.safety``; docs/retargeting.md,
"Safety check (``retarget --check``)") instead of the pictures: limit margins
(``--margin``), joint speed against ``min(--max-velocity, URDF)`` and fingertip spheres
(``--tip-radius``), one table each and a verdict line; ``--json FILE`` writes the report as
JSON, ``--output DIR`` (optional with ``--check``) the ``joints.csv`` checked. Exit status 0
when every check passes, ``CHECK_FAILED`` (3) when one fails, 2 for a user error.
"""

import argparse
import json
import logging
import math
from pathlib import Path
from typing import NamedTuple, Optional

from hand_kinematics.io.markers_csv import read_table, select_columns
from hand_kinematics.retargeting import safety
from hand_kinematics.tools.cmd_process import add_label_arguments, load_and_process
import numpy as np

HELP = ('retarget a trial (simulated or recorded) to a robot hand and draw both hands (GIF or '
        'PNGs), or --check its safety')

#: Exit status of ``--check`` when a check fails (0: all passed; 2: a user error).
CHECK_FAILED = 3

_LOG = logging.getLogger(__name__)


def _non_negative(what, unit):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0):
            raise argparse.ArgumentTypeError(f'{what}: expected a number >= 0 ({unit}), '
                                             f'got {text!r}')
        return value
    return parse


def _positive(what, unit):
    def parse(text):
        value = _non_negative(what, unit)(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f'{what}: expected a number > 0 ({unit}), '
                                             f'got {text!r}')
        return value
    return parse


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
    parser.add_argument('--no-smoothing', action='store_true',
                        help="retarget the raw human angles (default: the configuration's "
                             'smoothing, a One-Euro filter, as teleoperation does)')
    parser.add_argument('--frames', type=int, default=40,
                        help='pictures to draw (evenly spaced over the trial)')
    parser.add_argument('--png', action='store_true', help='write PNG files, not a GIF')
    parser.add_argument('--seed', type=int, default=0, help='simulator seed')
    parser.add_argument('--output', '-o', metavar='DIR',
                        help='output folder (required unless --check; with --check it gets '
                             'the joints.csv checked)')
    trial = parser.add_argument_group(
        'recorded trial (instead of --task)',
        'a marker trial or a result CSV with its calibration, or robot joint commands')
    source = trial.add_mutually_exclusive_group()
    source.add_argument('--input', metavar='FILE',
                        help='marker trial: CSV, C3D or rosbag2 (needs --calibration)')
    source.add_argument('--result', metavar='CSV',
                        help='result CSV of `process` (needs --calibration)')
    source.add_argument('--joints', metavar='CSV',
                        help='robot joint commands (rad): time and the robot joint names, as '
                             'the joints.csv written here; --check only')
    trial.add_argument('--calibration', metavar='YAML',
                       help='calibration of the subject (`identify`) for --input / --result')
    trial.add_argument('--topic', metavar='NAME',
                       help='rosbag2 input: the MarkerArray topic (default: the only one)')
    add_label_arguments(trial)
    check = parser.add_argument_group(
        'safety check', 'exit status 0 when every check passes, '
        f'{CHECK_FAILED} when one fails (docs/retargeting.md, "Safety check")')
    check.add_argument('--check', action='store_true',
                       help='check limit margins, joint speed and fingertip contacts instead '
                            'of drawing')
    check.add_argument('--margin', type=_non_negative('--margin', 'rad'),
                       default=safety.DEFAULT_MARGIN, metavar='RAD',
                       help='a frame within RAD of a joint limit fails, except at a rest stop '
                            f'(default {safety.DEFAULT_MARGIN:g} rad; 0: only beyond a limit)')
    check.add_argument('--max-velocity', type=_positive('--max-velocity', 'rad/s'),
                       default=safety.DEFAULT_MAX_VELOCITY, metavar='RAD/S',
                       help="the retargeting node's max_velocity; the limit is the smaller of "
                            'it and the URDF velocity limit (default '
                            f'{safety.DEFAULT_MAX_VELOCITY:g} rad/s)')
    check.add_argument('--tip-radius', type=_non_negative('--tip-radius', 'm'),
                       default=safety.DEFAULT_TIP_RADIUS, metavar='M',
                       help='fingertip sphere radius; two finger tips closer than 2 M fail, '
                            'thumb pinches are counted only (default '
                            f'{safety.DEFAULT_TIP_RADIUS:g} m)')
    check.add_argument('--json', metavar='FILE', help='also write the report as JSON')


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


class Trial(NamedTuple):
    """
    A trial retargeted to the robot (:func:`load_trial`).

    Attributes
    ----------
    time : ndarray, shape (N,)
        s.
    q_robot : ndarray, shape (N, n)
        Robot joint commands (rad), ``robot.joint_names`` order.
    robot : RobotHand
    source : str
        What the trial is, for reports: ``'simulated D2'``, a file name.
    calibration : Calibration or None
        None for ``--joints``.
    human : HumanHand or None
        The human keypoints retargeted; None for ``--joints``.

    """

    time: np.ndarray
    q_robot: np.ndarray
    robot: object
    source: str
    calibration: Optional[object]
    human: Optional[object]


def read_joints_csv(path, joint_names) -> tuple:
    """
    Read robot joint commands: a ``time`` column and one column per robot joint (rad).

    Parameters
    ----------
    path : str or path
        CSV with a header (the ``joints.csv`` this command writes).
    joint_names : sequence of str
        The robot's independent joints; every one must be a column.

    Returns
    -------
    time : ndarray, shape (N,)
        s.
    q : ndarray, shape (N, n)
        rad, ``joint_names`` order.

    Raises
    ------
    ValueError
        Naming the file and the missing columns, or an empty file.

    """
    columns, data = read_table(path, 'joint CSV')
    table = select_columns(path, columns, data, ['time'] + list(joint_names),
                           'the robot joint CSV')
    if not len(table):
        raise ValueError(f'{path}: no frames')
    return table[:, 0].copy(), table[:, 1:].copy()


def load_trial(args) -> Trial:
    """
    Load or simulate the trial of ``args`` and retarget it (``--joints``: read as is).

    Raises
    ------
    ValueError
        For an unknown task, ``--input``/``--result`` without ``--calibration``, a
        calibration of the other side, or an unreadable file (naming it).

    """
    from hand_kinematics.calibration import load_calibration
    from hand_kinematics.identification import identify
    from hand_kinematics.io.results_csv import read_result_csv
    from hand_kinematics.pipeline import HandPipeline
    from hand_kinematics.retargeting import load_robot_hand, make_retargeter
    from hand_kinematics.retargeting.smoothing import HumanSmoother
    from hand_kinematics.simulator import simulate, TASKS

    rh = load_robot_hand(args.robot, args.robot_urdf)
    side = rh.config.side
    if args.joints:
        time, q = read_joints_csv(args.joints, rh.joint_names)
        return Trial(time, q, rh, Path(args.joints).name, None, None)
    if (args.input or args.result) and not args.calibration:
        raise ValueError(f'--{"input" if args.input else "result"} needs --calibration')
    if args.input:
        time, _, result = load_and_process(args.calibration, args.input, args.label_map,
                                           args.topic, label_prefix=args.label_prefix)
        cal, q_human = load_calibration(args.calibration), result.q
        source = Path(args.input).name
    elif args.result:
        table = read_result_csv(args.result)
        if not len(table['time']):
            raise ValueError(f'{args.result}: no frames')
        cal, time, q_human = load_calibration(args.calibration), table['time'], table['q']
        source = Path(args.result).name
    else:
        if args.task not in TASKS:
            raise ValueError(f'unknown task {args.task!r} (one of {list(TASKS)})')
        s1 = simulate('S1', side=side, duration=1.0, rate=args.rate, seed=args.seed)
        cal = identify(s1.markers, s1.hand_length, side, offsets=s1.offsets)
        trial = simulate(args.task, side=side, duration=args.duration, rate=args.rate,
                         seed=args.seed + 1)
        time = trial.time
        q_human = HandPipeline(cal).process(trial.markers).q
        source = f'simulated {args.task} (seed {args.seed + 1})'
    # The human input as teleoperation sees it: smoothed as the configuration says.
    settings = None if getattr(args, 'no_smoothing', False) else rh.config.smoothing
    human = HumanSmoother(cal, settings).smooth(q_human, time)
    rt = make_retargeter(rh, args.method, cal)
    q_robot = np.atleast_2d(rt.retarget(human))
    return Trial(np.asarray(time, dtype=float), q_robot, rh, f'{source}, {args.method}', cal,
                 human)


def write_joints_csv(path, trial: Trial) -> None:
    """Write ``time`` and the robot commands (rad) of ``trial`` as CSV (``joints.csv``)."""
    header = 'time,' + ','.join(trial.robot.joint_names)
    np.savetxt(path, np.column_stack([trial.time, trial.q_robot]), delimiter=',',
               header=header, comments='')


def run_check(args) -> int:
    """Run the safety check, print the report; return 0 (pass) or ``CHECK_FAILED``."""
    trial = load_trial(args)
    report = safety.check_trajectory(trial.robot, trial.time, trial.q_robot,
                                     margin=args.margin, max_velocity=args.max_velocity,
                                     tip_radius=args.tip_radius, source=trial.source)
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        write_joints_csv(out / 'joints.csv', trial)
    if args.json:
        Path(args.json).write_text(json.dumps(report.to_dict(), indent=1) + '\n',
                                   encoding='utf-8')
    print(safety.format_report(report), end='')
    return 0 if report.passed else CHECK_FAILED


def run(args):
    """Retarget and draw (return 0), or ``--check`` (return 0 or ``CHECK_FAILED``)."""
    if args.check:
        return run_check(args)
    if not args.output:
        raise ValueError('--output is required (unless --check)')
    if args.joints:
        raise ValueError('--joints is for --check only (drawing needs the human hand)')
    if args.frames < 1:
        raise ValueError('--frames must be >= 1')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from hand_kinematics.retargeting.keypoints import human_from_q, mano21
    from hand_kinematics.retargeting.task_space import align_hands

    trial = load_trial(args)
    rh, cal, human, q_robot = trial.robot, trial.calibration, trial.human, trial.q_robot
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    write_joints_csv(out / 'joints.csv', trial)
    s, R, t = align_hands(rh, human_from_q(cal, np.zeros(26)))
    kp = mano21(human) * s @ R.T + t
    picks = np.unique(np.linspace(0, len(q_robot) - 1, args.frames).round().astype(int))
    robots = [_robot_chains(rh, q_robot[i]) for i in picks]
    humans = [_digit_chains(kp[i]) for i in picks]
    pts = np.vstack([np.vstack(c) for c in robots + humans])
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0) - 0.01, pts.max(axis=0) + 0.01
    fig = plt.figure(figsize=(10, 5))
    task = args.task if not (args.input or args.result) else Path(args.input or args.result).stem
    name = f'{rh.config.name}, {args.method}, {"task " if task == args.task else ""}{task}'
    try:
        from matplotlib.animation import PillowWriter
        import PIL  # noqa: F401 - PillowWriter needs it
        gif = not args.png
    except ImportError:
        gif = False
    if gif:
        path = out / f'retarget_{rh.config.name}_{task}.gif'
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
