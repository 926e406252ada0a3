"""FMI 2.0 co-simulation adapter of the plant: HeartLander on the physiological motion phantom.

Its variables are declared in plant_fmu.interface, its parameters in plant_fmu.parameters.
A bad parameter is logged at exitInitializationMode as an error naming it, and every
doStep then returns fmi2Discard (see fmu_common.slave). No function is defined in this
module: one makes pythonfmu 0.7.0 crash the host when it instantiates the FMU.
"""
from __future__ import annotations

from pythonfmu.default_experiment import DefaultExperiment

from fmu_common.slave import DeclaredSlave, starts, zeros
from plant_fmu.interface import INPUTS, OUTPUTS
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant


class HeartLanderPlant(DeclaredSlave):
    author = "HeartLander project"
    description = ("Physiological motion phantom (beating heart on a respiration slide) with the HeartLander "
                   "inchworm robot, its magnetic tracker, ventilator/ECG rate readouts and the operator's joystick, "
                   "with ground truth")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE_ATTRIBUTES = DeclaredSlave.STATE_ATTRIBUTES + ("plant",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.params = PlantParameters()
        self.plant: Plant | None = None
        # Values by FMI name, read and written directly by the batched get/set (see DeclaredSlave).
        self.inputs = starts(INPUTS)
        self.outputs = zeros(OUTPUTS)
        self.declare_parameters("params")
        self.declare_variables(INPUTS, "inputs")
        self.declare_variables(OUTPUTS, "outputs")

    def start(self) -> None:
        self.plant = Plant(self.params, self.start_time)
        self.outputs = self.plant.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        self.plant.step(step_size, self.inputs["step_command"])
        return True
