"""A sweep spec checked against the FMUs' model descriptions, ready to run: each run's drawn
values, its start values and phase windows, and the fingerprint of its results."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from ..analysis.evaluate import phase_windows
from ..limits import check_int32, check_points
from ..runs.scenarios import COMPONENTS, Scenario, load
from .distributions import Distribution
from .errors import SweepError
from .spec import SweepSpec, Variation, check_counts

SEED_RANGE = (0, 2**31 - 1)  # the plant's seed is an FMI Integer (int32)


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


