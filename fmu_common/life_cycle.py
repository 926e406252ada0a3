"""The life cycle and error policy of both slave bases (fmu_common.slave for FMI 2.0,
fmu_common.slave3 for FMI 3.0): bounded work, late parameter sets, and no exception out.

No exception leaves a life-cycle call, not even a BaseException (SystemExit,
KeyboardInterrupt): pythonfmu turns one into a fatal status and releases the Python
instance, and the host's freeInstance then releases it again and crashes the host.
Instead:

- a ValueError from `start` (a bad parameter) is logged at exitInitializationMode as an
  error naming it, and every doStep then returns Discard with that message; any other
  failure there, or in a step, is logged and the step returns Discard;
- doStep before exitInitializationMode, and a step size outside (0, MAX_STEP_SIZE], are
  refused with Discard and a logged message; a start time beyond MAX_START_TIME is
  logged and not taken;
- after exitInitializationMode a fixed parameter keeps its value (the set is logged as
  an error), and a tunable one takes a new value only when the parameters with it pass
  their validation.

The base gives `log_error`; the model mixin gives `start` and `step`.
"""
from __future__ import annotations

import dataclasses
from typing import Any

# The longest communication step a slave takes [s] (11.6 days): the cores' work per step is
# bounded, so that a host's typo cannot make one step run for hours.
MAX_STEP_SIZE = 1e6
# The largest start time a slave takes [s] (31 years): the plant's clock stays exact to far
# below a step.
MAX_START_TIME = 1e9
# `failure` until exitInitializationMode has built the model: doStep is refused.
NOT_INITIALIZED = "exitInitializationMode has not been called"


class LifeCycle:
    """Mixin of setup, initialization, step and terminate; `failure` holds why steps are refused."""

    failure: str | None = NOT_INITIALIZED
    start_time: float = 0.0

    def _set_parameter(self, attribute: str, field: str, meta: dict, value: Any) -> None:
        """Before exitInitializationMode any value is taken (`start` validates them all);
        after it a fixed parameter is refused, and a tunable one validated first: a refused
        set is logged as an error and leaves the value as it was."""
        params = getattr(self, attribute)
        if self.failure == NOT_INITIALIZED:
            setattr(params, field, value)
            return
        name = meta["name"]
        if not meta["tunable"]:
            self.log_error(f"parameter '{name}' is fixed: set to {value!r} after initialization, refused "
                           f"(it stays {getattr(params, field)!r})")
            return
        trial = dataclasses.replace(params, **{field: value})
        try:
            trial.validate()
        except ValueError as error:
            self.log_error(f"parameter '{name}' = {value!r} refused, it stays {getattr(params, field)!r}: {error}")
            return
        setattr(params, field, value)

    def take_start_time(self, start_time: float) -> bool:
        """setupExperiment's start time, if finite and within MAX_START_TIME; whether taken."""
        try:
            if not abs(start_time) <= MAX_START_TIME:  # NaN fails it too
                self.log_error(f"setupExperiment: start time {start_time} refused (|t| <= {MAX_START_TIME:g} s); "
                               f"it stays {self.start_time:g}")
                return False
            self.start_time = float(start_time)
            return True
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            self.log_error(f"setupExperiment failed: {type(error).__name__}: {error}")
            return False

    def enter_initialization_mode(self) -> None:
        try:
            super().enter_initialization_mode()
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            self.log_error(f"enterInitializationMode failed: {type(error).__name__}: {error}")

    def exit_initialization_mode(self) -> None:
        if self.failure != NOT_INITIALIZED:
            self.log_error("exitInitializationMode refused: the instance is initialized already (reset it first)")
            return
        try:
            self.start()
            self.failure = None
        except ValueError as error:
            self.failure = str(error)
            self.log_error(self.failure)
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            self.failure = f"initialization failed: {type(error).__name__}: {error}"
            self.log_error(self.failure)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failure is not None:
            self.log_error(f"doStep refused: {self.failure}")
            return False
        if not 0.0 < step_size <= MAX_STEP_SIZE:  # NaN fails it too
            self.log_error(f"doStep refused: the step size must be in (0, {MAX_STEP_SIZE:g}] s, got {step_size}")
            return False
        try:
            return self.step(current_time, step_size)
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            self.log_error(f"step at t = {current_time:g} failed: {type(error).__name__}: {error}")
            return False

    def terminate(self) -> None:
        try:
            super().terminate()
        except BaseException as error:  # noqa: BLE001 - see the module docstring
            self.log_error(f"terminate failed: {type(error).__name__}: {error}")
