"""What the plant FMU's state holds besides the slave base's values (fmu_common.fmu_state): the
core `Plant` under "plant.", its fields given by `Plant.state_schema` (docs/fmu-state.md)."""
from __future__ import annotations

from fmu_common.fmu_state import SlaveState

from .interface import INPUTS, OUTPUTS
from .parameters import PlantParameters
from .plant import Plant

PLANT_STATE = SlaveState("plant", PlantParameters, INPUTS, OUTPUTS, new_core=Plant, core_required=True)
