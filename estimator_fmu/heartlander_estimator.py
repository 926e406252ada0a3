"""FMI 2.0 co-simulation adapter of the estimator: Fourier-series EKF, phases and step synchronizer.

The filter starts from the inputs present at exitInitializationMode, or at the first doStep
that brings a valid tracker sample (see estimator_fmu.adapter, shared with the FMI 3.0 twin). A bad parameter is logged at exitInitializationMode as an
error naming it, and every doStep then returns fmi2Discard (see fmu_common.slave). Its
variables are declared in estimator_fmu.interface, its parameters in estimator_fmu.parameters.
"""
from __future__ import annotations

from pythonfmu.default_experiment import DefaultExperiment

from estimator_fmu.adapter import EstimatorModel
from estimator_fmu.interface import INPUTS, OUTPUTS
from estimator_fmu.state_schema import ESTIMATOR_STATE
from fmu_common.slave import DeclaredSlave


class HeartLanderEstimator(EstimatorModel, DeclaredSlave):
    description = ("Fourier-series Extended Kalman Filter of respiratory and cardiac motion with HeartLander's "
                   "motion model, phase estimation and a step synchronizer")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE = ESTIMATOR_STATE

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        # Inputs and outputs by FMI name, read and written directly by the batched get/set
        # (see DeclaredSlave); a set casts to the FMI type.
        self.setup_model()
        self.declare_parameters("params")
        self.declare_variables(INPUTS, "inputs")
        self.declare_variables(OUTPUTS, "outputs")
