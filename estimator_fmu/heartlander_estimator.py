"""FMI 2.0 co-simulation adapter of the estimator: Fourier-series EKF, phases and step synchronizer.

The filter starts from the inputs present at exitInitializationMode; where a host has
not set them by then (the quaternion is still its zero start value), it starts at the
first doStep whose inputs carry a tracker sample, and waits until then. A bad parameter is logged at exitInitializationMode as an
error naming it, and every doStep then returns fmi2Discard (see fmu_common.slave). Its
variables are declared in estimator_fmu.interface, its parameters in estimator_fmu.parameters.
"""
from __future__ import annotations

import math

from pythonfmu.default_experiment import DefaultExperiment

from estimator_fmu.estimator import Estimator
from estimator_fmu.interface import INPUTS, OUTPUTS
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.slave import DeclaredSlave, starts, zeros


class HeartLanderEstimator(DeclaredSlave):
    author = "HeartLander project"
    description = ("Fourier-series Extended Kalman Filter of respiratory and cardiac motion with HeartLander's "
                   "motion model, phase estimation and a step synchronizer")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE_ATTRIBUTES = DeclaredSlave.STATE_ATTRIBUTES + ("estimator",)
    # The filter starts from these inputs at exitInitializationMode: the initial outputs depend on them.
    INITIAL_INPUTS = ("tracker.x", "tracker.y", "tracker.z", "tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz",
                      "resp_rate", "heart_rate")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.params = EstimatorParameters()
        self.estimator: Estimator | None = None
        self.waiting = False  # logged once that no tracker sample has come yet
        # Inputs and outputs by FMI name, read and written directly by the batched get/set
        # (see DeclaredSlave); a set casts to the FMI type.
        self.inputs = starts(INPUTS)
        self.outputs = zeros(OUTPUTS)
        self.outputs["q.w"] = 1.0
        self.declare_parameters("params")
        self.declare_variables(INPUTS, "inputs")
        self.declare_variables(OUTPUTS, "outputs")

    def start(self) -> None:
        self.params.validate()
        self._start_filter()

    def _start_filter(self) -> None:
        q = [self.inputs[n] for n in ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")]
        if math.fsum(c * c for c in q) > 0.25:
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
