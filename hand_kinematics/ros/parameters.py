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
Parameter tables shared by the package's nodes: descriptors, declaration, validated updates.

A node describes its parameters once, as rows ``(name, default, description, extra)`` where
``extra`` holds further ``ParameterDescriptor`` fields (``value_range(...)``,
``read_only``). ``declare_table`` declares them all and returns the current values;
``validated_update`` is the body of an on-set-parameters callback: every change is checked
first and none is applied unless all are acceptable.
"""

from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

#: A row of a parameter table: (name, default, description, extra descriptor fields).
Row = Tuple[str, Any, str, Dict[str, Any]]


def value_range(lo: float, hi: float, integer: bool = False) -> Dict[str, list]:
    """Return the descriptor fields of a closed range [lo, hi] (float, or integer step 1)."""
    if integer:
        return {'integer_range': [IntegerRange(from_value=lo, to_value=hi, step=1)]}
    return {'floating_point_range': [FloatingPointRange(from_value=float(lo),
                                                        to_value=float(hi), step=0.0)]}


def declare_table(node: Node, table: Sequence[Row]) -> Dict[str, Any]:
    """
    Declare every parameter of ``table`` on ``node`` and return ``{name: value}``.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameters.
    table : sequence of (str, object, str, dict)
        ``(name, default, description, extra descriptor fields)``.

    """
    values = {}
    for name, default, description, extra in table:
        descriptor = ParameterDescriptor(description=description, **extra)
        values[name] = node.declare_parameter(name, default, descriptor).value
    return values


def choice_reason(name: str, value: Any,
                  choices: Mapping[str, Sequence[Any]]) -> Optional[str]:
    """Return why ``value`` is not one of ``choices[name]`` (None if it is, or no choice)."""
    if name in choices and value not in choices[name]:
        return f'{name} must be one of {list(choices[name])}, got {value!r}'
    return None


def validated_update(params: Sequence[Parameter],
                     validate: Callable[[str, Any], Optional[str]],
                     values: Dict[str, Any]) -> SetParametersResult:
    """
    Check all changed parameters with ``validate(name, value)``; apply them only if all pass.

    Parameters
    ----------
    params : sequence of rclpy.parameter.Parameter
        The changes, as the on-set-parameters callback receives them.
    validate : callable
        Returns None for an acceptable value, else the reason.
    values : dict
        The node's current values, updated in place on success.

    Returns
    -------
    SetParametersResult

    """
    for p in params:
        reason = validate(p.name, p.value)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
    for p in params:
        values[p.name] = p.value
    return SetParametersResult(successful=True)
