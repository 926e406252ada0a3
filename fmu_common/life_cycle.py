"""The FMI life cycle of both slave bases (fmu_common.slave for FMI 2.0, fmu_common.slave3 for
FMI 3.0) and its error policy: one phase, the phases each call is allowed in, one guard.

`Phase` is the instance's place in the FMI life cycle, `ALLOWED` the phases each call may run
in (the Reference FMUs' state mask per function). The binary shim (fmu_common/shim) enforces
the same table before Python is called: its C `enum phase` and masks are written from these
two at build time (`c_header`).

`guarded` is the one guard of every slave method a host reaches: outside its phases a call is
refused (logged; doStep gives Discard), and no exception leaves it, not even a BaseException
(SystemExit, KeyboardInterrupt): pythonfmu turns one into a fatal status and releases the
Python instance, and the host's freeInstance then releases it again and crashes the host.
Instead the guard logs it (`refuse`) and returns the call's refusal value. The calls of every
step (doStep here, get and set in fmu_common.accessors) hold the same check and `refuse` in
their own body: a guard's frame around them costs 24.8 k of a closed-loop step's 576 k
instructions (4 %, benchmarks/step_instructions.py). Besides:

- a ValueError from `start` (a bad parameter) is logged at exitInitializationMode as an error
  naming it and puts the instance in Phase.ERROR, where every doStep returns Discard with that
  message; any other failure there does the same;
- a step size outside [MIN_STEP_SIZE, MAX_STEP_SIZE] is refused with Discard and a message; a
  start time beyond MAX_START_TIME is logged and not taken;
- a parameter set outside its declared range (fmu_common.parameters) is logged as an error
  naming it and not taken, before initialization too; exitInitializationMode then fails naming
  it (Phase.ERROR) unless a valid value was set since. (The shim refuses such a set with
  fmi2Error before Python sees it; this is the rule for a host without the shim.)
- after exitInitializationMode a fixed parameter keeps its value (the set is logged as an
  error), and a tunable one takes a new value only when the parameters with it pass their
  validation.

The phase, the time (the end of the last step) and the failure are saved in the FMU state as
the fields `life_cycle.phase`, `.time` and `.failure` (`LifeCycle.life_cycle_fields`): a
restored state brings back the phase it was taken in, and the shim asks `saved_life_cycle`
for it after fmi2SetFMUstate.

The base gives `log_error`; the model mixin gives `start` and `step`.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from enum import IntEnum
from typing import Any, TypeVar

from .parameters import check_value
from .state import MAX_TEXT, Field, StateError

# The longest communication step a slave takes [s] (11.6 days): the cores' work per step is
# bounded, so that a host's typo cannot make one step run for hours.
MAX_STEP_SIZE = 1e6
# The shortest communication step a slave takes [s]: below it, rates over the step (a speed from
# two positions) leave the range of a double.
MIN_STEP_SIZE = 1e-9
# The largest start time a slave takes [s] (31 years): the plant's clock stays exact to far
# below a step.
MAX_START_TIME = 1e9


class Phase(IntEnum):
    """Where an instance is in the FMI life cycle."""

    INSTANTIATED = 0    # after instantiate or reset: setupExperiment, start values
    INITIALIZATION = 1  # between enter- and exitInitializationMode
    STEPPING = 2        # after exitInitializationMode
    TERMINATED = 3      # after terminate: only reset, free and reading values
    ERROR = 4           # its initialization failed: every doStep is refused naming why; reset it
    FATAL = 5           # the shim's only: pythonfmu returned fmi2Fatal, its Python object is gone

    @property
    def text(self) -> str:
        return _TEXT[self]


# Module constants for the calls of every step: Phase.STEPPING costs an enum lookup (6x an `is`).
_STEPPING, _ERROR = Phase.STEPPING, Phase.ERROR
_TEXT = {Phase.INSTANTIATED: "instantiated (exitInitializationMode has not been called)",
         Phase.INITIALIZATION: "in initialization mode", Phase.STEPPING: "stepping", Phase.TERMINATED: "terminated",
         Phase.ERROR: "failed to initialize", Phase.FATAL: "failed fatally"}

_LIVE = frozenset(Phase) - {Phase.FATAL}
SAVED_PHASES = tuple(p.name for p in Phase if p is not Phase.FATAL)  # a state's life_cycle.phase
# The phases each call may run in, by its FMI 2.0 name without the prefix (FMI 3.0 calls by the
# same names). "Get"/"Set" are the variables' get and set calls; "FMUstate" the state calls;
# "Other" every call not named (logging, status, derivatives, cancelStep).
ALLOWED: dict[str, frozenset[Phase]] = {
    "SetupExperiment": frozenset({Phase.INSTANTIATED}),
    "EnterInitializationMode": frozenset({Phase.INSTANTIATED}),
    "ExitInitializationMode": frozenset({Phase.INITIALIZATION}),
    "DoStep": frozenset({Phase.STEPPING, Phase.ERROR}),  # in ERROR: Discard naming why
    "Terminate": _LIVE,
    "Reset": _LIVE,
    "Get": _LIVE,
    "Set": frozenset({Phase.INSTANTIATED, Phase.INITIALIZATION, Phase.STEPPING, Phase.ERROR}),
    "FMUstate": _LIVE,
    "Other": _LIVE,
}

Method = TypeVar("Method", bound=Callable[..., Any])


def guarded(call: str, refused: Callable[..., Any] | None = None, name: str = "") -> Callable[[Method], Method]:
    """The guard of a slave method that runs FMI call `call` (a key of ALLOWED; `name` in
    messages, default the call's): outside its phases, or when it raises anything, the call is
    logged and returns `refused(*args)` (None without one) instead; an ExitInitializationMode
    that raises leaves the instance in ERROR."""
    allowed = ALLOWED[call]
    name = name or call[0].lower() + call[1:]

    def guard(method: Method) -> Method:
        def checked(self, *args):
            try:
                if self.phase in allowed:
                    return method(self, *args)
                return refuse(self, name, None, None if refused is None else refused(*args))
            except BaseException as error:  # noqa: BLE001 - the guard: see the module docstring
                if call == "ExitInitializationMode":
                    self.phase, self.failure = Phase.ERROR, f"initialization failed: {type(error).__name__}: {error}"
                return refuse(self, name, error, None if refused is None else refused(*args))
        checked.__name__, checked.__doc__, checked.__wrapped__ = method.__name__, method.__doc__, method
        return checked  # type: ignore[return-value]
    return guard


def refuse(slave: Any, name: str, error: BaseException | None, refusal: Any) -> Any:
    """The error policy: logs why call `name` is refused (its phase, or the exception it raised)
    and gives `refusal`, whatever the logging raises (a host's logger may fail too)."""
    try:
        if error is None:
            slave.log_error(f"{name} refused: not allowed while the instance is {slave.phase.text}; it is unchanged")
        else:
            slave.log_error(f"{name} failed: {type(error).__name__}: {error}")
    except BaseException:  # noqa: BLE001 - nothing may leave the guard
        pass
    return refusal


class LifeCycle:
    """Mixin of setup, initialization, step and terminate: `phase` is where the instance is,
    `time` the end of its last step, `failure` why it failed to initialize (in Phase.ERROR)."""

    phase: Phase = Phase.INSTANTIATED
    start_time: float = 0.0
    time: float = 0.0
    failure: str | None = None

    def init_life_cycle(self) -> None:
        self.phase, self.start_time, self.time, self.failure = Phase.INSTANTIATED, 0.0, 0.0, None
        self.refused: dict[str, str] = {}  # parameter name -> why its last set was refused

    # The life cycle's values in the FMU state (fmu_common.fmu_state): the phase by name, the
    # time and the failure. A restored state brings them back, and the shim asks
    # `saved_life_cycle` for the phase and time after fmi2SetFMUstate.
    @classmethod
    def life_cycle_fields(cls) -> tuple[Field, ...]:
        return (Field("life_cycle.phase", "str", choices=SAVED_PHASES),
                Field("life_cycle.time", "float"),
                Field("life_cycle.failure", "str", optional=True))

    def life_cycle_state(self) -> dict[str, Any]:
        failure = self.failure if self.failure is None else self.failure[:MAX_TEXT]
        return {"life_cycle.phase": self.phase.name, "life_cycle.time": float(self.time), "life_cycle.failure": failure}

    def load_life_cycle(self, values: dict[str, Any]) -> None:
        self.phase, self.time = Phase[values["life_cycle.phase"]], values["life_cycle.time"]
        self.failure, self.refused = values["life_cycle.failure"], {}  # the state's parameters replace any refused

    @classmethod
    def life_cycle_initialized(cls, values: dict[str, Any]) -> bool:
        """Whether the saved instance had passed exitInitializationMode with valid parameters;
        StateError where its failure does not go with its phase."""
        phase, failure = Phase[values["life_cycle.phase"]], values["life_cycle.failure"]
        if (failure is None) != (phase is not Phase.ERROR):
            raise StateError(f"field 'life_cycle.failure': {failure!r} does not go with phase {phase.name}")
        return phase in (Phase.STEPPING, Phase.TERMINATED)

    def _set_parameter(self, attribute: str, field: str, meta: dict, value: Any) -> None:
        """Before exitInitializationMode a value within its range is taken (`start` validates
        them together), one outside it refused and remembered until a valid one comes; after
        it a fixed parameter is refused, and a tunable one validated first: a refused set is
        logged as an error and leaves the value as it was."""
        params = getattr(self, attribute)
        name = meta["name"]
        if self.phase in (Phase.INSTANTIATED, Phase.INITIALIZATION):
            problem = check_value(meta, value)
            if problem:
                self.refused[name] = f"{problem} (refused at the set; it stays {getattr(params, field)!r})"
                self.log_error(self.refused[name])
                return
            self.refused.pop(name, None)
            setattr(params, field, value)
            return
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
        if not abs(start_time) <= MAX_START_TIME:  # NaN fails it too
            self.log_error(f"setupExperiment: start time {start_time} refused (|t| <= {MAX_START_TIME:g} s); "
                           f"it stays {self.start_time:g}")
            return False
        self.start_time = self.time = float(start_time)
        return True

    @guarded("EnterInitializationMode")
    def enter_initialization_mode(self) -> None:
        super().enter_initialization_mode()
        self.phase = Phase.INITIALIZATION

    @guarded("ExitInitializationMode")
    def exit_initialization_mode(self) -> None:
        try:
            if self.refused:
                raise ValueError(next(iter(self.refused.values())))
            self.start()
        except ValueError as error:  # a bad parameter, named
            self.phase, self.failure = Phase.ERROR, str(error)
            self.log_error(self.failure)
            return
        self.phase = Phase.STEPPING

    def do_step(self, current_time: float, step_size: float) -> bool:
        """The guard inlined (see the module docstring)."""
        try:
            if self.phase is _STEPPING and MIN_STEP_SIZE <= step_size <= MAX_STEP_SIZE:  # NaN fails it too
                done = self.step(current_time, step_size)
                if done:
                    self.time = current_time + step_size
                return done
            if self.phase is _ERROR:
                self.log_error(f"doStep refused: {self.failure}")
            elif self.phase is not _STEPPING:
                return refuse(self, "doStep", None, False)
            else:
                self.log_error(f"doStep refused: the step size must be in [{MIN_STEP_SIZE:g}, {MAX_STEP_SIZE:g}] s, "
                               f"got {step_size}")
            return False
        except BaseException as error:  # noqa: BLE001 - the guard, inlined
            return refuse(self, "doStep", error, False)

    @guarded("Terminate")
    def terminate(self) -> None:
        super().terminate()
        self.phase = Phase.TERMINATED


def saved_life_cycle(state: Any) -> tuple[int, float]:
    """(phase, time) that restoring `state`, an FMU state of a slave's hooks, gave the instance:
    the shim asks it after fmi2SetFMUstate. (-1, nan) for anything else."""
    values = state.get("values") if type(state) is dict and not state.get("refused") else None
    if type(values) is not dict:
        return -1, math.nan
    phase, time = values.get("life_cycle.phase"), values.get("life_cycle.time")
    if phase not in SAVED_PHASES or type(time) is not float:
        return -1, math.nan
    return int(Phase[phase]), time


def c_header() -> str:
    """The shim's C declarations of Phase and ALLOWED (shim_life_cycle.h)."""
    lines = ["/* Written by fmu_common/shim from fmu_common/life_cycle.py: Phase and ALLOWED. */",
             "enum phase { " + ", ".join(f"{p.name} = {p.value}" for p in Phase) + " };",
             "static const char *PHASE_NAMES[] = {" + ", ".join(f'"{p.text}"' for p in Phase) + "};"]
    for call, phases in ALLOWED.items():
        mask = sum(1 << p for p in phases)
        lines.append(f"#define ALLOWED_{call} 0x{mask:02x}u /* {', '.join(p.name for p in sorted(phases))} */")
    return "\n".join(lines) + "\n"
