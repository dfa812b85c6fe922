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
What the package's launch files share (no launch or rclpy import here).

``default_calibration_path`` is the node's default calibration file, which the launch files
read for the URDF they give robot_state_publisher; ``require_packages`` refuses a launch
before anything starts when a package that an enabled action runs is missing.
"""

import os
from typing import Iterable, Tuple

__all__ = ['default_calibration_path', 'require_packages']


def default_calibration_path(side: str) -> str:
    """
    Return ``$ROS_HOME/hand_kinematics/calibration_<side>.yaml`` (ROS_HOME default ``~/.ros``).

    The file ``hand_kinematics_node`` loads and writes when ``calibration_file`` is ''.
    """
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'hand_kinematics', f'calibration_{side}.yaml')


def require_packages(packages: Iterable[Tuple[str, str]]) -> None:
    """
    Raise before anything is started if a package that an enabled action runs is missing.

    Parameters
    ----------
    packages : iterable of (str, str)
        ``(package, how to do without it)`` for every enabled action's package.

    Raises
    ------
    RuntimeError
        Naming every missing package (launch reports it and exits non-zero).

    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError

    missing = []
    for package, hint in packages:
        try:
            get_package_prefix(package)
        except PackageNotFoundError:
            missing.append(f'{package} (install it, or {hint})')
    if missing:
        raise RuntimeError('hand_kinematics: package(s) not found: ' + '; '.join(missing)
                           + '. Nothing was started.')
