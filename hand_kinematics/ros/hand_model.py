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
The model a node runs: its calibration, the pipeline made from it, and where it came from.

ROS-free. :class:`HandModel` is changed by the executor thread only (a worker thread builds a
new calibration and its pipeline, the executor installs them in one step), so the marker
callback always sees a calibration and the pipeline made from it together.
:class:`PipelineSettings` are the node parameters a pipeline is made with
(``refine_steps``, ``plausibility_limit``).
"""

from dataclasses import dataclass
from typing import Mapping, Optional

from hand_kinematics.calibration import Calibration
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.published import active_prefix, marker_error_kind
import numpy as np

__all__ = ['active_prefix', 'HandModel', 'PipelineSettings']


@dataclass(frozen=True)
class PipelineSettings:
    """
    The node parameters a ``HandPipeline`` is made with.

    Attributes
    ----------
    refine_steps : int
        Gauss-Newton steps per frame (0 = the closed form).
    plausibility_limit : float or None
        The plausibility gate (m); None = off (the parameter's 0).

    """

    refine_steps: int
    plausibility_limit: Optional[float]

    @classmethod
    def from_parameters(cls, cfg: Mapping[str, object]) -> 'PipelineSettings':
        """Return the settings of the node parameters ``cfg``."""
        limit = float(cfg['plausibility_limit'])
        return cls(int(cfg['refine_steps']), limit if limit > 0.0 else None)

    def make(self, cal: Calibration) -> HandPipeline:
        """Return the pipeline of ``cal`` with these settings."""
        return HandPipeline(cal, refine_steps=self.refine_steps,
                            plausibility_limit=self.plausibility_limit)


class HandModel:
    """
    The calibration in use, its pipeline, status and the S1 frames of the last ~/identify.

    Parameters
    ----------
    settings : PipelineSettings
        Pipeline settings of the node parameters at start.

    """

    def __init__(self, settings: PipelineSettings) -> None:
        self.settings = settings
        self.calibration: Optional[Calibration] = None
        self.pipeline: Optional[HandPipeline] = None
        #: Where the calibration came from (diagnostics).
        self.status = 'none'
        #: S1 frames of the last successful ~/identify (identification from motion uses them).
        self.reference: Optional[np.ndarray] = None

    @property
    def identified(self) -> bool:
        """Return True if a calibration is in use."""
        return self.calibration is not None

    def install(self, cal: Calibration, pipeline: HandPipeline, status: str,
                settings: PipelineSettings) -> None:
        """Use ``cal`` with ``pipeline`` (made with ``settings``) from the next frame on."""
        if settings != self.settings:
            pipeline = self.settings.make(cal)  # a parameter changed while it was made
        self.calibration = cal
        self.pipeline = pipeline
        self.status = status

    def forget(self, status: str) -> None:
        """Drop the calibration, pipeline and S1 frames."""
        self.calibration = None
        self.pipeline = None
        self.reference = None
        self.status = status

    def apply(self, settings: PipelineSettings) -> None:
        """
        Use new pipeline settings at once (the pipeline is remade).

        Raises
        ------
        ValueError, TypeError
            If the pipeline refuses them (nothing is changed then).

        """
        if settings == self.settings:
            return
        pipeline = settings.make(self.calibration) if self.calibration is not None else None
        self.settings = settings
        self.pipeline = pipeline

    def marker_error_kind(self) -> str:
        """Return what the marker error X - X-hat is (diagnostics, ~/markers_estimated)."""
        return marker_error_kind(self.settings.refine_steps)
