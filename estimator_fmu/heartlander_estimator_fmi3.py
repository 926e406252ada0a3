"""FMI 3.0 co-simulation twin of the estimator (pythonfmu3): the same core, parameters and
interface as the FMI 2.0 FMU (heartlander_estimator.py), vectors as arrays (see fmu_common.slave3).

The script's module name differs from the FMI 2.0 one: two FMUs whose scripts share a
name clash in one process. No function is defined in this module (see heartlander_plant.py).
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment

from estimator_fmu.adapter import EstimatorModel
from estimator_fmu.interface import INPUTS, OUTPUTS
from estimator_fmu.state_schema import ESTIMATOR_STATE
from fmu_common.slave3 import DeclaredSlave3


class HeartLanderEstimator(EstimatorModel, DeclaredSlave3, Fmi3Slave):  # pythonfmu3 finds the class by "Fmi3Slave"
    description = ("Fourier-series Extended Kalman Filter of respiratory and cardiac motion with HeartLander's "
                   "motion model, phase estimation and a step synchronizer (FMI 3.0)")
    STATE = ESTIMATOR_STATE

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.description = HeartLanderEstimator.description
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
        self.setup_model()
        self.declare_parameters("params")
        self.declare_interface(INPUTS, "inputs")
        self.declare_interface(OUTPUTS, "outputs")
