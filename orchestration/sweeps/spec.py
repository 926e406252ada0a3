"""Monte Carlo sweeps: what to vary, how each run's values are drawn, and the run table.

A sweep is a scenario run N times with some start values drawn from distributions:

    plant.cardiac.frequency=uniform(1.0,1.4)     plant.seed=randint(0,100000)   (both ends included)
    plant.tracker.position_noise.y=normal(1.4,0.2) estimator.gate.position=choice(8,12,16)
    plant.respiration.amplitude=loguniform(2,8)  estimator.synchronize=false    (a constant)

Run i draws its values, in the order the variations are given, from
`numpy.random.default_rng([sweep seed, i])`: any run can be redone alone from the sweep's
seed and its index, or from the values its row holds. Unless a variation names it, the
plant's seed is drawn too (every run its own noise), and the row holds it like any other
value. Names and types are checked against the FMUs' model descriptions before a run
starts; every error is one line (a ScenarioError, as for scenario files).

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
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from ..analysis.evaluate import phase_windows
from ..extras import require
from ..limits import MAX_RUNS, check_int32, check_points
from ..runs.scenarios import COMPONENTS, Scenario, ScenarioError, load, read_document

SHIPPED_SPECS = Path(__file__).parent  # the shipped specs sit beside the modules
SEED_RANGE = (0, 2**31 - 1)  # the plant's seed is an FMI Integer (int32)
SPEC_KEYS = {"description": str, "scenario": str, "n": int, "seed": int, "duration": float, "vary": dict}

# The run table's metric columns, in order, with their Arrow types ("list" = list of float64);
# a metric that evaluate() adds later is appended after these, typed from its values.
METRICS: tuple[tuple[str, str], ...] = (
    ("duration_s", "float"), ("E_settling_1mm_s", "float"), ("E_settling_05mm_s", "float"),
    ("E_rms_mm", "float"), ("F_rms_mm", "float"), ("tracker_noise_rms_mm", "float"),
    ("resp_phase_error", "float"), ("cardiac_phase_error", "float"), ("steps", "int"),
    ("ekf_step_lags_s", "list"), ("ekf_max_step_lag_s", "float"), ("baseline_step_lags_s", "list"),
    ("baseline_min_step_lag_s", "float"), ("lag_ratio", "float"), ("quaternion_max_error_stepping_deg", "float"),
    ("slip_recovery_s", "float"), ("onsets", "int"), ("resp_window_share", "float"),
    ("cardiac_window_share", "float"),
    ("E_rise_mm", "float"), ("E_filter_settling_1mm_s", "float"), ("E_filter_rise_mm", "float"),
    ("resp_phase_error_motion", "float"), ("cardiac_phase_error_motion", "float"),
    ("ekf_failed_steps", "int"), ("baseline_failed_steps", "int"), ("baseline_respiration_rate_hz", "float"),
    ("quaternion_max_error_slip_deg", "float"),
)
# evaluate() reports a time that is never reached (a settling time, the lag of a failed step)
# as None (JSON has no inf); in the run table it is inf, so that no failure is dropped.
NEVER_AS_INF = ("E_settling_1mm_s", "E_settling_05mm_s", "E_filter_settling_1mm_s", "ekf_max_step_lag_s",
                "baseline_min_step_lag_s")
LISTS_NEVER_AS_INF = ("ekf_step_lags_s", "baseline_step_lags_s")
_CALL = re.compile(r"^\s*(?P<kind>[a-z]+)\s*\((?P<args>.*)\)\s*$", re.S)


class SweepError(ScenarioError):
    """A sweep that cannot run: a bad --vary, spec file or output folder (one line)."""


@dataclass(frozen=True)
class Distribution:
    """One distribution as written (`text`) and parsed: kind and arguments."""
    kind: str
    args: tuple
    text: str

    def draw(self, rng: np.random.Generator) -> object:
        a = self.args
        if self.kind == "constant":
            return a[0]
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "randint":
            return int(rng.integers(a[0], a[1], endpoint=True))
        return a[int(rng.integers(len(a)))]  # choice

    def kinds(self) -> set[str]:
        """The FMI types whose variables can take every value drawn."""
        if self.kind in ("uniform", "normal", "loguniform"):
            return {"Real"}
        values = self.args
        if all(isinstance(v, bool) for v in values):
            return {"Boolean"}
        if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            return {"Real", "Integer"}
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            return {"Real"}
        return set()


@dataclass(frozen=True)
class Variation:
    component: str
    name: str
    distribution: Distribution

    @property
    def key(self) -> str:
        """The run table's column: the FMU variable with its component prefix."""
        return f"{self.component}.{self.name}"


def parse_distribution(text: str, where: str = "") -> Distribution:
    """`uniform(a,b)`, `normal(mean,std)`, `loguniform(a,b)`, `randint(a,b)` (both ends
    included), `choice(v1,v2,...)` or a constant (a number, true or false)."""
    where = where or text
    match = _CALL.match(text)
    if match is None:
        value = _toml_values(text, where, "a constant")
        if len(value) != 1:
            raise SweepError(f"{where}: expected a number, true/false or DIST(ARGS), got '{text}'")
        return Distribution("constant", tuple(value), text.strip())
    kind, args = match["kind"], tuple(_toml_values(match["args"], where, f"the arguments of {match['kind']}"))
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in args)
    if kind in ("uniform", "normal", "loguniform", "randint"):
        if len(args) != 2 or not numbers:
            raise SweepError(f"{where}: {kind} takes two numbers, got '{match['args'].strip()}'")
        a, b = args
        if kind == "uniform" and not a < b:
            raise SweepError(f"{where}: uniform(a,b) needs a < b")
        if kind == "normal" and not b >= 0:
            raise SweepError(f"{where}: normal(mean,std) needs std >= 0")
        if kind == "loguniform" and not 0 < a < b:
            raise SweepError(f"{where}: loguniform(a,b) needs 0 < a < b")
        if kind == "randint" and not (isinstance(a, int) and isinstance(b, int) and a <= b):
            raise SweepError(f"{where}: randint(a,b) needs integers a <= b")
        return Distribution(kind, (a, b), text.strip())
    if kind == "choice":
        if not args:
            raise SweepError(f"{where}: choice needs at least one value")
        if not (numbers or all(isinstance(v, bool) for v in args)):
            raise SweepError(f"{where}: choice takes numbers or true/false, got '{match['args'].strip()}'")
        return Distribution(kind, args, text.strip())
    raise SweepError(f"{where}: unknown distribution '{kind}' (known: uniform, normal, loguniform, randint, choice)")


def _toml_values(text: str, where: str, what: str) -> list:
    try:
        values = tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        values = None
    if values is None or not all(isinstance(v, (int, float, bool)) for v in values):
        raise SweepError(f"{where}: {what} must be numbers or true/false, got '{text.strip()}'")
    return values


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


@dataclass
class Sweep:
    """A checked spec, ready to run: its scenario (duration applied), each varied
    variable's FMI type, the FMUs and the estimator's default phase windows."""
    spec: SweepSpec
    scenario: Scenario
    variations: list[Variation]
    types: dict[str, str]
    fmus: dict[str, Path]
    guids: dict[str, str]
    default_windows: dict[str, float]

    def values(self, index: int) -> dict[str, object]:
        """Run `index`'s drawn values by column name, cast to their FMI types."""
        rng = np.random.default_rng([self.spec.seed, index])
        drawn = {}
        for variation in self.variations:
            value = variation.distribution.draw(rng)
            kind = self.types[variation.key]
            drawn[variation.key] = float(value) if kind == "Real" else int(value) if kind == "Integer" else bool(value)
        return drawn

    def start_values(self, values: dict[str, object]) -> dict[str, dict[str, object]]:
        """The scenario's start values of each component with the run's values over them."""
        starts = {c: self.scenario.start_values(c) for c in COMPONENTS}
        for key, value in values.items():
            component, _, name = key.partition(".")
            starts[component][name] = value
        return starts

    def windows(self, estimator_start: dict[str, object]) -> dict[str, float]:
        """The phase windows a run used, for its window shares."""
        return {name: float(estimator_start.get(name, default)) for name, default in self.default_windows.items()}

    def fingerprint(self) -> dict:
        """Everything that decides the runs' results except their number: a folder of
        finished runs may be resumed (or extended) only by a sweep of the same fingerprint."""
        s = self.scenario
        return {"scenario": s.name, "duration_s": s.duration, "step_size_s": s.step_size,
                "start_values": {c: s.start_values(c) for c in COMPONENTS}, "seed": self.spec.seed,
                "vary": {v.key: v.distribution.text for v in self.variations}, "fmu_guids": self.guids}


def prepare(spec: SweepSpec, fmus: dict[str, Path]) -> Sweep:
    """Load the scenario and check every variation against the FMUs' model descriptions."""
    check_counts(spec)
    scenario = load(spec.scenario, fmus)
    if scenario.kind != "closed-loop":
        raise SweepError(f"scenario '{scenario.name}' is a {scenario.kind}: a sweep runs closed loops only")
    if spec.duration is not None:
        if spec.duration < scenario.step_size:
            raise SweepError(f"the duration {spec.duration} s is shorter than the step {scenario.step_size} s")
        scenario.duration = float(spec.duration)
        check_points(scenario.duration, scenario.step_size, "the sweep")
    descriptions = {}
    for component in COMPONENTS:
        if not Path(fmus[component]).exists():
            raise SweepError(f"the {component} FMU is missing: {fmus[component]} (run 'heartlander build')")
        descriptions[component] = read_model_description(str(fmus[component]))
    variables = {c: {v.name: v for v in d.modelVariables} for c, d in descriptions.items()}
    variations = list(spec.vary)
    if "plant.seed" not in {v.key for v in variations}:
        variations.append(Variation("plant", "seed", Distribution("randint", SEED_RANGE, "randint({}, {})".format(*SEED_RANGE))))
    types = {}
    for variation in variations:
        variable = variables[variation.component].get(variation.name)
        if variable is None or variable.causality != "parameter":
            raise SweepError(f"--vary {variation.key}: the {variation.component} FMU has no parameter '{variation.name}'")
        if variable.type not in variation.distribution.kinds():
            raise SweepError(f"--vary {variation.key}={variation.distribution.text}: '{variation.name}' is "
                             f"{variable.type}, which {variation.distribution.kind} cannot give"
                             + ("; use randint(a,b), choice of integers or an integer" if variable.type == "Integer" else "")
                             + ("; use choice(true,false) or true/false" if variable.type == "Boolean" else ""))
        if variable.type == "Integer":  # every value a draw can give must fit an fmi2Integer
            for value in variation.distribution.args:
                check_int32(value, f"--vary {variation.key}={variation.distribution.text}")
        elif variable.type == "Real" and not all(math.isfinite(v) for v in variation.distribution.args):
            raise SweepError(f"--vary {variation.key}={variation.distribution.text}: the arguments must be finite")
        types[variation.key] = variable.type
    if len(types) != len(variations):
        raise SweepError(f"a variable is varied twice: {', '.join(v.key for v in variations)}")
    return Sweep(spec, scenario, variations, types, {c: Path(fmus[c]) for c in COMPONENTS},
                 {c: d.guid for c, d in descriptions.items()}, phase_windows(descriptions["estimator"]))


def row_of(index: int, values: dict[str, object], metrics: dict[str, object] | None, wall_time: float,
           error: str | None) -> dict[str, object]:
    """One run's row: its index, values, metrics (a time never reached as inf), wall time, error."""
    row: dict[str, object] = {"run": index, **values}
    for name, value in (metrics or {}).items():
        if name in LISTS_NEVER_AS_INF and value is not None:
            value = [math.inf if v is None else v for v in value]
        row[name] = math.inf if name in NEVER_AS_INF and value is None else value
    row["wall_time_s"] = wall_time
    row["error"] = error
    return row


def arrow_table(sweep: Sweep, rows: list[dict[str, object]]):
    """The run table (pyarrow), one row per run in index order, typed columns."""
    require("pyarrow", "sweep")
    import pyarrow as pa
    kinds = {"Real": pa.float64(), "Integer": pa.int64(), "Boolean": pa.bool_()}
    metric_types = {"float": pa.float64(), "int": pa.int64(), "list": pa.list_(pa.float64())}
    fields = [pa.field("run", pa.int64())]
    fields += [pa.field(v.key, kinds[sweep.types[v.key]]) for v in sweep.variations]
    fields += [pa.field(name, metric_types[kind]) for name, kind in METRICS]
    known = {f.name for f in fields} | {"wall_time_s", "error"}
    extras = sorted({k for row in rows for k in row} - known)
    for name in extras:  # a metric added to evaluate() later
        present = [row[name] for row in rows if row.get(name) is not None]
        kind = "list" if any(isinstance(v, list) for v in present) else \
            "int" if present and all(isinstance(v, int) for v in present) else "float"
        fields.append(pa.field(name, metric_types[kind]))
    fields += [pa.field("wall_time_s", pa.float64()), pa.field("error", pa.string())]
    schema = pa.schema(fields)
    ordered = sorted(rows, key=lambda row: row["run"])
    return pa.Table.from_pylist([{f.name: row.get(f.name) for f in fields} for row in ordered], schema=schema)
