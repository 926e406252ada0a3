"""Monte Carlo sweeps: what to vary, as written on the command line and in spec files.

A sweep is a scenario run N times with some start values drawn from distributions:

    plant.cardiac.frequency=uniform(1.0,1.4)     plant.seed=randint(0,100000)   (both ends included)
    plant.tracker.position_noise.y=normal(1.4,0.2) estimator.gate.position=choice(8,12,16)
    plant.respiration.amplitude=loguniform(2,8)  estimator.synchronize=false    (a constant)

Run i draws its values, in the order the variations are given, from
`numpy.random.default_rng([sweep seed, i])`: any run can be redone alone from the sweep's
seed and its index, or from the values its row holds. Unless a variation names it, the
plant's seed is drawn too (every run its own noise), and the row holds it like any other
value. Names and types are checked against the FMUs' model descriptions before a run
starts (`prepare.py`); every error is one line (a SweepError, a ScenarioError as for
scenario files). The distributions' grammar is in `distributions.py`, the run table in `table.py`.

Sweep specs are small TOML files (shipped ones in orchestration/sweeps/):

    description = "..."
    scenario = "crawl"       # a shipped scenario or a path, relative to the spec file
    n = 1000                 # runs, unless --n says otherwise
    seed = 1                 # the sweep seed
    duration = 30.0          # optional: overrides the scenario's
    [vary]
    "plant.cardiac.frequency" = "uniform(1.0, 1.5)"
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..limits import MAX_RUNS
from ..runs.scenarios import COMPONENTS, read_document
from .distributions import Distribution, parse_distribution
from .errors import SweepError

SHIPPED_SPECS = Path(__file__).parent  # the shipped specs sit beside the modules
SPEC_KEYS = {"description": str, "scenario": str, "n": int, "seed": int, "duration": float, "vary": dict}


@dataclass(frozen=True)
class Variation:
    component: str
    name: str
    distribution: Distribution

    @property
    def key(self) -> str:
        """The run table's column: the FMU variable with its component prefix."""
        return f"{self.component}.{self.name}"


def parse_vary(assignment: str) -> Variation:
    """One `--vary component.NAME=DISTRIBUTION`."""
    target, sep, text = assignment.partition("=")
    component, dot, name = target.strip().partition(".")
    if not sep or not dot or component not in COMPONENTS or not name:
        raise SweepError(f"--vary {assignment}: expected plant.NAME=DIST or estimator.NAME=DIST")
    return Variation(component, name, parse_distribution(text, f"--vary {assignment}"))


@dataclass
class SweepSpec:
    """What to run: a scenario, its variations, the number of runs and the sweep seed."""
    name: str
    scenario: str
    n: int = 100
    seed: int = 1
    vary: list[Variation] = field(default_factory=list)
    duration: float | None = None
    description: str = ""

    def with_vary(self, variations: list[Variation]) -> None:
        """Add variations, replacing any of the same name (the command line over the file)."""
        keys = {v.key for v in variations}
        self.vary = [v for v in self.vary if v.key not in keys] + list(variations)


def shipped_specs() -> list[str]:
    return sorted(p.stem for p in SHIPPED_SPECS.glob("*.toml"))


def load_spec(name_or_path: str) -> SweepSpec:
    """A sweep spec by shipped name (`phantom`) or by path to a TOML file."""
    path = Path(name_or_path)
    if not (path.suffix == ".toml" or path.exists()):
        path = SHIPPED_SPECS / f"{name_or_path}.toml"
        if not path.exists():
            raise SweepError(f"unknown sweep spec '{name_or_path}' (shipped: {', '.join(shipped_specs())})")
    if not path.exists():
        raise SweepError(f"sweep spec not found: {path}")
    document = read_document(path, SPEC_KEYS, SweepError)
    if "scenario" not in document:
        raise SweepError(f"{path.name}: 'scenario' is missing")
    scenario = document["scenario"]
    if scenario.endswith(".toml") and not Path(scenario).is_absolute():
        scenario = str(path.parent / scenario)
    vary = []
    for key, text in document.get("vary", {}).items():
        if not isinstance(text, (str, int, float, bool)):
            raise SweepError(f"{path.name}: [vary] '{key}' must be a string such as \"uniform(1, 2)\"")
        vary.append(parse_vary(f"{key}={text if isinstance(text, str) else _toml_text(text)}"))
    spec = SweepSpec(path.stem, scenario, document.get("n", 100), document.get("seed", 1), vary,
                     float(document["duration"]) if "duration" in document else None,
                     document.get("description", ""))
    check_counts(spec, path.name)
    return spec


def check_counts(spec: SweepSpec, where: str = "sweep") -> None:
    if not 1 <= spec.n <= MAX_RUNS:
        raise SweepError(f"{where}: the number of runs must be 1 .. {MAX_RUNS:,}, got {spec.n}")
    if spec.seed < 0:
        raise SweepError(f"{where}: the sweep seed must be non-negative, got {spec.seed}")
    if spec.duration is not None and not (math.isfinite(spec.duration) and spec.duration > 0):
        raise SweepError(f"{where}: the duration must be positive, got {spec.duration}")


def _toml_text(value: object) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else repr(value)


