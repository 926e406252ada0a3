"""What both FMU adapters of the estimator do, FMI 2.0 (heartlander_estimator.py) and FMI 3.0
(heartlander_estimator_fmi3.py): hold the parameters, inputs and outputs by their interface
names, start the filter and step it. The FMI base class around it (fmu_common.slave or
fmu_common.slave3) registers the variables and applies the error policy.

The filter starts from the inputs present at exitInitializationMode; where they hold no
usable tracker sample (the quaternion is still its zero start value, the position is
not finite, or tracker.valid is false), it starts at the first doStep whose inputs do,
and waits until then with finite outputs.
"""
from __future__ import annotations

from fmu_common.interface import starts, zeros

from .estimator import Estimator, can_start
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
        if can_start(self.inputs):
            self.estimator = Estimator(self.params, self.inputs)
            self.outputs = self.estimator.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        if self.estimator is None:
            self._start_filter()
            if self.estimator is None:  # no tracker sample yet: wait for one (status stays 0)
                if not self.waiting:
                    self.log(f"t = {current_time:g}: waiting for a valid tracker sample (tracker.valid, a finite position and a unit quaternion)")
                    self.waiting = True
                return True
        self.estimator.step(self.inputs, step_size)
        return True
