"""Fuzzing both FMUs through fmpy's FMU2Slave, as a sloppy but real host would drive them.

Hypothesis draws parameters, inputs, call orders, step sizes and state bytes; the cases run
one after another in a child process (tests/fuzz_driver.py --serve), each on a fresh
instance, so that a crash of the host shows as the child's exit code and a hang as the case's
timeout; the case after either starts a new child. The invariants, for every case:
the host survives; every call returns (the child finishes within CASE_TIMEOUT); no output
is NaN or inf after a call that returned fmi2OK; a refused call leaves the instance
usable (a clean run after it steps with fmi2OK). Restoring a crafted state file runs
no code. The examples are derandomized and no database is kept: every run tries the same
cases, all of them in about a minute.
"""
from __future__ import annotations

import json
import math
import pickle
import select
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fuzz_driver import changed
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from estimator_fmu.heartlander_estimator import HeartLanderEstimator
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.status import Status
from fmu_common import state as fmt
from fmu_common.parameters import check_value, declared
from fmu_common.shim import has_shim
from plant_fmu.heartlander_plant import HeartLanderPlant
from plant_fmu.parameters import PlantParameters

DRIVER = Path(__file__).with_name("fuzz_driver.py")
CASE_TIMEOUT = 60.0  # s for a whole case: a hang of any one call fails it
FUZZ = settings(max_examples=25, derandomize=True, database=None, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
FMUS = {"plant": ("HeartLanderPlant", PlantParameters), "estimator": ("HeartLanderEstimator", EstimatorParameters)}
START = {"plant": [], "estimator": [["setReal", ["tracker.qw"], [1.0]]]}  # the estimator's first sample
CLEAN = {"plant": [], "estimator": [["setReal", ["tracker.x", "tracker.y", "tracker.z", "tracker.qw", "tracker.qx",
                                                 "tracker.qy", "tracker.qz", "resp_rate", "heart_rate"],
                                                [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.25, 1.16]],
                                    ["setBoolean", ["tracker.valid", "ventilator.valid", "ecg.valid", "suction.front",
                                                    "suction.back"], [True, True, True, True, True]]]}

# Floats a careless host sends: ordinary values, the IEEE specials, huge and tiny ones.
NASTY = st.one_of(st.floats(-10.0, 10.0), st.sampled_from([math.nan, math.inf, -math.inf, 1e155, -1e155, 1e308,
                                                             -1e308, 5e-324, 0.0, -0.0, 1e6, -1e6]))
STEP = st.one_of(st.just(0.01), st.floats(1e-6, 2.0),
                 st.sampled_from([0.0, -0.01, math.nan, math.inf, 5e-324, 1e6, 1e9, 1e300]))


class Host:
    """The child that runs the cases: started for the first case and again after one that
    ended it, stopped when the module's tests are done."""

    def __init__(self, folder: Path) -> None:
        self.child: subprocess.Popen | None = None
        self.stderr = folder / "host-stderr.txt"

    def run(self, program: str) -> dict:
        """The outcome of one program; fails the test when the host dies or hangs on it."""
        if self.child is None:
            with self.stderr.open("w") as stderr:  # a file: a pipe nobody reads could fill and stall it
                self.child = subprocess.Popen([sys.executable, str(DRIVER), "--serve"], stdin=subprocess.PIPE,
                                              stdout=subprocess.PIPE, stderr=stderr, text=True)
        self.child.stdin.write(program + "\n")
        self.child.stdin.flush()
        if not select.select([self.child.stdout], [], [], CASE_TIMEOUT)[0]:
            self.stop()
            pytest.fail(f"the host hung (> {CASE_TIMEOUT:g} s): {program[:2000]}")
        line = self.child.stdout.readline()
        if not line:
            code = self.child.wait()
            self.child = None
            pytest.fail(f"the host died (exit code {code}): {self.stderr.read_text()[-1500:]}\nprogram: {program[:2000]}")
        return json.loads(line)

    def stop(self) -> None:
        if self.child is not None:
            self.child.kill()
            self.child.wait()
            self.child = None


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Host:
    running = Host(tmp_path_factory.mktemp("host"))
    yield running
    running.stop()


@pytest.fixture(scope="module")
def unzipped(fmu_dir, tmp_path_factory, host) -> dict[str, tuple[str, str, Host]]:
    """Each FMU's path and extracted folder, shared by the cases (the child loads each once), and
    the host that runs them."""
    out = {}
    for component, (name, _) in FMUS.items():
        path = fmu_dir / f"{name}.fmu"
        out[component] = (str(path), str(fmpy.extract(str(path), str(tmp_path_factory.mktemp(name)))), host)
    return out


def run_case(unzipped, component: str, calls: list[list]) -> dict:
    """Run one program of calls on a fresh instance in the host; fail on a crash or a hang."""
    fmu, unzipdir, host = unzipped[component]
    return host.run(json.dumps({"fmu": fmu, "unzipdir": unzipdir, "calls": calls}))


def assert_invariants(outcome: dict, clean_tail: int = 0) -> None:
    """No output is non-finite after an OK call; the last `clean_tail` calls (a clean run) all OK."""
    for entry in outcome["results"]:
        if entry["status"] == 0:
            assert not entry["nonfinite"], f"non-finite outputs after an OK {entry['call']}: {entry['nonfinite']}; " \
                                           f"{outcome['messages'][-5:]}"
    tail = outcome["results"][len(outcome["results"]) - clean_tail:]
    refused = [e["call"] for e in tail if e["status"] != 0]
    assert not refused, f"the instance is not usable after the refused calls: {refused}; {outcome['messages'][-5:]}"


def fresh_run(component: str, steps: int = 20) -> list[list]:
    """A clean run from a reset: what a host does after a failure."""
    return [["reset"], ["setup", 0.0], ["enter"], *START[component], ["exit"], *CLEAN[component],
            *[["step", 0.01]] * steps]


# --- parameters --------------------------------------------------------------------------------
def parameter_values(params_class) -> st.SearchStrategy:
    """A few (name, field, kind, value) settings: in range, at the edges, beyond, non-finite."""
    fields = declared(params_class())

    def value_of(index: int) -> st.SearchStrategy:
        f, meta = fields[index]
        low, high = meta["low"], meta["high"]
        if f.type in ("bool", bool):
            return st.booleans()
        if f.type in ("int", int):
            lo = int(low) if low is not None else -2**31
            hi = int(high) if high is not None else 2**31 - 1
            beyond = [v for v in (lo - 1, hi + 1) if -2**31 <= v < 2**31]  # what an fmi2Integer can carry
            return st.one_of(st.integers(lo, hi), st.integers(-2**31, 2**31 - 1), st.sampled_from(beyond or [lo]))
        inside = st.floats(low if low is not None else -1e3, high if high is not None else 1e3)
        edges = st.sampled_from([v for v in (low, high) if v is not None] or [0.0])
        return st.one_of(inside, inside, edges, NASTY)

    setting = st.integers(0, len(fields) - 1).flatmap(lambda i: value_of(i).map(lambda v: (i, v)))
    return st.lists(setting, min_size=1, max_size=4, unique_by=lambda s: s[0]).map(
        lambda settings: [(fields[i][1]["name"], fields[i][0].name, fields[i][0].type, v) for i, v in settings])


def cast(kind, value):
    return bool(value) if kind in ("bool", bool) else int(value) if kind in ("int", int) else float(value)


def out_of_bounds(params_class, setting: tuple) -> bool:
    """Whether the setting's value is outside its parameter's declared range (or not finite):
    the shim refuses it at the set, and the slave never takes it."""
    name, _, kind, value = setting
    meta = next(meta for _, meta in declared(params_class()) if meta["name"] == name)
    return check_value(meta, cast(kind, value)) is not None


def expected_valid(params_class, settings_: list) -> bool:
    params = params_class()
    for _, field, kind, value in settings_:
        params = replace(params, **{field: cast(kind, value)})
    try:
        params.validate()
    except ValueError:
        return False
    return True


def set_call(name: str, kind, value) -> list:
    op = "setBoolean" if kind in ("bool", bool) else "setInteger" if kind in ("int", int) else "setReal"
    return [op, [name], [value]]


@pytest.mark.slow
@pytest.mark.parametrize("component", list(FMUS))
@FUZZ
@given(data=st.data())
def test_random_parameters_get_the_verdict_of_validate(unzipped, component, data):
    params_class = FMUS[component][1]
    settings_ = data.draw(parameter_values(params_class))
    calls = [["setup", 0.0], ["enter"], *START[component], *[set_call(n, k, v) for n, _, k, v in settings_], ["exit"],
             *CLEAN[component], *[["step", 0.01]] * 20]
    outcome = run_case(unzipped, component, calls + fresh_run(component))
    steps = [e for e in outcome["results"][:len(calls)] if e["call"] == "step"]
    # A value out of bounds is refused at its set and never taken: with the shim the others
    # decide; without it the slave's initialization fails on the refused one.
    refused = [s for s in settings_ if out_of_bounds(params_class, s)]
    shim = has_shim(Path(unzipped[component][0]))
    valid = expected_valid(params_class, [s for s in settings_ if s not in refused]) and (shim or not refused)
    assert all(e["status"] == 0 for e in steps) == valid and any(e["status"] == 0 for e in steps) == valid, \
        f"{settings_}: validate() says {'valid' if valid else 'invalid'}; {outcome['messages'][-3:]}"
    for name, *_ in refused:
        assert any(name in m and ("outside its range" in m or "must be" in m) for m in outcome["messages"]), name
    if not valid:
        assert any(n in " ".join(outcome["messages"]) for n, *_ in settings_), "the refusal names no parameter"
    assert_invariants(outcome, clean_tail=len(fresh_run(component)))


# --- inputs and step sizes ------------------------------------------------------------------------
ESTIMATOR_REALS = ["tracker.x", "tracker.y", "tracker.z", "tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz",
                   "resp_rate", "heart_rate", "drive.vL", "drive.vR"]
ESTIMATOR_BOOLEANS = ["suction.front", "suction.back", "step_request", "tracker.valid", "ventilator.valid", "ecg.valid"]


def estimator_inputs() -> st.SearchStrategy:
    reals = st.lists(st.tuples(st.sampled_from(ESTIMATOR_REALS), NASTY), min_size=1, max_size=4, unique_by=lambda p: p[0])
    booleans = st.lists(st.tuples(st.sampled_from(ESTIMATOR_BOOLEANS), st.booleans()), max_size=2,
                        unique_by=lambda p: p[0])
    return st.tuples(reals, booleans).map(lambda rb: [["setReal", [n for n, _ in rb[0]], [v for _, v in rb[0]]]]
                                         + ([["setBoolean", [n for n, _ in rb[1]], [v for _, v in rb[1]]]] if rb[1] else []))


@pytest.mark.slow
@FUZZ
@given(first=estimator_inputs(), sequence=st.lists(st.tuples(estimator_inputs(), st.integers(1, 40), STEP),
                                                    min_size=1, max_size=8))
def test_estimator_inputs_and_step_sizes_never_poison_it(unzipped, first, sequence):
    calls = [["setup", 0.0], ["enter"], *first, ["exit"]]
    for inputs, repeat, h in sequence:  # a bad input held for `repeat` steps, the last of size h
        calls += inputs + [["step", 0.01]] * (repeat - 1) + [["step", h]]
    tail = CLEAN["estimator"] + [["step", 0.01]] * 300  # clean readings again: back to OK, finite
    outcome = run_case(unzipped, "estimator", calls + tail)
    assert_invariants(outcome, clean_tail=len(tail))


def test_a_1e155_heart_rate_is_ignored_like_a_nan(unzipped):
    calls = [["setup", 0.0], ["enter"], *CLEAN["estimator"], ["exit"], *[["step", 0.01]] * 100,
             ["setReal", ["heart_rate", "resp_rate"], [1e155, 1e155]], *[["step", 0.01]] * 50,
             ["getReal", ["heart_rate_est", "resp_rate_est"]], *CLEAN["estimator"], *[["step", 0.01]] * 50]
    outcome = run_case(unzipped, "estimator", calls)
    assert_invariants(outcome, clean_tail=51)
    rates = next(e["value"] for e in outcome["results"] if e["call"] == "getReal")
    assert rates == pytest.approx([1.16, 0.25], abs=0.02), "the readings outside 0.02-5 Hz reached the filter"


@pytest.mark.parametrize("position, valid", [([math.nan, 0.0, 0.0], True), ([math.inf, 0.0, 0.0], True),
                                             ([1.0, 2.0, 3.0], False), ([1e300, 0.0, 0.0], True)])
def test_the_filter_starts_only_from_a_valid_finite_sample(unzipped, position, valid):
    first = [["setReal", ["tracker.x", "tracker.y", "tracker.z", "tracker.qw"], [*position, 1.0]],
             ["setBoolean", ["tracker.valid"], [valid]]]
    calls = [["setup", 0.0], ["enter"], *first, ["exit"], *[["step", 0.01]] * 30, ["getInteger", ["status"]],
             ["getReal", ["E.x"]], *CLEAN["estimator"], *[["step", 0.01]] * 30, ["getReal", ["E.x"]]]
    outcome = run_case(unzipped, "estimator", calls)
    assert_invariants(outcome, clean_tail=31)
    values = [e["value"] for e in outcome["results"] if e["call"].startswith("get")]
    assert values[0] == [Status.CONVERGING] and values[1] == [0.0], "it started from an unusable sample"
    assert values[2] == pytest.approx([1.0], abs=0.5), "it did not start from the first valid sample"


# --- call orders ----------------------------------------------------------------------------------
def any_call(component: str) -> st.SearchStrategy:
    params = declared(FMUS[component][1]())
    reals = [m["name"] for f, m in params if f.type not in ("bool", bool, "int", int)]
    reals += ESTIMATOR_REALS if component == "estimator" else []
    booleans = [m["name"] for f, m in params if f.type in ("bool", bool)]
    booleans += ESTIMATOR_BOOLEANS if component == "estimator" else ["step_command"]
    integers = [m["name"] for f, m in params if f.type in ("int", int)]
    return st.one_of(
        st.tuples(st.just("setup"), st.sampled_from([0.0, 5.0, -3.0, math.nan, math.inf, 1e300])).map(list),
        st.just(["enter"]), st.just(["exit"]), st.just(["reset"]), st.just(["terminate"]),
        st.just(["getState"]), st.just(["setState"]),
        st.tuples(st.just("step"), STEP).map(list),
        st.tuples(st.just("setReal"), st.sampled_from(reals).map(lambda n: [n]), NASTY.map(lambda v: [v])).map(list),
        st.tuples(st.just("setBoolean"), st.sampled_from(booleans).map(lambda n: [n]),
                  st.booleans().map(lambda v: [v])).map(list),
        st.tuples(st.just("setInteger"), st.sampled_from(integers).map(lambda n: [n]),
                  st.integers(-2**31, 2**31 - 1).map(lambda v: [v])).map(list),
        st.tuples(st.just("getReal"), st.sampled_from([[0], [10**6], [2**32 - 1]])).map(list),  # bad references
        st.tuples(st.just("setReal"), st.sampled_from([[10**6], [2**32 - 1]]), st.just([1.0])).map(list),
    )


@pytest.mark.slow
@pytest.mark.parametrize("component", list(FMUS))
@FUZZ
@given(data=st.data())
def test_random_call_orders_leave_the_instance_usable(unzipped, component, data):
    calls = data.draw(st.lists(st.one_of(any_call(component), st.just(["step", 0.01])), min_size=3, max_size=30))
    tail = fresh_run(component)
    outcome = run_case(unzipped, component, calls + tail)
    assert_invariants(outcome, clean_tail=len(tail))


@pytest.mark.parametrize("component", list(FMUS))
@pytest.mark.parametrize("refused", [["step", 1e9], ["step", math.nan], ["step", -0.01], ["step", 0.0],
                                     ["setReal", ["respiration.ie_ratio"], [math.nan]],
                                     ["setReal", ["respiration.ie_ratio"], [-1.0]]])
def test_a_refused_call_leaves_the_value_and_the_instance_usable(unzipped, component, refused):
    calls = [["setup", 0.0], ["enter"], *START[component], ["exit"], *CLEAN[component], *[["step", 0.01]] * 10,
             refused, ["getReal", ["respiration.ie_ratio"]], *[["step", 0.01]] * 10]
    outcome = run_case(unzipped, component, calls)
    assert_invariants(outcome, clean_tail=10)
    assert next(e["value"] for e in outcome["results"] if e["call"] == "getReal") == [1.0]
    assert "[Error]" in " ".join(outcome["messages"]), "the refusal was not logged"
    if refused[0] == "step":
        assert outcome["results"][-12]["status"] in (2, 3), "a bad step size must be refused (fmi2Discard/Error)"


@pytest.mark.parametrize("component", list(FMUS))
def test_doStep_before_initialization_is_refused(unzipped, component):
    calls = [["step", 0.01], ["setup", 0.0], ["enter"], ["step", 0.01], *START[component], ["exit"],
             *CLEAN[component], *[["step", 0.01]] * 5]
    outcome = run_case(unzipped, component, calls)
    statuses = [e["status"] for e in outcome["results"] if e["call"] == "step"]
    assert statuses[:2] in ([2, 2], [3, 3]) and statuses[2:] == [0] * 5, statuses  # the slave's or the shim's
    assert "refused" in " ".join(outcome["messages"])
    assert_invariants(outcome, clean_tail=5)


# --- state bytes ----------------------------------------------------------------------------------
def started(component: str, steps: int = 30) -> list[list]:
    return [["setup", 0.0], ["enter"], *START[component], ["exit"], *CLEAN[component], *[["step", 0.01]] * steps]


@pytest.mark.slow
@pytest.mark.parametrize("component", list(FMUS))
@FUZZ
@given(damage=st.one_of(st.tuples(st.just("flip"), st.integers(0, 2**40)),
                        st.tuples(st.just("truncate"), st.integers(0, 4000)),
                        st.binary(max_size=300).map(lambda b: ("bytes", b.hex())),
                        st.binary(max_size=300).map(lambda b: ("bytes", (b"HeartLander FMU state 1\n" + b).hex()))))
def test_damaged_or_random_state_bytes_do_not_crash_or_poison(unzipped, component, damage):
    how, where = damage
    restore = ["restore", where] if how == "bytes" else ["restore", "saved", how, where]
    tail = [*CLEAN[component], *[["step", 0.01]] * 20] + fresh_run(component)
    outcome = run_case(unzipped, component, started(component) + [["serialize"], restore] + tail)
    assert_invariants(outcome, clean_tail=len(tail))  # restored or refused, it steps on


class _Trace:
    """Unpickled, it creates a file: the proof that restoring ran code named in the data."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def crafted_states(genuine: bytes, marker: str) -> list[bytes]:
    """A pickle that opens `marker`: under the former pickle format's header, after a genuine
    state, and (where the genuine state is such a pickle) wrapped around it."""
    header = b"HeartLander FMU state 1\n"
    crafted = [header + pickle.dumps({"class": "x", "trace": _Trace(marker)}), genuine + pickle.dumps(_Trace(marker))]
    if genuine.startswith(header):
        try:
            state = pickle.loads(genuine[len(header):])  # our own state of the same run: trusted here
            crafted.append(header + pickle.dumps(state | {"trace": _Trace(marker)}))
        except Exception:  # noqa: BLE001 - a format other than the pickle: the first state is the test
            pass
    return crafted


@pytest.mark.parametrize("component", list(FMUS))
def test_a_crafted_state_file_runs_no_code(unzipped, component, tmp_path):
    saved = run_case(unzipped, component, started(component) + [["serialize"], ["getSaved"]])
    genuine = bytes.fromhex(saved["results"][-1]["value"])
    for number, data in enumerate(crafted_states(genuine, str(tmp_path / "trace"))):
        outcome = run_case(unzipped, component, started(component) + [["restore", data.hex()], ["step", 0.01]])
        assert not (tmp_path / "trace").exists(), f"crafted state {number} ran code on restore"
        assert_invariants(outcome, clean_tail=1)


# --- state values: mutated fields, written by the project's own encoder -----------------------------
# Each FMU's genuine states at a few moments are decoded (fmu_common.state.read), one to three of
# their fields changed, dropped or added, re-encoded with a valid checksum (fmu_common.state.encode)
# and perhaps damaged at the byte level, then restored into a running instance in a child process:
# restored or refused, no call hangs, raises into the host or gives a non-finite output after OK.
STATE_FUZZ = settings(FUZZ, max_examples=12)  # a case takes about 0.1 s in the host child
STATE_FUZZ_LONG = settings(FUZZ, max_examples=300)
MOMENTS = {  # calls after which a state is saved: instantiated, running, stepping (the plant's robot)
    "plant": [[], [["exit"], *[["step", 0.01]] * 30],
              [["setBoolean", ["step_command"], [True]], *[["step", 0.01]] * 25]],
    "estimator": [[], [["exit"], *CLEAN["estimator"], *[["step", 0.01]] * 30],
                  [["setBoolean", ["suction.front"], [False]], ["setReal", ["drive.vL", "drive.vR"], [10.0, 12.0]],
                   *[["step", 0.01]] * 25]],
}


@pytest.fixture(scope="module")
def genuine_states(unzipped) -> dict[str, list[bytes]]:
    """Each FMU's serialized states at MOMENTS, from one run."""
    out = {}
    for component in FMUS:
        calls = [["setup", 0.0], ["enter"], *START[component]]
        for moment in MOMENTS[component]:
            calls += [*moment, ["serialize"], ["getSaved"]]
        outcome = run_case(unzipped, component, calls)
        assert all(e["status"] == 0 for e in outcome["results"] if e["call"] == "serialize"), outcome["messages"][-5:]
        out[component] = [bytes.fromhex(e["value"]) for e in outcome["results"] if e["call"] == "getSaved"]
        assert len(out[component]) == len(MOMENTS[component]) and all(out[component]), outcome["messages"][-5:]
    return out


OTHER_TYPES = st.sampled_from(["text", [1.0], {}, None, True, 1, 1.5, -0.0])


def array_mutation(array: np.ndarray) -> st.SearchStrategy:
    def at(index: int, value: float) -> np.ndarray:
        changed = array.astype(float) if array.dtype != float else array.copy()
        if changed.size:
            changed.flat[index % changed.size] = value
        return changed.astype(array.dtype) if array.dtype == bool else changed
    return st.one_of(st.tuples(st.integers(0, 2**16), NASTY).map(lambda iv: at(*iv)),
                     st.sampled_from([np.append(array, 0), array[:-1], array.astype(np.int64), array * 1e6,
                                      np.zeros((0,)), ~array if array.dtype == bool else -array,
                                      array.reshape(-1, 1)]))


def rng_mutation(value: dict) -> st.SearchStrategy:
    inner = value["state"]
    return st.one_of(
        st.integers(0, 2**128 - 1).map(lambda s: {**value, "state": {**inner, "state": s}}),  # another valid state
        st.sampled_from([{**value, "bit_generator": "MT19937"}, {**value, "state": {"state": -1, "inc": 0}},
                         {**value, "state": {"state": 2**128, "inc": 1}}, {**value, "has_uint32": 2},
                         {k: value[k] for k in list(value)[:2]}, {**value, "uinteger": 1.5}]))


def replacement(value) -> st.SearchStrategy:
    """Values for a field that held `value`: near it, at IEEE's and int64's edges, of other types."""
    if isinstance(value, bool):
        kind = st.sampled_from([not value, 0, 1])
    elif isinstance(value, int):
        kind = st.sampled_from([-1, value + 1, value - 1, 0, 2**31, -2**31 - 1, 2**40, 2**63, -2**63, 10**30])
    elif isinstance(value, float):
        kind = st.one_of(NASTY, st.sampled_from([-value, 1e6 * value, value + 1.0, value * (1 + 1e-12), 0.0]))
    elif isinstance(value, str):
        kind = st.text(max_size=40)
    elif isinstance(value, np.ndarray):
        kind = array_mutation(value)
    elif isinstance(value, dict):
        kind = rng_mutation(value)
    else:  # None
        kind = st.sampled_from([0.0, np.zeros(3), np.zeros(4), "x"])
    return st.one_of(kind, kind, kind, OTHER_TYPES)


def within(field: fmt.Field, value) -> st.SearchStrategy:
    """Values that pass the field's check, at its edges and extremes: such a state is restored, and
    the core must take it in its stride."""
    low = field.low if field.low is not None else -1e308
    high = field.high if field.high is not None else 1e308
    if field.kind == "float":
        edges = [low, high, math.nextafter(low, math.inf), math.nextafter(high, -math.inf), 0.0, -0.0, 5e-324,
                 -5e-324, 1e-300, 1e150, -1e150]
        return st.one_of(st.floats(low, high), st.sampled_from([v for v in edges if low <= v <= high]))
    if field.kind == "int":
        if field.choices:
            return st.sampled_from(field.choices)
        return st.one_of(st.sampled_from([int(max(low, -2**63)), int(min(high, 2**63 - 1))]),
                         st.integers(int(max(low, -2**63)), int(min(high, 2**63 - 1))))
    if field.kind == "bool":
        return st.booleans()
    if field.kind == "array" and isinstance(value, np.ndarray) and value.dtype == float and value.size:
        return st.tuples(st.integers(0, value.size - 1), within(fmt.Field("", "float", low=field.low, high=field.high),
                                                                   0.0)).map(lambda iv: _set_flat(value, *iv))
    if field.kind == "rng" and isinstance(value, dict):
        return rng_mutation(value)
    return st.just(value)


def _set_flat(array: np.ndarray, index: int, item: float) -> np.ndarray:
    changed = array.copy()
    changed.flat[index] = item
    return changed


def mutations(values: dict, fields: dict[str, fmt.Field], core: str) -> st.SearchStrategy:
    """One to three changes of values, most of them the core's: to a value its check refuses or to
    one it passes (at its bounds); or, in one case of ten, a field dropped or added."""
    names = sorted(values)
    checked = sorted(set(names) & set(fields))
    cores = [n for n in checked if n.startswith(core + ".")] or checked

    def refused(pool: list[str]) -> st.SearchStrategy:
        return st.sampled_from(pool).flatmap(lambda n: replacement(values[n]).map(lambda v: ("set", n, v)))

    def passed(pool: list[str]) -> st.SearchStrategy:
        return st.sampled_from(pool).flatmap(lambda n: within(fields[n], values[n]).map(lambda v: ("set", n, v)))

    change = st.one_of(passed(cores), passed(cores), passed(cores), refused(cores), refused(cores),
                       passed(checked), refused(names))
    structural = st.one_of(st.sampled_from(names).map(lambda n: ("drop", n, None)),
                           st.sampled_from([f"{core}._cache", "parameter.unknown"]).map(lambda n: ("set", n, 1.0)))
    changes = st.lists(change, min_size=1, max_size=3)
    return st.one_of(*[changes] * 9, st.lists(structural, min_size=1, max_size=1))


SLAVES = {"plant": HeartLanderPlant, "estimator": HeartLanderEstimator}


def schema_fields(component: str, decoded: fmt.Decoded) -> dict[str, fmt.Field]:
    """The fields a genuine state is checked against: the slave's, and its core's (built as
    restoring builds it)."""
    slave = SLAVES[component]
    fields = {f.name: f for f in slave._slave_schemas()[1].fields}
    params, core = slave._prepare(decoded)
    if core is not None:
        fields.update((f.name, f) for f in core.state_schema().prefixed(slave.STATE.core + ".").fields)
    return fields


def mutated_state(data, genuine: list[bytes], component: str) -> tuple[bytes, list]:
    """A genuine state (drawn), its fields mutated and re-encoded, perhaps damaged at the byte level."""
    name = FMUS[component][0]
    source = genuine[data.draw(st.integers(0, len(genuine) - 1), label="moment")]
    decoded = fmt.read(source, name, "")
    values = dict(decoded.values)
    changes = data.draw(mutations(values, schema_fields(component, decoded), SLAVES[component].STATE.core),
                        label="changes")
    for how, field, value in changes:
        if how == "drop":
            values.pop(field, None)
        else:
            values[field] = value
    encoded = fmt.encode(fmt.StateSchema(decoded.schema, decoded.version, ()), values, name, "")
    damage = data.draw(st.one_of(*[st.none()] * 8, st.tuples(st.just("flip"), st.integers(0, 8 * len(encoded) - 1)),
                                 st.tuples(st.just("truncate"), st.integers(0, len(encoded)))), label="damage")
    if damage is not None:
        encoded = changed(encoded, *damage)
    return encoded, changes


def check_mutated_state(unzipped, genuine_states, component: str, data) -> None:
    encoded, _ = mutated_state(data, genuine_states[component], component)
    tail = fresh_run(component)
    calls = started(component) + [["restore", encoded.hex()], *CLEAN[component], *[["step", 0.01]] * 20]
    outcome = run_case(unzipped, component, calls + tail)
    assert_invariants(outcome, clean_tail=len(tail))


@pytest.mark.parametrize("component", list(FMUS))
@STATE_FUZZ
@given(data=st.data())
def test_mutated_state_values_never_hang_raise_or_poison(unzipped, genuine_states, component, data):
    check_mutated_state(unzipped, genuine_states, component, data)


@pytest.mark.slow
@pytest.mark.parametrize("component", list(FMUS))
@STATE_FUZZ_LONG
@given(data=st.data())
def test_mutated_state_values_never_hang_raise_or_poison_long(unzipped, genuine_states, component, data):
    check_mutated_state(unzipped, genuine_states, component, data)
