"""Helpers shared by the plant tests: running the plant FMU with fmpy, and signal analysis."""
from __future__ import annotations

from functools import cache
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from orchestration.cosim.fmi import access_type

DT = 0.01

XYZ = ("x", "y", "z")
WXYZ = ("qw", "qx", "qy", "qz")


# --- running the FMU --------------------------------------------------------------------------

def simulate(fmu: Path, stop_time: float = 30.0, start_values: dict | None = None, **kwargs) -> np.ndarray:
    """fmpy's own master, every output recorded at the communication step DT."""
    return fmpy.simulate_fmu(str(fmu), stop_time=stop_time, output_interval=DT,
                             start_values=dict(start_values or {}), **kwargs)


@cache
def _unpacked(fmu: str):
    description = fmpy.read_model_description(fmu)
    return description, fmpy.extract(fmu)


def variables(fmu: Path) -> dict:
    description, _ = _unpacked(str(fmu))
    return {v.name: v for v in description.modelVariables}


def set_parameters(slave: FMU2Slave, fmu: Path, values: dict) -> None:
    table = variables(fmu)
    for name, value in values.items():
        variable = table[name]
        if variable.type == "Real":
            slave.setReal([variable.valueReference], [float(value)])
        elif variable.type == "Integer":
            slave.setInteger([variable.valueReference], [int(value)])
        else:
            slave.setBoolean([variable.valueReference], [bool(value)])


def new_slave(fmu: Path, instance_name: str = "plant", logger=None) -> FMU2Slave:
    """An instantiated FMU2Slave; `logger(status, message)` receives the FMU's log when given.
    Its ctypes callbacks live on the returned object: keep it alive while the instance is."""
    description, unzipped = _unpacked(str(fmu))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=unzipped,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName=instance_name)
    if logger is None:
        slave.instantiate()
        return slave
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: logger(status, message.decode("utf-8", "replace")))
    callbacks.allocateMemory = fmpy.fmi2.defaultCallbacks.allocateMemory
    callbacks.freeMemory = fmpy.fmi2.defaultCallbacks.freeMemory
    slave._test_callbacks = callbacks  # keep the ctypes callback alive as long as the slave
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    return slave


def run_with_operator(fmu: Path, stop_time: float, start_values: dict | None = None) -> np.ndarray:
    """A hand-written master in which the operator presses the step button whenever the
    plant's joystick has a request pending (the unsynchronized trial): step_command is
    true over a step when step_request is pending and the button was up over the last
    step, so a request that the robot cannot serve yet is pressed again every other step.
    Returns a structured array like fmpy's, with `step_command` recorded as the command
    applied over the step that starts at each time.
    """
    table = variables(fmu)
    outputs = [v for v in table.values() if v.causality == "output"]
    by_type = {kind: [v for v in outputs if access_type(v.type) == kind] for kind in ("Real", "Integer", "Boolean")}
    refs = {kind: [v.valueReference for v in vs] for kind, vs in by_type.items()}
    command_ref = table["step_command"].valueReference
    request_index = [v.name for v in by_type["Boolean"]].index("step_request")

    slave = new_slave(fmu)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        set_parameters(slave, fmu, {"operator.direct": False, **(start_values or {})})  # the button drives the steps
        slave.exitInitializationMode()
        n = int(round(stop_time / DT))
        rows = []
        time, command = 0.0, False
        for i in range(n + 1):
            booleans = slave.getBoolean(refs["Boolean"])
            command = booleans[request_index] and not command
            rows.append((time, *slave.getReal(refs["Real"]), *slave.getInteger(refs["Integer"]),
                         *booleans, command))
            if i == n:
                break
            slave.setBoolean([command_ref], [command])
            slave.doStep(currentCommunicationPoint=time, communicationStepSize=DT)
            time = (i + 1) * DT
        slave.terminate()
    finally:
        slave.freeInstance()
    dtype = ([("time", float)] + [(v.name, float) for v in by_type["Real"]]
             + [(v.name, np.int32) for v in by_type["Integer"]]
             + [(v.name, np.bool_) for v in by_type["Boolean"]] + [("step_command", np.bool_)])
    return np.array(rows, dtype=dtype)


# --- analysis ---------------------------------------------------------------------------------

def vector(result: np.ndarray, prefix: str, names=XYZ) -> np.ndarray:
    """Columns `prefix + name` stacked into an (n, len(names)) array."""
    return np.column_stack([result[prefix + name] for name in names])


def amplitude_spectrum(y: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum of y (mean removed): a cosine of amplitude a gives a."""
    y = np.asarray(y, dtype=float) - np.mean(y)
    spectrum = np.abs(np.fft.rfft(y)) * 2.0 / len(y)
    return np.fft.rfftfreq(len(y), dt), spectrum


def whole_cycles(y: np.ndarray, dt: float, frequency: float) -> np.ndarray:
    """The longest leading part of y that spans a whole number of periods of `frequency`
    (so that it and its harmonics fall on DFT bins, free of leakage)."""
    for n in range(len(y), 0, -1):
        cycles = n * dt * frequency
        if cycles >= 1.0 and abs(cycles - round(cycles)) < 1e-6:
            return y[:n]
    raise ValueError(f"no whole number of {frequency} Hz periods in {len(y) * dt} s")


def cycle_spectrum(y: np.ndarray, dt: float, frequency: float) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude spectrum of y over whole periods of `frequency`."""
    return amplitude_spectrum(whole_cycles(y, dt, frequency), dt)


def line(freqs: np.ndarray, spectrum: np.ndarray, frequency: float) -> float:
    """Amplitude of the spectral line at `frequency`, which must fall on a bin."""
    k = int(np.argmin(np.abs(freqs - frequency)))
    assert abs(freqs[k] - frequency) < 1e-6, f"{frequency} Hz is not on a bin ({freqs[k]} Hz)"
    return float(spectrum[k])


def peak(freqs: np.ndarray, spectrum: np.ndarray, band: tuple[float, float]) -> tuple[float, float]:
    """(frequency, amplitude) of the largest line within band."""
    inside = np.flatnonzero((freqs >= band[0]) & (freqs <= band[1]))
    k = inside[np.argmax(spectrum[inside])]
    return float(freqs[k]), float(spectrum[k])


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product of (n, 4) scalar-first quaternions."""
    pw, px, py, pz = p.T
    qw, qx, qy, qz = q.T
    return np.column_stack([pw * qw - px * qx - py * qy - pz * qz,
                            pw * qx + px * qw + py * qz - pz * qy,
                            pw * qy - px * qz + py * qw + pz * qx,
                            pw * qz + px * qy - py * qx + pz * qw])


def rotation_vectors(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis times angle) of (n, 4) unit quaternions."""
    q = np.where(q[:, :1] < 0.0, -q, q)
    sin_half = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(sin_half, q[:, 0])
    scale = np.where(sin_half > 1e-15, angle / np.maximum(sin_half, 1e-300), 2.0)
    return q[:, 1:] * scale[:, None]


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate the vector v by the unit quaternion q (scalar first)."""
    w, u = q[0], np.asarray(q[1:], dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where a boolean array is true."""
    padded = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(np.diff(padded.astype(int)))
    return list(zip(edges[::2], edges[1::2]))
