"""FMI 3.0 co-simulation twin of the plant (pythonfmu3): the same core, parameters and
interface as the FMI 2.0 FMU (heartlander_plant.py), vectors as arrays (see fmu_common.slave3).

The script's module name differs from the FMI 2.0 one: two FMUs whose scripts share a
name clash in one process. No function is defined in this module (see heartlander_plant.py).
"""
from __future__ import annotations

from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment

from fmu_common.slave3 import DeclaredSlave3
from plant_fmu.adapter import PlantModel
from plant_fmu.interface import INPUTS, OUTPUTS
from plant_fmu.state_schema import PLANT_STATE


class HeartLanderPlant(PlantModel, DeclaredSlave3, Fmi3Slave):  # pythonfmu3 finds the class by "Fmi3Slave"
    description = ("Physiological motion phantom (beating heart on a respiration slide) with the HeartLander "
                   "inchworm robot, its magnetic tracker, ventilator/ECG rate readouts and the operator's joystick, "
                   "with ground truth (FMI 3.0)")
    STATE = PLANT_STATE

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.description = HeartLanderPlant.description
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
        self.setup_model()
        self.declare_parameters("params")
        self.declare_interface(INPUTS, "inputs")
        self.declare_interface(OUTPUTS, "outputs")
