"""What both FMU adapters of the estimator do, FMI 2.0 (heartlander_estimator.py) and FMI 3.0
(heartlander_estimator_fmi3.py): hold the parameters, inputs and outputs by their interface
names, start the filter and step it. The FMI base class around it (fmu_common.slave or
fmu_common.slave3) registers the variables and applies the error policy.

The filter starts from the inputs present at exitInitializationMode; where a host has
not set them by then (the quaternion is still its zero start value), it starts at the
first doStep whose inputs carry a tracker sample, and waits until then.
"""
from __future__ import annotations

import math

from fmu_common.interface import starts, zeros

from .estimator import Estimator
from .interface import INPUTS, OUTPUTS
from .parameters import EstimatorParameters

QUATERNION_INPUTS = ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")


class EstimatorModel:
    # The filter starts from these inputs at exitInitializationMode: the initial outputs depend on them.
    INITIAL_INPUTS = ("tracker.x", "tracker.y", "tracker.z", *QUATERNION_INPUTS, "resp_rate", "heart_rate")

    def setup_model(self) -> None:
        self.params = EstimatorParameters()
        self.estimator: Estimator | None = None
        self.waiting = False  # logged once that no tracker sample has come yet
        self.inputs = starts(INPUTS)
        self.outputs = zeros(OUTPUTS)
        self.outputs["q.w"] = 1.0

    def start(self) -> None:
        self.params.validate()
        self._start_filter()

    def _start_filter(self) -> None:
        if math.fsum(self.inputs[n] ** 2 for n in QUATERNION_INPUTS) > 0.25:
            self.estimator = Estimator(self.params, self.inputs)
            self.outputs = self.estimator.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        if self.estimator is None:
            self._start_filter()
            if self.estimator is None:  # no tracker sample yet: wait for one (status stays 0)
                if not self.waiting:
                    self.log(f"t = {current_time:g}: waiting for a tracker sample (the quaternion inputs are zero)")
                    self.waiting = True
                return True
        self.estimator.step(self.inputs, step_size)
        return True
