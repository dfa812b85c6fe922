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
"""Retargeting core: robot FK against yourdfpy, joint mapping, task space, pinches, errors."""

import copy
from pathlib import Path

from hand_kinematics.compiled import kernel_available
from hand_kinematics.identification import default_calibration
from hand_kinematics.model.names import DIGITS, JOINTS
from hand_kinematics.retargeting import (
    ConfigError, load_config, load_robot_hand, make_retargeter, METHODS, RobotHand,
    RobotModel, shipped_configs)
from hand_kinematics.retargeting.config import config_from_dict
from hand_kinematics.retargeting.keypoints import human_from_q, mano21, synthetic_pinch
from hand_kinematics.retargeting.task_space import MAX_STEP
from hand_kinematics.simulator import simulate
import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
#: The robot URDFs the tests use, shipped with their licences (test/data/robot_hands/README.md).
ROBOT_DIR = REPO / 'test' / 'data' / 'robot_hands'
URDFS = {
    'allegro': 'allegro_hand/allegro_hand_{side}.urdf',
    'leap': 'leap_hand/leap_hand_{side}.urdf',
    'svh': 'schunk_svh_hand/schunk_svh_hand_{side}.urdf',
    'shadow': 'shadow_hand/shadow_hand_{side}.urdf',
}
SIDES = ('right', 'left')
ROBOTS = [f'{r}_{s}' for r in URDFS for s in SIDES]

#: Fingertip error thresholds on simulated D2/D3 motion (measured: mean 10-20 mm per
#: finger, max 45 mm (LEAP index, D3)); robot hands are not human-shaped, so the floor is the
#: morphology mismatch, not the solver.
TIP_MEAN_TOL = 0.025    # m, mean over fingers and frames
TIP_MAX_TOL = 0.080     # m, any finger, any frame
#: Pinch preservation: human tips < 10 mm apart -> robot tips < 15 mm apart.
HUMAN_PINCH = 0.010
ROBOT_PINCH = 0.015


def urdf_path(robot):
    """Return the URDF path of a shipped configuration name (``allegro_right`` ...)."""
    kind, side = robot.rsplit('_', 1)
    return ROBOT_DIR / URDFS[kind].format(side=side)


@pytest.fixture(scope='module')
def calibrations():
    return {side: default_calibration(side=side) for side in SIDES}


@pytest.fixture(scope='module')
def hands():
    return {robot: load_robot_hand(robot, urdf_path(robot)) for robot in ROBOTS}


def test_shipped_configs():
    assert set(ROBOTS) <= set(shipped_configs())


# ------------------------------------------------------------------------ robot model

@pytest.mark.parametrize('robot', ROBOTS)
def test_fk_equals_yourdfpy(robot):
    import yourdfpy
    path = urdf_path(robot)
    model = RobotModel(path)
    ref = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False,
                             load_collision_meshes=False)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(model.lower, model.upper)
        values = model.all_joint_values(q)
        ref.update_cfg({j: values[j] for j in ref.actuated_joint_names})
        ours = model.link_transforms(q)
        for link in model.links:
            np.testing.assert_allclose(ours[link], ref.get_transform(link, ref.base_link),
                                       atol=1e-9, err_msg=f'{robot} {link}')


@pytest.mark.parametrize('kernel', ['auto', 'numpy'])
@pytest.mark.parametrize('robot', ROBOTS)
def test_jacobian_matches_finite_differences(robot, kernel, hands):
    rh = hands[robot]
    points = rh.model.point_set(rh.points.links, rh.config.base_link, kernel=kernel)
    rng = np.random.default_rng(3)
    q = rng.uniform(rh.model.lower, rh.model.upper)
    pos, jac = points.evaluate(q)
    eps = 1e-6
    num = np.stack([(points.evaluate(q + e * eps)[0] - points.evaluate(q - e * eps)[0])
                    / (2 * eps) for e in np.eye(rh.model.n)], axis=-1)
    np.testing.assert_allclose(jac, num, atol=1e-8)


# ------------------------------------------------------- the compiled FK kernel

#: A small tree with what the shipped hands lack: a prismatic joint, a mimic of a mimic
#: with offsets, a continuous joint, and a base link below a moving joint.
KERNEL_URDF = """<robot name="kernel_cases">
  <link name="root"/><link name="wrist"/><link name="palm"/><link name="a"/><link name="b"/>
  <link name="c"/><link name="d"/><link name="tip"/>
  <joint name="w" type="revolute"><parent link="root"/><child link="wrist"/>
    <origin xyz="0 0 0.05" rpy="0.1 0.2 0.3"/><axis xyz="1 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="fix" type="fixed"><parent link="wrist"/><child link="palm"/>
    <origin xyz="0.01 0.02 0.03" rpy="0 0.5 0"/></joint>
  <joint name="slide" type="prismatic"><parent link="palm"/><child link="a"/>
    <origin xyz="0 0.01 0" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="0" upper="0.05" effort="1" velocity="1"/></joint>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.03 0 0" rpy="0 0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="m1" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.03 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="j1" multiplier="0.7" offset="0.1"/></joint>
  <joint name="m2" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0.02 0 0.01"/><axis xyz="1 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="m1" multiplier="-1.5" offset="0.2"/></joint>
  <joint name="spin" type="continuous"><parent link="d"/><child link="tip"/>
    <origin xyz="0.02 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"""


def _random_q(model, rng):
    """Return q uniform within the limits, and up to 0.5 past them (rad)."""
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi) - 0.5
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi) + 0.5
    return rng.uniform(lo, hi)


@pytest.mark.skipif(not kernel_available(), reason='numba kernel unavailable')
@pytest.mark.parametrize('robot', ROBOTS + ['inspire_right', 'inspire_left', 'kernel_cases'])
def test_fk_kernel_equals_the_numpy_reference(robot, hands, tmp_path):
    # Every shipped robot (the Inspire through its stand-in URDF), every link as a target,
    # in the configured base frame and in the root frame.
    if robot == 'kernel_cases':
        model, bases = RobotModel(KERNEL_URDF), ['palm', None, 'a']
    elif robot.startswith('inspire'):
        model = load_robot_hand(robot, inspire_stand_in(tmp_path)[0]).model
        bases = [load_config(robot).base_link, None]
    else:
        model, bases = hands[robot].model, [hands[robot].config.base_link, None]
    rng = np.random.default_rng(11)
    for base in bases:
        fast = model.point_set(model.links, base, kernel='numba')
        slow = model.point_set(model.links, base, kernel='numpy')
        assert fast.kernel == 'numba' and slow.kernel == 'numpy'
        for _ in range(20):
            q = _random_q(model, rng)
            (p1, j1), (p2, j2) = fast.evaluate(q), slow.evaluate(q)
            assert p1.shape == p2.shape and j1.shape == j2.shape
            np.testing.assert_allclose(p1, p2, rtol=0, atol=1e-9, err_msg=f'{robot} {base}')
            np.testing.assert_allclose(j1, j2, rtol=0, atol=1e-9, err_msg=f'{robot} {base}')
            np.testing.assert_allclose(p2, fast.evaluate_reference(q)[0], rtol=0, atol=0)
    if robot == 'kernel_cases':   # the reference itself on the odd joints: against FD
        points = model.point_set(['tip', 'c'], 'palm', kernel='numba')
        q = _random_q(model, rng)
        eps = 1e-6
        num = np.stack([(points.evaluate(q + e * eps)[0] - points.evaluate(q - e * eps)[0])
                        / (2 * eps) for e in np.eye(model.n)], axis=-1)
        np.testing.assert_allclose(points.evaluate(q)[1], num, atol=1e-8)


def test_fk_kernel_choice_is_checked():
    model = RobotModel(KERNEL_URDF)
    assert model.point_set(['tip'], kernel='numpy').kernel == 'numpy'
    assert model.point_set(['tip']).kernel == ('numba' if kernel_available() else 'numpy')
    with pytest.raises(ValueError, match='kernel must be one of'):
        model.point_set(['tip'], kernel='fortran')


@pytest.mark.skipif(not kernel_available(), reason='numba kernel unavailable')
@pytest.mark.parametrize('robot', [r for r in ROBOTS if r.endswith('_right')])
def test_compiled_task_space_solve_equals_the_reference(robot, motions, calibrations):
    # The compiled solve (fk_kernel.solve_frame) and the numpy reference (solve_reference on
    # the numpy FK), from the same warm start each frame: the same commands. Not to 1e-9 as
    # the FK: the two FKs differ by round-off (1e-16 m), which the damped normal equations
    # (weak posture term, small damping) raise to about 1e-7 rad (measured 7e-8); a
    # different step taken would show as 1e-4 rad or more.
    cal = calibrations['right']
    rts = [make_retargeter(load_robot_hand(robot, urdf_path(robot), kernel=k), 'task_space',
                           cal) for k in ('numba', 'numpy')]
    assert [rt.kernel for rt in rts] == ['numba', 'numpy']
    human = motions['D2']
    worst = 0.0
    for i in range(len(human)):
        q = [rt.retarget(human.frame(i)) for rt in rts]
        worst = max(worst, float(np.abs(q[0] - q[1]).max()))
        rts[1].q = rts[0].q.copy()
    assert worst <= 1e-6, f'{robot}: commands differ by {worst:.2e} rad'


def test_svh_mimic_joints_are_not_commanded(hands):
    rh = hands['svh_right']
    assert len(rh.model.mimic_joints) == 11
    assert not set(rh.joint_names) & set(rh.model.mimic_joints)
    assert len(rh.joint_names) == 9
    values = rh.model.all_joint_values(np.full(9, 0.3))
    master, mult, off = rh.model.mimic_joints['right_hand_j3']
    assert master == 'right_hand_Thumb_Flexion'
    assert values['right_hand_j3'] == pytest.approx(0.3 * mult + off)


# ------------------------------------------------------------------------ joint mapping

MINI_URDF = """<robot name="mini">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.05 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" velocity="2"/>
  </joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.04 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="2" velocity="2"/>
    <mimic joint="j2" multiplier="0.5" offset="0.1"/></joint>
  <joint name="t" type="fixed"><parent link="c"/><child link="tip"/>
    <origin xyz="0.03 0 0"/></joint>
</robot>"""


def mini_config(**overrides):
    data = {
        'name': 'mini', 'side': 'right', 'base_link': 'base',
        'fingers': {'index': {'human': 'index', 'tip_link': 'tip'}},
        'joint_mapping': {
            'j1': {'offset': 0.1, 'gains': {'index_mcp_abd': -2.0}},
            'j2': {'gains': {'index_pip_flex': 0.5, 'index_dip_flex': 0.5}},
        },
    }
    data.update(overrides)
    return config_from_dict(data, 'mini.yaml')


def human_q(**values):
    q = np.zeros(len(JOINTS))
    for k, v in values.items():
        q[JOINTS.index(k)] = v
    return q


def test_joint_mapping_gain_offset_coupling_mimic(calibrations):
    rh = RobotHand(mini_config(), MINI_URDF)
    assert rh.joint_names == ('j1', 'j2')             # j3 (mimic) is not commanded
    rt = make_retargeter(rh, 'joint_mapping', calibrations['right'])
    q = rt.retarget(human_from_q(calibrations['right'],
                                 human_q(index_mcp_abd=0.2, index_pip_flex=0.6,
                                         index_dip_flex=0.4)))
    np.testing.assert_allclose(q, [0.1 - 2.0 * 0.2, 0.5 * 0.6 + 0.5 * 0.4])
    assert rh.model.all_joint_values(q)['j3'] == pytest.approx(0.5 * q[1] + 0.1)
    # Clamped to the URDF limits.
    q = rt.retarget(human_from_q(calibrations['right'], human_q(index_mcp_abd=-3.0,
                                                                index_pip_flex=9.0)))
    np.testing.assert_allclose(q, [1.0, 1.5])


def test_config_naming_a_mimic_joint_is_rejected():
    cfg = mini_config(joint_mapping={'j3': {'gains': {'index_pip_flex': 1.0}}})
    with pytest.raises(ConfigError, match=r"mimic.*\['j3'\]"):
        RobotHand(cfg, MINI_URDF)


def test_missing_links_and_joints_are_named():
    cfg = mini_config(fingers={'index': {'human': 'index', 'tip_link': 'nail'}},
                      joint_mapping={'j9': {'gains': {}}})
    with pytest.raises(ValueError, match=r"links \['nail'\].*joints \['j9'\]"):
        RobotHand(cfg, MINI_URDF)


def test_unknown_robot_name_lists_the_shipped_ones():
    with pytest.raises(ValueError, match=r"unknown robot 'barrett_right'.*allegro_right"):
        load_config('barrett_right')


def test_wrong_urdf_for_config_names_what_is_missing():
    with pytest.raises(ValueError, match=r"lacks the configured links \[.*'link_15.0_tip'"):
        load_robot_hand('allegro_right', urdf_path('leap_right'))


def test_bad_config_values():
    with pytest.raises(ConfigError, match='side'):
        mini_config(side='middle')
    with pytest.raises(ConfigError, match='not a human joint'):
        mini_config(joint_mapping={'j1': {'gains': {'index_mcp_twist': 1.0}}})
    with pytest.raises(ConfigError, match='task_space.pinch_weight'):
        mini_config(task_space={'pinch_weight': -1})


# ------------------------------------------------------------------------ task space

@pytest.fixture(scope='module')
def motions(calibrations):
    """Human keypoints of seeded simulated D2 and D3 motion (right hand, truth q)."""
    out = {}
    for task in ('D2', 'D3'):
        trial = simulate(task, side='right', duration=4.0, rate=50.0, seed=5)
        out[task] = human_from_q(calibrations['right'], trial.q)
    return out


@pytest.mark.parametrize('robot', [r for r in ROBOTS if r.endswith('_right')])
@pytest.mark.parametrize('task', ['D2', 'D3'])
def test_task_space_on_simulated_grasps(robot, task, hands, motions, calibrations):
    rh = hands[robot]
    rt = make_retargeter(rh, 'task_space', calibrations['right'])
    human = motions[task]
    q = rt.retarget(human)
    assert np.isfinite(q).all()
    assert (q >= rh.model.lower - 1e-12).all() and (q <= rh.model.upper + 1e-12).all()
    idx = [DIGITS.index(f.human) for f in rh.fingers]
    err = np.linalg.norm(np.array([rh.tips(x) for x in q]) - rt.tip_targets(human.tips[:, idx]),
                         axis=2)
    assert err.mean() < TIP_MEAN_TOL, f'mean tip error {err.mean() * 1e3:.1f} mm'
    assert err.max() < TIP_MAX_TOL, f'max tip error {err.max() * 1e3:.1f} mm'
    # Once settled from the rest posture (0.2 s), no joint moves more than the solver's trust
    # region per frame (50 Hz; measured up to 0.25 rad where a pinch engages in D3).
    assert np.abs(np.diff(q[10:], axis=0)).max() <= MAX_STEP + 1e-9


@pytest.mark.parametrize('robot', ROBOTS)
def test_pinch_is_preserved(robot, hands, calibrations):
    rh = hands[robot]
    cal = calibrations[rh.config.side]
    human = human_from_q(cal, synthetic_pinch(cal, rate=50.0))
    d_h = np.linalg.norm(human.tips[:, 1] - human.tips[:, 0], axis=1)
    pinched = d_h < HUMAN_PINCH
    assert pinched.mean() > 0.2
    rt = make_retargeter(rh, 'task_space', cal)
    q = rt.retarget(human)
    tips = np.array([rh.tips(x) for x in q])
    names = [f.name for f in rh.fingers]
    d_r = np.linalg.norm(tips[:, names.index('index')] - tips[:, names.index('thumb')], axis=1)
    ok = (d_r[pinched] < ROBOT_PINCH).mean()
    assert ok >= 0.95, f'{robot}: pinch kept in {ok:.1%} of the pinch frames'


@pytest.mark.parametrize('method', METHODS)
def test_missing_digits_hold(method, hands, calibrations, motions):
    rh = hands['allegro_right']
    rt = make_retargeter(rh, method, calibrations['right'])
    human = motions['D3']
    first = rt.retarget(human.frame(40))
    q = human.q[120].copy()
    q[[JOINTS.index(n) for n in JOINTS if n.startswith('index_')]] = np.nan
    second = rt.retarget(human_from_q(calibrations['right'], q))
    index_joints = rh.finger_joints['index']
    np.testing.assert_array_equal(second[index_joints], first[index_joints])
    assert np.abs(second[~index_joints] - first[~index_joints]).max() > 0.01
    # All digits missing: everything holds; reset returns to rest.
    third = rt.retarget(human_from_q(calibrations['right'], np.full(26, np.nan)))
    np.testing.assert_array_equal(third, second)
    rt.reset()
    np.testing.assert_array_equal(rt.q, rh.rest)


def test_side_mismatch_is_refused(hands, calibrations):
    with pytest.raises(ValueError, match='left hand'):
        make_retargeter(hands['allegro_right'], 'task_space', calibrations['left'])


def test_mano21_layout(calibrations):
    cal = calibrations['right']
    h = human_from_q(cal, np.zeros(26))
    k = mano21(h)
    assert k.shape == (1, 21, 3)
    np.testing.assert_allclose(k[0, 4], h.tips[0, 0])
    np.testing.assert_allclose(k[0, 20], h.tips[0, 4])
    # The wrist is proximal of every MCP along {BH} x.
    assert (k[0, 0, 0] < k[0, [5, 9, 13, 17], 0]).all()


def test_config_is_not_mutated_between_robots():
    a = load_config('allegro_right')
    b = copy.deepcopy(a)
    a.task_space['pinch_weight'] = 0.0
    assert load_config('allegro_right').task_space == b.task_space


#: Human poses that should move every mapped robot joint (rad): a fist with the thumb across,
#: and the fingers spread. A mapped joint must move at least MIN_MOVE (rad) in one of them.
FIST = {name: 1.2 for name in JOINTS if name.endswith('_flex')}
FIST.update(thumb_cmc_abd=0.6)
SPREAD = {'index_mcp_abd': -0.35, 'little_mcp_abd': 0.35, 'middle_mcp_abd': 0.15,
          'ring_mcp_abd': 0.2, 'thumb_cmc_abd': 0.8, 'thumb_mcp_abd': 0.3}
MIN_MOVE = 0.1


@pytest.mark.parametrize('robot', ROBOTS)
def test_joint_mapping_moves_every_mapped_joint(robot, hands):
    # A gain whose sign disagrees with the URDF's range (a left hand's mirrored axes) clips
    # the command to the limit at rest, and that joint never moves.
    from hand_kinematics.retargeting import JointMappingRetargeter
    rt = JointMappingRetargeter(hands[robot])
    model = hands[robot].model
    lower, upper = model.lower, model.upper
    rest = model.clip(rt.offsets)
    moved = np.zeros(len(rest))
    for pose in (FIST, SPREAD):
        moved = np.maximum(moved, np.abs(model.clip(rt.apply(human_q(**pose))) - rest))
    stuck = [f'{name} (moved {m:.2f} of [{lo:.2f}, {hi:.2f}] rad)'
             for name, m, lo, hi, mapped in zip(rt.joint_names, moved, lower, upper, rt.mapped)
             if mapped and m < MIN_MOVE]
    assert not stuck, f'{robot}: joints that fist and spread poses do not move: {stuck}'


@pytest.mark.parametrize('method', METHODS)
@pytest.mark.parametrize('robot', ROBOTS)
def test_flat_hand_gives_the_open_robot_hand_whatever_came_before(robot, method, hands,
                                                                  calibrations):
    # Joint mapping: a joint's offset is what the flat hand (every human angle 0) gives; an
    # offset away from the open posture (LEAP's thumb joint 12 had 0.3 rad) bends the open
    # robot hand.
    rh = hands[robot]
    cal = calibrations[rh.config.side]
    rt = make_retargeter(rh, method, cal)
    flat = human_from_q(cal, np.zeros(len(JOINTS)))
    for before in (FIST, SPREAD, FIST):
        held = human_from_q(cal, human_q(**before))
        for _ in range(25):
            rt.retarget(held)
        for _ in range(25):
            q = rt.retarget(flat)
        worst = np.abs(q - rh.rest)
        assert worst.max() <= 0.1, (
            f'{robot} {method}: flat hand after {sorted(before)[:2]}...: '
            f'{rh.joint_names[int(worst.argmax())]} {worst.max():.2f} rad from the open posture')


# ------------------------------------------------------- robots whose URDF is not shipped

INSPIRE_NAMES = ROBOT_DIR / 'inspire_hand' / 'names.yaml'


def inspire_stand_in(tmp_path):
    """
    Write a kinematic stand-in of the Inspire hand URDF from its recorded names; return it.

    The tree, joint types, ranges and couplings are the real file's (names.yaml); the link
    offsets (3 cm along x per link, fingers 2 cm apart) and axes (z) are made up, so only
    what depends on names and structure can be checked with it.
    """
    import yaml
    data = yaml.safe_load(INSPIRE_NAMES.read_text(encoding='utf-8'))
    parts = ['<?xml version="1.0"?>', '<robot name="inspire_stand_in">']
    parts += [f'  <link name="{name}"/>' for name in data['links']]
    for k, (name, spec) in enumerate(data['joints'].items()):
        kind, parent, child = spec[:3]
        parts.append(f'  <joint name="{name}" type="{kind}">')
        parts.append(f'    <parent link="{parent}"/><child link="{child}"/>')
        offset = '0.03 0 0' if parent != 'hand_base_link' else f'0.03 {0.02 * (k % 5)} 0'
        parts.append(f'    <origin xyz="{offset}" rpy="0 0 0"/>')
        if kind == 'revolute':
            parts.append('    <axis xyz="0 0 1"/>')
            parts.append(f'    <limit lower="{spec[3]}" upper="{spec[4]}" effort="1" '
                         'velocity="0.5"/>')
            if len(spec) > 5:
                parts.append(f'    <mimic joint="{spec[5]}" multiplier="{spec[6]}" '
                             f'offset="{spec[7]}"/>')
        parts.append('  </joint>')
    parts.append('</robot>')
    path = tmp_path / 'inspire_stand_in.urdf'
    path.write_text('\n'.join(parts) + '\n', encoding='utf-8')
    return path, data


@pytest.mark.parametrize('side', SIDES)
def test_inspire_config_fits_the_urdf_names(side, tmp_path, calibrations):
    # Without the URDF (its licence grants none): every name the configuration uses exists,
    # mimic joints are not commanded, the six actuated joints are, and fist and spread
    # poses move every mapped joint.
    from hand_kinematics.retargeting import JointMappingRetargeter
    path, data = inspire_stand_in(tmp_path)
    rh = load_robot_hand(f'inspire_{side}', path)
    actuated = {n for n, s in data['joints'].items() if s[0] == 'revolute' and len(s) == 5}
    assert set(rh.joint_names) == actuated
    assert {f.tip_link for f in rh.fingers} <= set(data['links'])
    rt = JointMappingRetargeter(rh)
    rest = rh.model.clip(rt.offsets)
    moved = np.zeros(len(rest))
    for pose in (FIST, SPREAD):
        moved = np.maximum(moved, np.abs(rh.model.clip(rt.apply(human_q(**pose))) - rest))
    assert (moved[rt.mapped] >= MIN_MOVE).all(), dict(zip(rh.joint_names, moved))
    # Both methods run on it (the stand-in's geometry is made up: no accuracy is judged).
    for method in METHODS:
        q = make_retargeter(rh, method, calibrations[side]).retarget(
            human_from_q(calibrations[side], human_q(**FIST)))
        assert np.isfinite(q).all()
