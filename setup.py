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
"""ament_python set-up for hand_kinematics (colcon on a ROS 2 distro, or pip in a venv)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'hand_kinematics'


def share_files(pattern):
    """Return the regular files matching ``pattern`` (sorted; empty if the folder is absent)."""
    return sorted(path for path in glob(pattern) if os.path.isfile(path))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', share_files('launch/*.py')),
        ('share/' + package_name + '/config', share_files('config/*')),
        ('share/' + package_name + '/config/retargeting',
         share_files('config/retargeting/*.yaml')),
        ('share/' + package_name + '/config/label_maps',
         share_files('config/label_maps/*.yaml')),
        ('share/' + package_name + '/urdf', share_files('urdf/*')),
    ],
    install_requires=['setuptools', 'tqdm'],
    zip_safe=True,
    maintainer='hand_kinematics maintainers',
    maintainer_email='hand-kinematics@example.com',
    description='Human hand kinematics from motion-capture markers, published as '
                'JointState and TF.',
    license='Apache-2.0',
    extras_require={
        'test': ['pytest'],
    },
    entry_points={
        'console_scripts': [
            'hand_kinematics_tool = hand_kinematics.tools.cli:main',
            'mocap_simulator = hand_kinematics.ros.simulator_node:main',
            'hand_retargeting_node = hand_kinematics.ros.retargeting_node:main',
            'hand_kinematics_node = hand_kinematics.ros.node:main',
        ],
    },
)
