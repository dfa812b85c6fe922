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
Marker-to-CoR distances ||h|| (metres): the packaged defaults, loading and validation.

The defaults live in ``config/marker_offsets.yaml`` (one value per CoR name). That file is
found in the package's share folder when installed (``colcon``/``pip``) or next to the source
tree in a development checkout.
"""

import os
import sys

from hand_kinematics.model.names import CORS
import numpy as np
import yaml

OFFSETS_FILE = 'marker_offsets.yaml'

#: Plausible range of a marker-to-CoR distance (m). Outside it the value is wrong units.
OFFSET_RANGE = (0.001, 0.040)


def config_dir():
    """
    Return the folder holding the package's ``config/`` files.

    Looks in the ament share folder (ROS 2 distro install), then the source checkout, then
    ``<sys.prefix>/share/hand_kinematics/config`` (pip install).

    Raises
    ------
    FileNotFoundError
        If none of those holds ``marker_offsets.yaml``.

    """
    candidates = []
    try:  # a ROS 2 distro install
        from ament_index_python.packages import get_package_share_directory
        candidates.append(os.path.join(get_package_share_directory('hand_kinematics'),
                                       'config'))
    except Exception:  # noqa: BLE001 - absent or not installed through ament: try the rest
        pass
    here = os.path.dirname(os.path.abspath(__file__))
    candidates.append(os.path.normpath(os.path.join(here, '..', '..', 'config')))
    candidates.append(os.path.join(sys.prefix, 'share', 'hand_kinematics', 'config'))
    for folder in candidates:
        if os.path.isfile(os.path.join(folder, OFFSETS_FILE)):
            return folder
    raise FileNotFoundError(
        f'cannot find hand_kinematics config/{OFFSETS_FILE}; looked in {candidates}')


def validate_offsets(offsets, source='offsets'):
    """
    Check a ``{cor_name: metres}`` mapping and return it as a plain dict of floats.

    Parameters
    ----------
    offsets : mapping
        One entry per CoR name of ``CORS``; values in metres.
    source : str
        Name of where the mapping came from, used in error messages.

    Raises
    ------
    ValueError
        Naming the missing, unknown or out-of-range key.

    """
    if not isinstance(offsets, dict):
        raise ValueError(f'{source}: expected a mapping of CoR name -> metres, '
                         f'got {type(offsets).__name__}')
    unknown = sorted(set(offsets) - set(CORS))
    if unknown:
        raise ValueError(f'{source}: unknown CoR name(s) {unknown}; expected {list(CORS)}')
    missing = [c for c in CORS if c not in offsets]
    if missing:
        raise ValueError(f'{source}: missing CoR name(s) {missing}')
    out = {}
    for name in CORS:
        try:
            value = float(offsets[name])
        except (TypeError, ValueError):
            raise ValueError(f'{source}: {name} must be a number (m), '
                             f'got {offsets[name]!r}') from None
        lo, hi = OFFSET_RANGE
        if not np.isfinite(value) or not lo <= value <= hi:
            hint = ' (millimetres? give metres)' if 1.0 <= value <= 40.0 else ''
            raise ValueError(f'{source}: {name} = {value!r} m is outside [{lo}, {hi}] m{hint}')
        out[name] = value
    return out


def load_offsets(path=None):
    """
    Load ``{cor_name: metres}`` from a YAML file (the packaged defaults if ``path`` is None).

    A file may give only some CoRs; the others keep their default values.
    """
    default_path = os.path.join(config_dir(), OFFSETS_FILE)
    with open(default_path, encoding='utf-8') as stream:
        values = yaml.safe_load(stream)
    if path is not None:
        with open(path, encoding='utf-8') as stream:
            user = yaml.safe_load(stream)
        if not isinstance(user, dict):
            raise ValueError(f'{path}: expected a mapping of CoR name -> metres')
        unknown = sorted(set(user) - set(CORS))
        if unknown:
            raise ValueError(f'{path}: unknown CoR name(s) {unknown}; expected {list(CORS)}')
        values.update(user)
    return validate_offsets(values, source=str(path or default_path))


def default_offsets():
    """Return the packaged default ``{cor_name: metres}``."""
    return load_offsets(None)
