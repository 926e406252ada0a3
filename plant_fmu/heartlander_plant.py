"""FMI 2.0 co-simulation adapter of the plant: HeartLander on the physiological motion phantom.

Its variables are declared in plant_fmu.interface, its parameters in plant_fmu.parameters,
what it does in plant_fmu.adapter (shared with the FMI 3.0 twin).
A bad parameter is logged at exitInitializationMode as an error naming it, and every
doStep then returns fmi2Discard (see fmu_common.slave). No function is defined in this
module: one makes pythonfmu 0.7.0 crash the host when it instantiates the FMU.
"""
from __future__ import annotations

from pythonfmu.default_experiment import DefaultExperiment

from fmu_common.slave import DeclaredSlave
from plant_fmu.adapter import PlantModel
from plant_fmu.interface import INPUTS, OUTPUTS
from plant_fmu.state_schema import PLANT_STATE


class HeartLanderPlant(PlantModel, DeclaredSlave):
    description = ("Physiological motion phantom (beating heart on a respiration slide) with the HeartLander "
                   "inchworm robot, its magnetic tracker, ventilator/ECG rate readouts and the operator's joystick, "
                   "with ground truth")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE = PLANT_STATE

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        # Values by FMI name, read and written directly by the batched get/set (see DeclaredSlave).
        self.setup_model()
        self.declare_parameters("params")
        self.declare_variables(INPUTS, "inputs")
        self.declare_variables(OUTPUTS, "outputs")
