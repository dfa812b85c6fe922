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
Retargeting configurations (YAML) and their binding to a robot URDF.

A configuration names the robot's palm (base) link, maps robot fingers to human digits with
their fingertip links, and holds the joint-mapping gains and the task-space weights. The
shipped ones live in ``config/retargeting/<name>.yaml`` (``allegro_right`` ...,
:func:`shipped_configs`); any other robot is a YAML file of the same form (see
``docs/retargeting.md``). The URDF is never part of the configuration: it is given at run
time (:func:`load_robot_hand`), and everything the configuration names is checked against
it then, so a wrong URDF fails at start with the names that are missing.
"""

from dataclasses import dataclass, field
import math
import os
from pathlib import Path

from hand_kinematics.model.names import DIGITS, JOINTS
from hand_kinematics.retargeting.robot_model import RobotModel
import numpy as np
import yaml

#: Robot finger names a configuration may use (the robot's own fingers, any subset).
ROBOT_FINGERS = ('thumb', 'index', 'middle', 'ring', 'little')
METHODS = ('task_space', 'joint_mapping')

#: Task-space defaults (see docs/retargeting.md for the objective).
TASK_SPACE_DEFAULTS = {
    'tip_weight': 1.0,            # (1/m^2) wrist-to-fingertip vectors
    'thumb_vector_weight': 1.0,   # (1/m^2) thumb-to-fingertip vectors, far apart
    'pinch_weight': 200.0,        # (1/m^2) thumb-to-fingertip vectors, pinching
    'pinch_distance': 0.012,      # (m) human thumb-finger tip distance: full pinch below
    'release_distance': 0.03,     # (m) ... no pinch weighting above
    'pinch_target': 0.003,        # (m) robot tip distance sought in a full pinch
    'smooth_weight': 3.0e-4,      # (m^2/rad^2) on (q - q_previous frame)
    'rest_weight': 1.0e-3,        # (m^2) on ((q - rest) / joint range)^2: the open posture
    'open_distance': 0.06,        # (m) human tip travel from S1 over which the open-hand
                                  # offsets fade out
    'max_iterations': 8,
    'tolerance': 1.0e-4,          # (rad) largest joint step that ends the iteration
}


class ConfigError(ValueError):
    """A retargeting configuration is invalid or does not fit its URDF."""


def config_folder():
    """Return the folder holding the shipped ``config/retargeting/*.yaml``."""
    candidates = []
    try:
        from hand_kinematics.model.offsets import config_dir
        candidates.append(Path(config_dir()) / 'retargeting')
    except FileNotFoundError:
        pass
    candidates.append(Path(__file__).resolve().parents[2] / 'config' / 'retargeting')
    for folder in candidates:
        if folder.is_dir() and any(folder.glob('*.yaml')):
            return folder
    raise FileNotFoundError(2, 'no config/retargeting folder', str(candidates[-1]))


def shipped_configs():
    """Return the names of the shipped configurations (``allegro_right`` ...), sorted."""
    return sorted(p.stem for p in config_folder().glob('*.yaml'))


@dataclass
class FingerConfig:
    """
    One robot finger: the human digit it follows and its fingertip link.

    Attributes
    ----------
    name : str
        Robot finger (``ROBOT_FINGERS``).
    human : str
        Human digit (``DIGITS``) it follows.
    tip_link : str
        URDF link whose origin is the fingertip.
    root_link : str or None
        URDF link at the finger's base (its first own joint), used to align the hands; None =
        the child link of the most proximal joint that moves only this finger.

    """

    name: str
    human: str
    tip_link: str
    root_link: str = None


@dataclass
class JointMap:
    """
    Joint-mapping rule of one robot joint: ``q = offset + sum(gain_k * q_human_k)`` (rad).

    Attributes
    ----------
    joint : str
        Independent robot joint.
    offset : float
        rad (m for a prismatic joint).
    gains : dict
        ``{human_joint: gain}`` (rad/rad), several entries couple human joints into one.

    """

    joint: str
    offset: float
    gains: dict


@dataclass
class RetargetingConfig:
    """A parsed retargeting configuration (see the module docstring and the YAML files)."""

    name: str
    side: str
    base_link: str
    fingers: list
    joint_mapping: list
    scale: float = None
    rest: dict = field(default_factory=dict)
    task_space: dict = field(default_factory=dict)
    description: str = ''
    source: str = ''
    #: One-Euro filter of the human input (None: off); see ``retargeting.smoothing``.
    smoothing: object = None

    def finger(self, name):
        """Return the :class:`FingerConfig` of robot finger ``name``."""
        for f in self.fingers:
            if f.name == name:
                return f
        raise KeyError(name)


def _require(data, key, where):
    if key not in data:
        raise ConfigError(f'{where}: missing key {key!r}')
    return data[key]


def _number(value, what):
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f'{what}: expected a number, got {value!r}') from None
    if not math.isfinite(out):
        raise ConfigError(f'{what}: expected a finite number, got {value!r}')
    return out


def config_from_dict(data, source='configuration'):
    """
    Validate a configuration mapping (as read from YAML) and return a RetargetingConfig.

    Raises
    ------
    ConfigError
        Naming the bad key or value.

    """
    if not isinstance(data, dict):
        raise ConfigError(f'{source}: expected a mapping, got {type(data).__name__}')
    known = {'name', 'description', 'side', 'base_link', 'fingers', 'joint_mapping', 'scale',
             'rest', 'task_space', 'smoothing'}
    extra = sorted(set(data) - known)
    if extra:
        raise ConfigError(f'{source}: unknown keys {extra} (known: {sorted(known)})')
    name = str(data.get('name', Path(source).stem))
    side = _require(data, 'side', source)
    if side not in ('right', 'left'):
        raise ConfigError(f"{source}: side must be 'right' or 'left', got {side!r}")
    base_link = str(_require(data, 'base_link', source))
    fingers = []
    raw_fingers = _require(data, 'fingers', source)
    if not isinstance(raw_fingers, dict) or not raw_fingers:
        raise ConfigError(f'{source}: fingers must be a non-empty mapping robot_finger: {{...}}')
    humans = set()
    for fname, spec in raw_fingers.items():
        where = f'{source}: fingers.{fname}'
        if fname not in ROBOT_FINGERS:
            raise ConfigError(f'{where}: unknown robot finger (one of {list(ROBOT_FINGERS)})')
        if not isinstance(spec, dict):
            raise ConfigError(f'{where}: expected a mapping with human and tip_link')
        human = _require(spec, 'human', where)
        if human not in DIGITS:
            raise ConfigError(f'{where}.human: {human!r} is not a human digit {list(DIGITS)}')
        if human in humans:
            raise ConfigError(f'{where}.human: digit {human!r} is mapped twice')
        humans.add(human)
        fingers.append(FingerConfig(fname, human, str(_require(spec, 'tip_link', where)),
                                    spec.get('root_link')))
    if 'thumb' in humans and not any(f.human == 'thumb' and f.name == 'thumb'
                                     for f in fingers):
        raise ConfigError(f'{source}: the human thumb must drive the robot thumb')
    maps = []
    for joint, spec in (data.get('joint_mapping') or {}).items():
        where = f'{source}: joint_mapping.{joint}'
        if not isinstance(spec, dict):
            raise ConfigError(f'{where}: expected a mapping {{offset, gains}}')
        extra = sorted(set(spec) - {'offset', 'gains'})
        if extra:
            raise ConfigError(f'{where}: unknown keys {extra} (known: offset, gains)')
        gains = {}
        for hj, g in (spec.get('gains') or {}).items():
            if hj not in JOINTS:
                raise ConfigError(f'{where}.gains: {hj!r} is not a human joint (JOINTS)')
            gains[hj] = _number(g, f'{where}.gains.{hj}')
        maps.append(JointMap(str(joint), _number(spec.get('offset', 0.0), f'{where}.offset'),
                             gains))
    scale = data.get('scale')
    if scale is not None:
        scale = _number(scale, f'{source}: scale')
        if not 0.1 <= scale <= 10.0:
            raise ConfigError(f'{source}: scale {scale} outside [0.1, 10] (robot/human size)')
    rest = {str(k): _number(v, f'{source}: rest.{k}') for k, v in (data.get('rest') or {})
            .items()}
    ts = dict(TASK_SPACE_DEFAULTS)
    for k, v in (data.get('task_space') or {}).items():
        if k not in TASK_SPACE_DEFAULTS:
            raise ConfigError(f'{source}: task_space.{k} unknown (known: '
                              f'{sorted(TASK_SPACE_DEFAULTS)})')
        ts[k] = _number(v, f'{source}: task_space.{k}')
        if ts[k] < 0:
            raise ConfigError(f'{source}: task_space.{k} must be >= 0, got {v!r}')
    if not ts['release_distance'] > ts['pinch_distance']:
        raise ConfigError(f'{source}: task_space.release_distance must exceed pinch_distance')
    return RetargetingConfig(name, side, base_link, fingers, maps, scale, rest, ts,
                             str(data.get('description', '')), source,
                             _smoothing(data.get('smoothing', 'default'), source))


def _smoothing(value, source):
    """Return the OneEuroSettings of a ``smoothing`` entry (absent: the default; null: off)."""
    from hand_kinematics.retargeting.smoothing import OneEuroSettings, SMOOTHING_DEFAULTS
    if value == 'default':
        return SMOOTHING_DEFAULTS
    if value is None or value is False:
        return None
    if not isinstance(value, dict):
        raise ConfigError(f'{source}: smoothing must be null or a mapping {{min_cutoff, beta, '
                          f'd_cutoff}}, got {value!r}')
    known = {'min_cutoff', 'beta', 'd_cutoff'}
    extra = sorted(set(value) - known)
    if extra:
        raise ConfigError(f'{source}: smoothing: unknown keys {extra} (known: {sorted(known)})')
    try:
        return OneEuroSettings(**{k: _number(v, f'{source}: smoothing.{k}')
                                  for k, v in value.items()})
    except ValueError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def load_config(name_or_path):
    """
    Load a configuration by shipped name (``allegro_right`` ...) or YAML path.

    Raises
    ------
    ValueError
        For an unknown name (listing the shipped ones) or an invalid file.
    FileNotFoundError
        For a path that does not exist.

    """
    text = str(name_or_path)
    if text.endswith(('.yaml', '.yml')) or os.sep in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise FileNotFoundError(2, 'No such retargeting configuration', str(path))
    else:
        names = shipped_configs()
        if text not in names:
            raise ConfigError(f'unknown robot {text!r}: shipped configurations are {names} '
                              '(or give the path of a YAML file)')
        path = config_folder() / f'{text}.yaml'
    with open(path, encoding='utf-8') as f:
        try:
            data = yaml.safe_load(f)
        except yaml.YAMLError as exc:
            raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    return config_from_dict(data, str(path))


class RobotHand:
    """
    A robot model bound to its configuration, checked against each other.

    Parameters
    ----------
    config : RetargetingConfig or str
        Configuration, shipped name or YAML path.
    urdf : str or Path or RobotModel
        The robot's URDF (path or text) or an already loaded model.
    kernel : {'auto', 'numba', 'numpy'}
        How the fingertip FK and Jacobians are computed (``robot_model.PointSet``): the
        compiled kernel, the numpy reference, or (default) the kernel where available.

    Attributes
    ----------
    config : RetargetingConfig
    model : RobotModel
    fingers : list of FingerConfig
        In configuration order.
    finger_joints : dict
        ``{robot_finger: bool mask (n,)}`` of the independent joints that move its tip.
    rest : ndarray, shape (n,)
        Rest posture (rad): configuration ``rest`` entries, else 0, clipped to the limits.

    Raises
    ------
    ConfigError
        If the URDF lacks the base link, a tip or root link, or a joint-mapping joint, or a
        joint-mapping entry commands a mimic joint (all names listed in the message).

    """

    def __init__(self, config, urdf, kernel='auto'):
        self.config = config if isinstance(config, RetargetingConfig) else load_config(config)
        self.model = urdf if isinstance(urdf, RobotModel) else RobotModel(urdf)
        cfg, m = self.config, self.model
        where = f'{cfg.name} ({cfg.source}) with URDF {m.source}'
        links = [cfg.base_link] + [f.tip_link for f in cfg.fingers] + [
            f.root_link for f in cfg.fingers if f.root_link]
        missing = sorted({x for x in links if not m.has_link(x)})
        all_joints = set(m.all_joint_names)
        missing_j = sorted({j.joint for j in cfg.joint_mapping if j.joint not in all_joints}
                           | {j for j in cfg.rest if j not in all_joints})
        if missing or missing_j:
            parts = []
            if missing:
                parts.append(f'links {missing}')
            if missing_j:
                parts.append(f'joints {missing_j}')
            raise ConfigError(f'{where}: the URDF lacks the configured ' + ' and '.join(parts))
        mimic = sorted({j.joint for j in cfg.joint_mapping if j.joint in m.mimic_joints}
                       | {j for j in cfg.rest if j in m.mimic_joints})
        fixed = sorted({j.joint for j in cfg.joint_mapping
                        if j.joint in all_joints and j.joint not in m.joint_names
                        and j.joint not in m.mimic_joints})
        if mimic:
            raise ConfigError(f'{where}: mimic joints are computed from their master and never '
                              f'commanded directly; remove {mimic} from the configuration')
        if fixed:
            raise ConfigError(f'{where}: joints {fixed} are fixed in the URDF')
        self.fingers = list(cfg.fingers)
        n = m.n
        self.finger_joints = {}
        for f in self.fingers:
            mask = np.zeros(n, dtype=bool)
            for j in m.joints_moving(f.tip_link):
                mask[m.joint_names.index(j)] = True
            if not mask.any():
                raise ConfigError(f'{where}: no joint moves the tip link {f.tip_link!r}')
            self.finger_joints[f.name] = mask
        self.root_links = {f.name: f.root_link or self._auto_root(f) for f in self.fingers}
        rest = np.zeros(n)
        for j, v in cfg.rest.items():
            rest[m.joint_names.index(j)] = v
        self.rest = m.clip(rest)
        self.points = m.point_set([f.tip_link for f in self.fingers]
                                  + [self.root_links[f.name] for f in self.fingers],
                                  base=cfg.base_link, kernel=kernel)

    def _auto_root(self, finger):
        m = self.model
        own = self.finger_joints[finger.name].copy()
        for other, mask in self.finger_joints.items():
            if other != finger.name:
                own &= ~mask
        names = [j for j, o in zip(m.joint_names, own) if o]
        if not names:
            return finger.tip_link
        # The most proximal own joint: the one whose child link has the fewest ancestors.
        depth = {j: int(m._ancestor[m.link_index([m.joint(j).child])[0]].sum()) for j in names}
        return m.joint(min(names, key=depth.get)).child

    @property
    def joint_names(self):
        """Return the commandable (independent) joint names of the robot."""
        return self.model.joint_names

    def held_joints(self, valid_fingers):
        """
        Return the bool mask (n,) of joints that must hold: those moving a held finger.

        Parameters
        ----------
        valid_fingers : dict
            ``{robot_finger: bool}``; a False finger holds, and so does every joint that moves
            it (a joint shared with a followed finger holds too).

        """
        held = np.zeros(self.model.n, dtype=bool)
        for f in self.fingers:
            if not valid_fingers.get(f.name, False):
                held |= self.finger_joints[f.name]
        return held

    def tips(self, q):
        """Return the fingertip positions, shape (F, 3) (m), base frame, configuration order."""
        pos, _ = self.points.evaluate(q)
        return pos[:len(self.fingers)]


def load_robot_hand(robot, urdf, kernel='auto'):
    """Load a configuration (shipped name or YAML path), bind it to a URDF; see RobotHand."""
    return RobotHand(load_config(robot), urdf, kernel)


__all__ = ['config_folder', 'config_from_dict', 'ConfigError', 'FingerConfig', 'JointMap',
           'load_config', 'load_robot_hand', 'METHODS', 'RetargetingConfig', 'RobotHand',
           'shipped_configs', 'TASK_SPACE_DEFAULTS']
