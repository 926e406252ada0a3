"""What the estimator FMU's state holds besides the slave base's values (fmu_common.fmu_state):
the core `Estimator` under "estimator." once the filter has started, its fields given by
`Estimator.state_schema` (docs/fmu-state.md)."""
from __future__ import annotations

from fmu_common.fmu_state import SlaveState
from fmu_common.interface import starts

from .estimator import Estimator
from .interface import INPUTS, OUTPUTS
from .parameters import EstimatorParameters

# The sample a core is built from before a state is loaded into it: the inputs' start values
# with a unit quaternion (the load sets all that the filter keeps of its start).
NEUTRAL_INPUTS = {**starts(INPUTS), "tracker.qw": 1.0}


def new_core(params: EstimatorParameters, start_time: float) -> Estimator:
    """A filter built from valid parameters, to load a state into."""
    return Estimator(params, NEUTRAL_INPUTS)


ESTIMATOR_STATE = SlaveState("estimator", EstimatorParameters, INPUTS, OUTPUTS, new_core=new_core,
                             core_required=False)
