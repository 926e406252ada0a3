"""Every estimator FMU input, fuzzed through fmpy with values from {NaN, +-inf, +-1e308, 1e200,
subnormals, +-0}: every doStep returns fmi2OK and no Real output is NaN or inf after it.

The inputs run one after another in one child process with a timeout (a hang or a crash of
the host shows as its exit code, and each input not finished by then fails with it), each
value on a fresh instance: the robot's first motion teaches the turn per
mm, then the value is fed for half a second while the front foot is free (the drive speeds
reach the prediction only then), and the run goes on for half a second more. The plant's one
input, the Boolean step_command, is flipped at random for 20 s (below).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from estimator_fmu.interface import INPUTS

CASE_TIMEOUT = 180.0  # s for one input's values, or the plant's run
INPUTS_TIMEOUT = 600.0  # s for every input's values
VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e200, 5e-324, -5e-324, 1e-310, 0.0, -0.0)
CHILD = r"""
import json, math, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

path, cases = sys.argv[1], json.loads(sys.argv[2])
md = read_model_description(path)
variables = {v.name: v for v in md.modelVariables}
unzipped = extract(path)
reals = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


def fuzz(name, values):
    fuzzed = variables[name]
    results = []
    for value in values:
        value = float(value)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="fuzz")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([variables["tracker.qw"].valueReference], [1.0])
        fmu.exitInitializationMode()
        bad = ""
        for i in range(400):
            t = 0.01 * i
            turning = 1.0 <= t < 2.0
            angle = 0.05 * min(max(t - 1.0, 0.0), 1.0)
            free = turning or 3.0 <= t < 3.5
            setting = {"tracker.x": 1.0 + math.sin(7.3 * t), "tracker.y": 2.0 + math.sin(1.6 * t), "tracker.z": 3.0,
                       "tracker.qw": math.cos(0.5 * angle), "tracker.qz": math.sin(0.5 * angle),
                       "drive.vL": 2.0 if free else 0.0, "drive.vR": 2.0 if free else 0.0}
            booleans = {"suction.front": not free}
            if 3.0 <= t < 3.5:
                if fuzzed.type == "Real":
                    setting[name] = value
                else:
                    booleans[name] = bool(value)
            fmu.setReal([variables[n].valueReference for n in setting], list(setting.values()))
            fmu.setBoolean([variables[n].valueReference for n in booleans], list(booleans.values()))
            try:
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)  # raises unless fmi2OK or a warning
            except Exception as error:
                bad = f"t = {t:.2f}: {type(error).__name__}: {error}"
                break
            outputs = fmu.getReal([v.valueReference for v in reals])
            wrong = [v.name for v, x in zip(reals, outputs) if not math.isfinite(x)]
            if wrong:
                bad = f"t = {t:.2f}: non-finite {wrong}"
                break
        fmu.terminate()
        fmu.freeInstance()
        results.append([repr(value), bad])
    return results


for name, values in cases.items():  # a line for each input as it is done
    print(json.dumps([name, fuzz(name, values)]), flush=True)
"""


def values_of(name: str) -> tuple[float, ...]:
    kind = next(v.kind for v in INPUTS if v.name == name)
    return VALUES if kind == "Real" else (1.0, 0.0)  # a Boolean takes each value as true or false


@pytest.fixture(scope="module")
def fuzzed(estimator_fmu) -> tuple[dict[str, list], str]:
    """Each input's results by name, from one child, and how the child ended."""
    cases = {v.name: values_of(v.name) for v in INPUTS}
    try:
        child = subprocess.run([sys.executable, "-c", CHILD, str(estimator_fmu), json.dumps(cases)],
                               capture_output=True, text=True, timeout=INPUTS_TIMEOUT)
        out, ended = child.stdout, f"exit code {child.returncode}: {child.stderr[-2000:]}"
    except subprocess.TimeoutExpired as hung:
        out = hung.stdout.decode() if isinstance(hung.stdout, bytes) else hung.stdout or ""
        ended = f"hung (> {INPUTS_TIMEOUT:g} s)"
    results = dict(json.loads(line) for line in out.splitlines() if line.startswith("["))
    return results, ended


@pytest.mark.parametrize("name", [v.name for v in INPUTS])
def test_an_input_fuzzed_gets_fmi2ok_and_finite_outputs(fuzzed, name):
    results, ended = fuzzed
    assert name in results, f"the host ended before {name} was done: {ended}"
    assert len(results[name]) == len(values_of(name))
    assert [r for r in results[name] if r[1]] == []


# The plant's one input is the Boolean step_command: fuzzed as a command that flips at random
# (a seeded draw per step), so that steps are started, cut short by a new edge and refused
# while one is under way. Every doStep must return fmi2OK, every Real output stay finite.
PLANT_CHILD = r"""
import json, math, random, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

path, seed = sys.argv[1], int(sys.argv[2])
md = read_model_description(path)
variables = {v.name: v for v in md.modelVariables}
reals = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
gait = variables["truth.gait_phase"].valueReference
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="fuzz")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
draw = random.Random(seed)
command, bad, phases = False, "", set()
for i in range(2000):
    t = 0.01 * i
    if draw.random() < 0.2:
        command = not command
    fmu.setBoolean([variables["step_command"].valueReference], [command])
    try:
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
    except Exception as error:
        bad = f"t = {t:.2f}: {type(error).__name__}: {error}"
        break
    wrong = [v.name for v, x in zip(reals, fmu.getReal([v.valueReference for v in reals])) if not math.isfinite(x)]
    if wrong:
        bad = f"t = {t:.2f}: non-finite {wrong}"
        break
    phases.add(fmu.getInteger([gait])[0])
fmu.terminate()
fmu.freeInstance()
print(json.dumps({"bad": bad, "phases": sorted(phases)}))
"""


@pytest.mark.parametrize("seed", [1, 2])
def test_the_plant_s_step_command_flipped_at_random_gets_fmi2ok_and_finite_outputs(plant_fmu, seed):
    child = subprocess.run([sys.executable, "-c", PLANT_CHILD, str(plant_fmu), str(seed)],
                           capture_output=True, text=True, timeout=CASE_TIMEOUT)
    assert child.returncode == 0, child.stderr[-2000:]
    result = json.loads(child.stdout.strip().splitlines()[-1])
    assert result["bad"] == ""
    assert len(result["phases"]) > 2  # the commands did start steps: the gait went through its phases
