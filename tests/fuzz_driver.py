"""Child process of the fuzz suite: drives one FMU through fmpy's FMU2Slave with a program of
FMI calls read as JSON from stdin, and prints what each call returned as JSON on stdout.

    {"fmu": PATH, "unzipdir": DIR, "calls": [["setup", 0.0], ["enter"], ["setReal", [NAME or VR, ...],
     [VALUE, ...]], ["exit"], ["step", H], ["getState"], ["setState"], ["serialize"],
     ["restore", HEX], ["restoreSaved", "flip", BIT] ...]}

With --serve it reads such programs one a line and answers each with one line, each program on
a fresh instance of its FMU, until stdin ends.

After every call that returns fmi2OK, every Real output is read: the result lists the
outputs that were not finite. A crash or a hang of this process is the suite's failure.
"""
from __future__ import annotations

import json
import math
import sys

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class Driver:
    def __init__(self, fmu: str, unzipdir: str) -> None:
        description = read_model_description(fmu)
        self.variables = {v.name: v for v in description.modelVariables}
        self.outputs = [v.valueReference for v in description.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.output_names = {v.valueReference: v.name for v in description.modelVariables}
        self.slave = FMU2Slave(guid=description.guid, unzipDirectory=unzipdir,
                               modelIdentifier=description.coSimulation.modelIdentifier, instanceName="fuzz")
        self.messages: list[str] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.time = 0.0
        self.state = None
        self.saved = b""

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append(f"[{STATUS_NAMES[status] if 0 <= status < 6 else status}] "
                             f"{message.decode('utf-8', 'replace') if message else ''}")

    def refs(self, names: list) -> list[int]:
        return [n if isinstance(n, int) else self.variables[n].valueReference for n in names]

    def call(self, op: str, *args) -> object:
        s = self.slave
        if op == "setup":
            self.time = args[0]
            return s.setupExperiment(startTime=args[0])
        if op == "enter":
            return s.enterInitializationMode()
        if op == "exit":
            return s.exitInitializationMode()
        if op == "step":
            s.doStep(currentCommunicationPoint=self.time, communicationStepSize=args[0])
            self.time += args[0]
            return None
        if op in ("setReal", "setInteger", "setBoolean"):
            return getattr(s, op)(self.refs(args[0]), args[1])
        if op in ("getReal", "getInteger", "getBoolean"):
            return getattr(s, op)(self.refs(args[0]))
        if op == "reset":
            self.time = 0.0
            return s.reset()
        if op == "terminate":
            return s.terminate()
        if op == "getState":
            self.state = s.getFMUstate()
            return None
        if op == "setState":  # only a state got before (a NULL state is the shim's to refuse)
            return s.setFMUstate(self.state) if self.state is not None else "skipped"
        if op == "serialize":
            self.saved = s.serializeFMUstate(s.getFMUstate())
            return len(self.saved)
        if op == "getSaved":
            return self.saved.hex()
        if op == "restore":  # given bytes, or the saved ones changed
            data = bytes.fromhex(args[0]) if args[0] != "saved" else changed(self.saved, *args[1:])
            s.setFMUstate(s.deSerializeFMUstate(data))
            return None
        raise ValueError(f"unknown call {op}")

    def run(self, calls: list[list]) -> list[dict]:
        results = []
        for op, *args in calls:
            entry: dict = {"call": op, "status": 0}
            try:
                value = self.call(op, *args)
                if op.startswith("get") and op != "getState":
                    entry["value"] = value
            except FMICallException as refused:
                entry["status"] = refused.status
            if entry["status"] == 0:
                values = self.slave.getReal(self.outputs)
                entry["nonfinite"] = [self.output_names[vr] for vr, v in zip(self.outputs, values)
                                      if not math.isfinite(v)]
            results.append(entry)
        return results


def changed(data: bytes, how: str = "same", where: int = 0) -> bytes:
    """The saved state bytes, truncated to `where` bytes or with bit `where` flipped."""
    if how == "truncate":
        return data[:where]
    if how == "flip" and data:
        bit = where % (8 * len(data))
        raw = bytearray(data)
        raw[bit // 8] ^= 1 << (bit % 8)
        return bytes(raw)
    return data


def outcome(program: dict) -> dict:
    """The results of one program's calls on a fresh instance, and the FMU's messages."""
    driver = Driver(program["fmu"], program["unzipdir"])
    results = driver.run(program["calls"])
    driver.slave.freeInstance()
    return {"results": results, "messages": driver.messages}


def main() -> None:
    """One program on stdin; with --serve, programs one a line, each answered by a line."""
    if sys.argv[1:] == ["--serve"]:
        for line in sys.stdin:
            print(json.dumps(outcome(json.loads(line))), flush=True)
    else:
        json.dump(outcome(json.load(sys.stdin)), sys.stdout)


if __name__ == "__main__":
    main()
