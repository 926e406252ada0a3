"""Scenario files: small TOML documents naming a run's duration, step, seed and start values.

    description = "..."
    duration = 30.0          # s
    step_size = 0.01         # s, the communication step
    seed = 1                 # the plant's seed

    [plant]                  # start values of HeartLanderPlant parameters, by FMU variable name
    "operator.step_interval" = 3.0

    [estimator]              # start values of HeartLanderEstimator parameters
    synchronize = false

A replay scenario (`kind = "replay"`) drives the estimator FMU alone with a recorded tracker
CSV, as `fmpy simulate --input-file` does (orchestration/runs/replay.py); its step_size is the
record's frame step, it has no [plant], and

    [replay]
    file = "heart-phantom-stereo.csv"   # beside the scenario file, else in orchestration/runs/data
    point = 0                # take columns point<k>.x/y/z as tracker.x/y/z (else the file's own)

    [inputs]                 # constant estimator inputs (default: a still robot, no readouts)
    "ecg.valid" = true

Names and types are checked against the built FMUs' model descriptions, so a scenario
can set exactly what an FMI tool could: every error names the file and the key. The
bounds of orchestration.limits are checked too (the number of communication points,
Integers within FMI's 32 bits, finite Reals), before any FMU is loaded.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from ..limits import LimitError, check_file, check_int32, check_points, read_text

SHIPPED = Path(__file__).parent / "scenarios"
TOP_LEVEL = {"kind": str, "description": str, "duration": float, "step_size": float, "seed": int, "plant": dict,
             "estimator": dict, "replay": dict, "inputs": dict}
COMPONENTS = ("plant", "estimator")
KINDS = ("closed-loop", "replay")
REPLAY_KEYS = {"file": str, "point": int}


class ScenarioError(ValueError):
    """A scenario that cannot run; the message names the file and the offending key."""


@dataclass
class Scenario:
    name: str
    description: str = ""
    duration: float = 30.0
    step_size: float = 0.01
    seed: int = 1
    plant: dict[str, object] = field(default_factory=dict)
    estimator: dict[str, object] = field(default_factory=dict)
    kind: str = "closed-loop"
    replay: dict[str, object] = field(default_factory=dict)  # file, point (replay scenarios)
    inputs: dict[str, object] = field(default_factory=dict)  # constant estimator inputs (replay)
    folder: Path | None = None  # where the scenario file is: a replay file is looked up there first

    def start_values(self, component: str) -> dict[str, object]:
        values = dict(getattr(self, component))
        if component == "plant":
            values.setdefault("seed", self.seed)
        return values


def shipped(kind: str | None = None) -> list[str]:
    """Names of the shipped scenarios (of one kind, if given)."""
    names = sorted(p.stem for p in SHIPPED.glob("*.toml"))
    return names if kind is None else [n for n in names if load(n).kind == kind]


def locate(name_or_path: str) -> Path:
    """A scenario by shipped name (`stepping`) or by path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise ScenarioError(f"scenario file not found: {path}")
        return path
    candidate = SHIPPED / f"{name_or_path}.toml"
    if not candidate.exists():
        raise ScenarioError(f"unknown scenario '{name_or_path}' (shipped: {', '.join(shipped())})")
    return candidate


def load(name_or_path: str, fmus: dict[str, Path] | None = None) -> Scenario:
    """Read and check a scenario; with the FMUs' paths, its start values are checked too."""
    path = locate(name_or_path)
    document = read_document(path, TOP_LEVEL)
    scenario = Scenario(name=path.stem, folder=path.parent, **document)
    check_kind(path.name, scenario)
    for key in ("duration", "step_size"):
        value = float(getattr(scenario, key))
        if not (math.isfinite(value) and value > 0.0):
            raise ScenarioError(f"{path.name}: '{key}' must be positive, got {value!r}")
        setattr(scenario, key, value)
    if scenario.step_size > scenario.duration:
        raise ScenarioError(f"{path.name}: 'step_size' {scenario.step_size} exceeds 'duration' {scenario.duration}")
    check_points(scenario.duration, scenario.step_size, path.name)
    if scenario.seed < 0:
        raise ScenarioError(f"{path.name}: 'seed' must be non-negative, got {scenario.seed}")
    check_int32(scenario.seed, f"{path.name}: 'seed'")
    if fmus is not None:
        check_against(path.name, scenario, fmus)
    return scenario


def check_against(source: str, scenario: Scenario, fmus: dict[str, Path]) -> None:
    """The start values (and a replay's inputs) name variables of the FMUs, with their types."""
    for component in COMPONENTS:
        if component == "plant" and scenario.kind == "replay":
            continue  # no plant in a replay: its FMU need not exist
        check_start_values(source, component, getattr(scenario, component), fmus[component])
    if scenario.kind == "replay":
        check_inputs(source, scenario.inputs, fmus["estimator"])


def check_kind(source: str, scenario: Scenario) -> None:
    """A closed loop has no [replay] or [inputs]; a replay has no [plant] and names its file."""
    if scenario.kind not in KINDS:
        raise ScenarioError(f"{source}: 'kind' must be one of {', '.join(KINDS)}, got {scenario.kind!r}")
    if scenario.kind == "closed-loop":
        for key in ("replay", "inputs"):
            if getattr(scenario, key):
                raise ScenarioError(f"{source}: [{key}] is for kind = \"replay\" only")
        return
    if scenario.plant:
        raise ScenarioError(f"{source}: a replay has no plant: remove [plant]")
    for key, value in scenario.replay.items():
        if key not in REPLAY_KEYS:
            raise ScenarioError(f"{source}: [replay] has no key '{key}' (known: {', '.join(REPLAY_KEYS)})")
        if not _is_a(value, REPLAY_KEYS[key]):
            raise ScenarioError(f"{source}: [replay] '{key}' must be {'an' if key == 'point' else 'a'} "
                                f"{REPLAY_KEYS[key].__name__}, got {value!r}")
    if "file" not in scenario.replay:
        raise ScenarioError(f"{source}: [replay] needs 'file', the recorded tracker CSV")


def check_start_values(source: str, component: str, values: dict[str, object], fmu: Path) -> None:
    """Every start value names a parameter of the FMU and has its type."""
    if not Path(fmu).exists():
        raise ScenarioError(f"{source}: the {component} FMU is missing: {fmu} (run 'heartlander build')")
    variables = {v.name: v for v in model_description(fmu).modelVariables}
    for name, value in values.items():
        variable = variables.get(name)
        if variable is None or variable.causality != "parameter":
            raise ScenarioError(f"{source}: [{component}] has no parameter '{name}'")
        expected = {"Real": float, "Integer": int, "Boolean": bool}[variable.type]
        if not _is_a(value, expected):
            raise ScenarioError(f"{source}: [{component}] '{name}' must be {variable.type}, got {value!r}")
        if variable.type == "Integer":
            check_int32(value, f"{source}: [{component}] '{name}'")
        elif variable.type == "Real" and not math.isfinite(value):
            raise ScenarioError(f"{source}: [{component}] '{name}' must be a finite number, got {value!r}")


def check_inputs(source: str, values: dict[str, object], fmu: Path) -> None:
    """Every [inputs] value names an estimator input other than the tracked position, with its type."""
    variables = {v.name: v for v in model_description(fmu).modelVariables}
    for name, value in values.items():
        variable = variables.get(name)
        if variable is None or variable.causality != "input":
            raise ScenarioError(f"{source}: [inputs] '{name}' is not an input of the estimator")
        if name in ("tracker.x", "tracker.y", "tracker.z"):
            raise ScenarioError(f"{source}: [inputs] '{name}' comes from the recorded file")
        expected = {"Real": float, "Integer": int, "Boolean": bool}[variable.type]
        if not _is_a(value, expected):
            raise ScenarioError(f"{source}: [inputs] '{name}' must be {variable.type}, got {value!r}")


def model_description(fmu: Path):
    """The FMU's model description, once its file is bounded (orchestration.limits); ScenarioError
    naming the file if it is none or no FMU."""
    try:
        check_file(fmu, "fmu")
        return read_model_description(str(fmu))
    except (LimitError, OSError) as problem:
        raise ScenarioError(str(problem)) from None
    except Exception as problem:  # noqa: BLE001 - fmpy's error for a zip, XML or schema problem
        text = str(problem).strip().splitlines()[0] if str(problem).strip() else type(problem).__name__
        raise ScenarioError(f"{fmu}: not an FMU fmpy can read: {text}") from None


def apply_override(scenario: Scenario, assignment: str) -> None:
    """Apply one `--set component.variable=value`: one name, one value (a number or
    true/false, read as TOML reads it: 3, 0.5, 1e-3, nan, true) and nothing else; a replay
    also takes replay.point=K and inputs.NAME=VALUE."""
    target, sep, text = assignment.partition("=")
    component, dot, name = target.partition(".")
    known = COMPONENTS + (("replay", "inputs") if scenario.kind == "replay" else ())
    if not sep or not dot or component not in known or not _NAME.fullmatch(name):
        extra = ", replay.point=K or inputs.NAME=VALUE" if scenario.kind == "replay" else ""
        raise ScenarioError(f"--set {assignment!r}: expected plant.NAME=VALUE or estimator.NAME=VALUE{extra}")
    if not _VALUE.fullmatch(text.strip()):
        raise ScenarioError(f"--set {assignment!r}: {text.strip()!r} is not one number or true/false")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise ScenarioError(f"--set {assignment!r}: {text.strip()!r} is not one number or true/false") from None
    getattr(scenario, component)[name] = value
    if scenario.kind == "replay":  # a plant value or a bad [replay] key is refused here too
        check_kind(f"--set {assignment}", scenario)


# An FMI variable's name as ours are written (`operator.step_interval`, `window.cardiac.lower`), and one
# TOML number or Boolean: a newline, a comment or a second key is no part of either.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*|\[[0-9]+\])*")
_VALUE = re.compile(r"[+-]?(inf|nan|(0|[1-9](_?[0-9])*)(\.[0-9](_?[0-9])*)?([eE][+-]?[0-9](_?[0-9])*)?)|true|false")


def read_document(path: Path, known: dict[str, type], error: type[ScenarioError] = ScenarioError) -> dict:
    """A TOML file's top-level table, every key among `known` and of its type (a float
    takes an int; a bool is no number); each error names the file and the key."""
    try:
        document = tomllib.loads(read_text(path, "toml"))
    except (LimitError, OSError) as problem:
        raise error(str(problem)) from None
    except ValueError as problem:  # TOMLDecodeError, or bytes that are no UTF-8 text
        detail = str(problem).removeprefix(f"{path}: ")
        raise error(f"{path.name}: not valid TOML: {detail}") from None
    for key, value in document.items():
        if key not in known:
            raise error(f"{path.name}: unknown key '{key}' (known: {', '.join(known)})")
        if not _is_a(value, known[key]):
            name = known[key].__name__
            raise error(f"{path.name}: '{key}' must be {'an' if name[0] in 'aeiou' else 'a'} {name}, got {value!r}")
    return document


def _is_a(value: object, kind: type) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)
