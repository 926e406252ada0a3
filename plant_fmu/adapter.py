"""What both FMU adapters of the plant do, FMI 2.0 (heartlander_plant.py) and FMI 3.0
(heartlander_plant_fmi3.py): hold the parameters, inputs and outputs by their interface
names, build the core at exitInitializationMode and step it. The FMI base class around it
(fmu_common.slave or fmu_common.slave3) registers the variables and applies the error policy.
"""
from __future__ import annotations

from fmu_common.interface import starts, zeros

from .interface import INPUTS, OUTPUTS
from .parameters import PlantParameters
from .plant import Plant


class PlantModel:
    INITIAL_INPUTS: tuple[str, ...] = ()  # the plant starts from its parameters alone

    def setup_model(self) -> None:
        self.params = PlantParameters()
        self.plant: Plant | None = None
        self.inputs = starts(INPUTS)
        self.outputs = zeros(OUTPUTS)

    def start(self) -> None:
        self.plant = Plant(self.params, self.start_time)
        self.outputs = self.plant.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        self.plant.step(step_size, self.inputs["step_command"])
        return True
