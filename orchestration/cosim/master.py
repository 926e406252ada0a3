"""The closed loop: plant and estimator FMUs connected by their shared variable names, for FMI
2.0 and 3.0 alike.

Every estimator input with a plant output of the same name is connected, and every plant
input with an estimator output of the same name (the step command). Each communication
step reads both FMUs' outputs at time t, sets the connected inputs, then steps both from
t to t + h (Jacobi): the estimator's command at t reaches the plant at t, its estimate at
t + h is its prediction given measurements up to t.

The plant's robot moves only when step_command rises (`operator.direct` is false by
default), so the estimator's synchronizer decides every step, as in any host that
connects the FMUs by name.

The loop talks to each FMU through a binding, one class per FMI version with the same methods:
`fmi.Component` (FMI 2.0, the default) and `fmi3.Component3` (FMI 3.0: signals are array
elements, `name[i]`). A binding groups signals by type into buffers and binds each FMI call of
a step once (`bind_get`, `bind_set`, `bind_do_step`).
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..limits import MAX_RECORD_BYTES, LimitError, check_points
from .fmi import Component, FmuError, Signals, movable_argument
from .record import Record

PLANT, ESTIMATOR = "plant", "estimator"


@dataclass
class Connection:
    source: str       # component name
    target: str
    names: list[str]  # the shared variable names


def find_connections(components: dict[str, Component]) -> list[Connection]:
    connections = []
    for source, src in components.items():
        outputs = set(src.names("output"))
        for target, dst in components.items():
            if target != source:
                shared = [n for n in dst.names("input") if n in outputs]
                if shared:
                    connections.append(Connection(source, target, shared))
    return connections


class CoSimulation:
    """Instantiate, connect and step the plant and estimator FMUs.

    A step costs one FMI call per type and FMU for the outputs, one per type and connection
    for the inputs (an Integer or Boolean input only when its source changed: FMI inputs
    keep their values) and one doStep per FMU. Each call is bound once (see
    `Component.bind_get`); the outputs go straight into the run's record, one block of
    rows per FMU and type in the FMI type's own C type, whose row pointer moves on each
    step; an input whose source outputs lie side by side in order, with the same type, is
    set straight from the record's row, any other is gathered into a buffer first. The
    blocks become the float columns of the Record at the end.
    """

    def __init__(self, plant_fmu: Path, estimator_fmu: Path, plant_start: dict | None = None,
                 estimator_start: dict | None = None, step_size: float = 0.01, binding: type = Component) -> None:
        if not step_size > 0.0:
            raise ValueError(f"step size must be positive, got {step_size}")
        self.step_size = step_size
        self.components: dict[str, Component] = {}
        try:
            self.components[PLANT] = binding(plant_fmu, PLANT, plant_start)
            self.components[ESTIMATOR] = binding(estimator_fmu, ESTIMATOR, estimator_start)
            self.connections = find_connections(self.components)
            self._outputs = {name: comp.signals(comp.names("output")) for name, comp in self.components.items()}
            self.columns = ["time"] + [n for groups in self._outputs.values() for g in groups for n in g.names]
            self._inputs = self._input_groups()
            self._initialize()
        except Exception:
            self.close()
            raise

    def reset(self, plant_start: dict | None = None, estimator_start: dict | None = None) -> None:
        """Make the same instances ready for a new run from t = 0 with new start values.

        Each FMU is reset (fmi2Reset), set up and given its start values again, then the
        loop is initialized as a fresh one is: a run after a reset equals a run of new
        instances with the same start values, bit for bit, and skips loading the FMUs.
        On failure the instances are freed.
        """
        if not self.components:
            raise RuntimeError("the co-simulation is closed")
        try:
            self.components[PLANT].reset(plant_start)
            self.components[ESTIMATOR].reset(estimator_start)
            self._initialize()
        except Exception:
            self.close()
            raise

    def _input_groups(self) -> list[tuple[str, Signals, list[tuple[Signals, int]]]]:
        """(target, input group, the source output group and index of each input) per connection and type."""
        inputs = []
        for connection in self.connections:
            where = {n: (g, i) for g in self._outputs[connection.source] for i, n in enumerate(g.names)}
            for group in self.components[connection.target].signals(connection.names):
                inputs.append((connection.target, group, [where[n] for n in group.names]))
        return inputs

    def _initialize(self) -> None:
        """Leave initialization plant first, so that the estimator starts from the plant's outputs at t0."""
        self.components[PLANT].exit_initialization()
        plan = _Plan(self, rows=1, gets_of=(PLANT,), sets_of=(ESTIMATOR,))
        plan.move(0)
        _check(plan.gets)
        for gather in plan.gathers:
            gather(0)
        _check((call, comp, function) for call, comp, function, _ in plan.sets)
        self.components[ESTIMATOR].exit_initialization()

    def units(self) -> dict[str, str]:
        units = {"time": "s"}
        for comp in self.components.values():
            for name in comp.names("output"):
                units[name] = comp.unit(name)
        return units

    def run(self, stop_time: float, progress: Callable[[float], None] | None = None) -> Record:
        """Step to stop_time; on an FMU error, stop and return what was recorded with the error."""
        if not self.components:
            raise RuntimeError("the co-simulation is closed")
        steps = check_points(stop_time, self.step_size, "the run") - 1
        self._check_record(steps + 1)
        h = self.step_size
        plan = _Plan(self, rows=steps + 1)
        pointers, gets, gathers, sets = plan.pointers, plan.gets, plan.gathers, plan.sets
        time = ctypes.c_double(0.0)
        do_steps = [(comp.bind_do_step(time, h), comp, f"{comp.prefix}DoStep") for comp in self.components.values()]
        error = None
        done = 0
        try:
            for k in range(steps + 1):
                t = k * h
                for pointer, base, stride in pointers:  # the record's row k
                    pointer.value = base + k * stride
                for call, comp, function in gets:
                    status = call()
                    if status > 1:  # worse than fmi2Warning
                        comp.fail(function, status)
                done = k + 1
                if k == steps:
                    break
                # Jacobi: every input from the outputs at t, then every FMU from t to t + h.
                for gather in gathers:
                    gather(k)
                for call, comp, function, changed in sets:
                    if changed is None or changed(k):
                        status = call()
                        if status > 1:
                            comp.fail(function, status)
                time.value = t
                for call, comp, function in do_steps:
                    status = call()
                    if status > 1:
                        comp.fail(function, status)
                if progress is not None and k % 100 == 0:
                    progress(t)
        except FmuError as failure:
            error = str(failure)
        return Record(self.columns, self.units(), plan.table(done, h), error,
                      {n: list(c.messages) for n, c in self.components.items()},
                      {n: items for c in self.components.values() for n, items in c.enumerations(self.columns).items()})

    def _check_record(self, rows: int) -> None:
        """Refuse, before allocating, a record larger than MAX_RECORD_BYTES: the output blocks
        in their C types and the float table made from them."""
        row = sum(len(g.names) * g.dtype.itemsize for groups in self._outputs.values() for g in groups)
        row += 8 * len(self.columns)
        if rows * row > MAX_RECORD_BYTES:
            raise LimitError(f"the run's record of {rows:,} communication points would take {rows * row / 2**30:.3g} GiB; "
                             f"at most {MAX_RECORD_BYTES / 2**30:g} GiB (docs/bad-input.md)")

    def close(self) -> None:
        for comp in self.components.values():
            comp.close()
        self.components.clear()

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Plan:
    """The bound FMI calls of a run over `rows` communication points, and its record: one
    block of rows per output group, in the group's C type.

    `move(k)` points every get at row k of its block and every side-by-side set at row k
    of its source's block (`pointers`: (c_void_p, base address, row stride); the c_void_p
    is the address held by the pointer argument the calls pass, `fmi.movable_argument`).
    """

    def __init__(self, cosim: CoSimulation, rows: int, gets_of: tuple[str, ...] | None = None,
                 sets_of: tuple[str, ...] | None = None) -> None:
        self.blocks: dict[int, np.ndarray] = {}
        self.pointers: list[tuple[ctypes.c_void_p, int, int]] = []
        self._arguments: dict[int, ctypes._Pointer] = {}  # by base address
        self.gets: list[tuple[Callable[[], int], Component, str]] = []
        self.gathers: list[Callable[[int], None]] = []
        self.sets: list[tuple[Callable[[], int], Component, str, Callable[[int], bool] | None]] = []
        self._groups: list[Signals] = []
        for name, groups in cosim._outputs.items():
            comp = cosim.components[name]
            for group in groups:
                block = np.zeros((rows, len(group.names)), group.dtype)
                self.blocks[id(group)] = block
                self._groups.append(group)
                if gets_of is None or name in gets_of:
                    self.gets.append((comp.bind_get(group, self._pointer(block, 0)), comp, comp.function("Get", group)))
        for target, group, sources in cosim._inputs:
            if sets_of is not None and target not in sets_of:
                continue
            comp = cosim.components[target]
            first, offset = sources[0]
            changed = None
            if _side_by_side(group, sources):
                block = self.blocks[id(first)]
                call = comp.bind_set(group, self._pointer(block, offset))
                if group.dtype.kind != "f":  # an Integer or Boolean input: set when its source changed
                    changed = _changed(block, offset, len(group.names))
            else:
                self.gathers.append(_gather(group, [(self.blocks[id(g)], i) for g, i in sources]))
                call = comp.bind_set(group)
            self.sets.append((call, comp, comp.function("Set", group), changed))

    def _pointer(self, block: np.ndarray, column: int) -> ctypes._Pointer:
        """A pointer argument to block[k, column] that `move(k)` moves; calls reading or writing
        the same place share one (a get and the set straight from its buffer)."""
        base = block.ctypes.data + column * block.itemsize
        if base not in self._arguments:
            argument, address = movable_argument(base)
            self._arguments[base] = argument
            self.pointers.append((address, base, block.strides[0]))
        return self._arguments[base]

    def move(self, k: int) -> None:
        for pointer, base, stride in self.pointers:
            pointer.value = base + k * stride

    def table(self, rows: int, step_size: float) -> np.ndarray:
        """The first `rows` rows as float columns: time, then each group's outputs."""
        data = np.empty((rows, 1 + sum(len(g.names) for g in self._groups)))
        data[:, 0] = np.arange(rows) * step_size  # k * h, as the loop computes t
        column = 1
        for group in self._groups:
            n = len(group.names)
            data[:, column:column + n] = self.blocks[id(group)][:rows]
            column += n
        return data


def _side_by_side(group: Signals, sources: list[tuple[Signals, int]]) -> bool:
    """Whether the group's sources are consecutive values of one output group of its type."""
    first, offset = sources[0]
    return first.kind == group.kind and all(g is first and i == offset + j for j, (g, i) in enumerate(sources))


def _check(calls) -> None:
    for call, comp, function in calls:
        status = call()
        if status > 1:
            comp.fail(function, status)


def _changed(block: np.ndarray, first: int, count: int) -> Callable[[int], bool]:
    """Whether columns first .. first + count - 1 of row k of a block differ from those of the
    row of the previous call (true on the first): called at every step, that is row k - 1,
    which stays as it was written. The row's bytes come from a byte view of the block: 1.7 k
    instructions a call, a numpy row's 1.9 k (two calls a step)."""
    flat = memoryview(block).cast("B")
    stride, start, width = block.strides[0], first * block.itemsize, count * block.itemsize
    last = None

    def changed(k: int) -> bool:
        nonlocal last
        at = k * stride + start
        now = flat[at:at + width].tobytes()
        if now == last:
            return False
        last = now
        return True
    return changed


def _gather(group: Signals, sources: list[tuple[np.ndarray, int]]) -> Callable[[int], None]:
    """Copy each input's source output at row k into the group's buffer, converted as the
    FMI types take them (a float as is, an integer or Boolean truncated to int)."""
    by_block: dict[int, tuple[np.ndarray, list[int], list[int]]] = {}
    for j, (block, i) in enumerate(sources):
        entry = by_block.setdefault(id(block), (block, [], []))
        entry[1].append(i)
        entry[2].append(j)
    moves = [(block, np.array(columns), np.array(targets)) for block, columns, targets in by_block.values()]
    destination, real = group.array, group.dtype.kind == "f"

    def gather(k: int) -> None:
        for block, columns, targets in moves:
            picked = block[k, columns]
            destination[targets] = picked if real else picked.astype(int)
    return gather


def simulate(plant_fmu: Path, estimator_fmu: Path, stop_time: float, step_size: float = 0.01,
             plant_start: dict | None = None, estimator_start: dict | None = None,
             progress: Callable[[float], None] | None = None) -> Record:
    """Run one closed loop from t = 0 to stop_time and free the instances."""
    with CoSimulation(plant_fmu, estimator_fmu, plant_start, estimator_start, step_size) as cosim:
        return cosim.run(stop_time, progress)


__all__ = ["CoSimulation", "Record", "simulate", "FmuError", "find_connections"]
