"""Scenario files: small TOML documents naming a run's duration, step, seed and start values.

    description = "..."
    duration = 30.0          # s
    step_size = 0.01         # s, the communication step
    seed = 1                 # the plant's seed

    [plant]                  # start values of HeartLanderPlant parameters, by FMU variable name
    "operator.step_interval" = 3.0

    [estimator]              # start values of HeartLanderEstimator parameters
    synchronize = false

Names and types are checked against the built FMUs' model descriptions, so a scenario
can set exactly what an FMI tool could: every error names the file and the key. The
bounds of orchestration.limits are checked too (the number of communication points,
Integers within FMI's 32 bits, finite Reals), before any FMU is loaded.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from .limits import check_int32, check_points

SHIPPED = Path(__file__).parent / "scenarios"
TOP_LEVEL = {"description": str, "duration": float, "step_size": float, "seed": int, "plant": dict, "estimator": dict}
COMPONENTS = ("plant", "estimator")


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

    def start_values(self, component: str) -> dict[str, object]:
        values = dict(getattr(self, component))
        if component == "plant":
            values.setdefault("seed", self.seed)
        return values


def shipped() -> list[str]:
    return sorted(p.stem for p in SHIPPED.glob("*.toml"))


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
    scenario = Scenario(name=path.stem, **document)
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
        for component in COMPONENTS:
            check_start_values(path.name, component, getattr(scenario, component), fmus[component])
    return scenario


def check_start_values(source: str, component: str, values: dict[str, object], fmu: Path) -> None:
    """Every start value names a parameter of the FMU and has its type."""
    if not Path(fmu).exists():
        raise ScenarioError(f"{source}: the {component} FMU is missing: {fmu} (run 'heartlander build')")
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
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


def apply_override(scenario: Scenario, assignment: str) -> None:
    """Apply one `--set component.variable=value` (value parsed as TOML: 3, 0.5, true)."""
    target, sep, text = assignment.partition("=")
    component, dot, name = target.partition(".")
    if not sep or not dot or component not in COMPONENTS or not name:
        raise ScenarioError(f"--set {assignment}: expected plant.NAME=VALUE or estimator.NAME=VALUE")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise ScenarioError(f"--set {assignment}: '{text}' is not a number or true/false") from None
    getattr(scenario, component)[name] = value


def read_document(path: Path, known: dict[str, type], error: type[ScenarioError] = ScenarioError) -> dict:
    """A TOML file's top-level table, every key among `known` and of its type (a float
    takes an int; a bool is no number); each error names the file and the key."""
    try:
        document = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as problem:
        raise error(f"{path.name}: not valid TOML: {problem}") from None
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
