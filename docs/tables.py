"""The docs' generated regions: measured tables from `benchmarks/results/*.json` and the
signals between the FMUs from their interface files.

    python docs/tables.py           rewrite every generated region in docs/*.md
    python docs/tables.py --check   name the regions that differ and exit 1 (the test suite checks the same)

A region is the text between `<!-- begin table: NAME -->` and `<!-- end table -->`, NAME one
of `TABLES`. A region's benchmark JSON must exist: run the benchmark first (its docstring says how).
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RESULTS = ROOT / "benchmarks" / "results"
REGION = re.compile(r"(<!-- begin table: ([\w-]+) -->\n)(.*?)(<!-- end table -->)", re.S)

# benchmark metric: (the docs' label, the limit the test suite asserts), in the docs' order;
# a metric not listed here gets a row of its own, named as the benchmark names it
ACCURACY = {
    "E to 1 mm [s]": ("E within 1 mm after [s]", 2.0),
    "E to 0.5 mm [s]": ("E within 0.5 mm after [s]", 3.0),
    "E rise above initial [mm]": ("E error above its initial value on the way, held output [mm]", 1.0),
    "E rise above initial, filter E = F - R - C [mm]": ("the same on the filter's own E = F - R - C [mm]", 1.0),
    "E RMS after 10 s [mm]": ("E RMS after 10 s, 3-D [mm]", 0.1),
    "F RMS after 10 s [mm]": ("F RMS after 10 s, 3-D [mm] (raw tracker: 2.4)", 0.3),
    "respiration phase error, still [% cycle]": ("respiration phase error, robot still [% of cycle]", 1),
    "cardiac phase error, still [% cycle]": ("cardiac phase error, robot still [% of cycle]", 2),
    "respiration phase error, crawling [% cycle]": ("respiration phase error, crawling [% of cycle]", 1),
    "cardiac phase error, crawling [% cycle]": ("cardiac phase error, crawling [% of cycle]", 2),
    "max lag at a step [s]": ("E lag at the middle of a step [s]", 0.02),
    "max quaternion error stepping [deg]": ("quaternion error while stepping [deg]", 2),
    "recovery after a 3 mm slip [s]": ("back within 1 mm after a 3 mm slip [s]", 1.0),
    "max quaternion error in a slip and 1 s after [deg]": ("quaternion error in a slip and the second after [deg]", 2),
}
RATE_LIMIT_S = 5.0  # benchmarks/rate_tracking.py: a heart-rate step followed within 2 % in 5 s


def _g(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}"


def _table(header: list[str], rows: list[list[str]], right: bool = True) -> str:
    """A Markdown table; every column after the first right-aligned."""
    rule = ["---"] + ["---:" if right else "---"] * (len(header) - 1)
    return "\n".join("| " + " | ".join(cells) + " |" for cells in (header, rule, *rows))


def _machine(result: dict) -> str:
    """Where a speed was measured: the times include whatever else loaded the machine."""
    load = result.get("load_average")
    cpus = result.get("cpus")
    if load is None:
        return "Measured on a shared machine; compare rows of one run, not runs."
    return (f"Measured on a shared machine with {cpus} CPUs and a 1-minute load average of {load:.1f} "
            "at the end of the run (the benchmark itself counts one): compare rows of one run, not runs.")


def estimator_cost(results: Path) -> str:
    r = _load(results, "estimator_cost")
    differences = r["max_state_difference"]  # only for the implementations of the same model
    rows = [[f"`{name}`", f"{us:.1f}", f"{r['ratio_to_filterpy'][name]:.3f}",
             f"{differences[name]:.1e}" if name in differences else "(own model)"]
            for name, us in r["us_per_step"].items()]
    return (_table(["implementation", "us per step", "vs FilterPy", "max state diff"], rows) +
            f"\n\n{r['states']} states, {r['measurements']} measurements, {r['steps']} steps, medians of "
            f"{r['rounds']} rounds, Python {r['python']}. {_machine(r)}")


def estimator_accuracy(results: Path) -> str:
    r = _load(results, "estimator_accuracy")
    values = r["values"]
    rates = list(next(iter(values.values())))
    header = ["metric", "required"] + [f"{rate} {what}" for rate in rates for what in ("worst", "mean")]
    rows = []
    for key in [*ACCURACY, *(k for k in values if k not in ACCURACY)]:
        if key not in values:
            continue
        label, limit = ACCURACY.get(key, (key, None))
        cells = []
        for rate in rates:
            worst, mean = max(values[key][rate]), statistics.fmean(values[key][rate])
            cells += [_marked(worst, limit), _marked(mean, limit)]
        rows.append([label, "-" if limit is None else f"{limit:g}", *cells])
    return (_table(header, rows) + f"\n\n{r['seeds']} seeds per rate; a value in bold is beyond its requirement.")


def _marked(value: float, limit: float | None) -> str:
    text = _g(value, 2) if abs(value) < 1e-2 else _g(value)
    return f"**{text}**" if limit is not None and value > limit else text


def rate_tracking(results: Path) -> str:
    r = _load(results, "rate_tracking")
    rows = []
    for name, case in r["cases"].items():
        times, phases = case["seconds_to_2_percent"], case["phase_error_last_10_s"]
        # the 5 s limit is a heart-rate one: the respiration's search needs four breaths (16 s)
        within = "-" if name.startswith("respiration") else f"{sum(t <= RATE_LIMIT_S for t in times)}/{len(times)}"
        rows.append([name, f"{statistics.median(times):.2f} s", f"{max(times):.2f} s", within,
                     f"{100 * statistics.fmean(phases):.1f} %"])
    verdict = "met" if r["requirement_met"] else "NOT met"
    return (_table(["case", "to 2 %, median", "worst", f"within {RATE_LIMIT_S:g} s", "phase error, last 10 s"], rows)
            + f"\n\n{r['seeds']} seeds per case. The requirement (the first line: every seed within "
              f"{RATE_LIMIT_S:g} s) is {verdict}; a respiration case shows no count, its search needing four breaths (16 s).")


def closed_loop_speed(results: Path) -> str:
    r = _load(results, "closed_loop_speed")
    rows = [[f"`{loop}`", f"{r['fastest_us_per_step'][loop]:.1f}", f"{r['fastest_real_time_factor'][loop]:.1f}",
             f"{r['us_per_step'][loop]:.1f}", f"{r['real_time_factor'][loop]:.1f}",
             f"{r['setup_ms'][loop]:.1f}", f"{r['teardown_ms'][loop]:.1f}"] for loop in r["us_per_step"]]
    need = r["requirement"]
    met = {key: "yes" if ok else "no" for key, ok in need["met"].items()}
    return (_table(["loop", "fastest us/step", "x real time", "median us/step", "x real time", "setup ms", "free ms"], rows)
            + f"\n\nfmi/cores: {r['ratio_fmi_to_cores_fastest']:.2f} (fastest rounds), {r['ratio_fmi_to_cores']:.2f} "
              f"(medians), {r['ratio_fmi_to_cores_paired']:.2f} (median of the paired rounds); fmi rounds at "
              f"{need['min_real_time_factor']:g}x real time or faster: {r['fmi_rounds_at_min_real_time']} of {r['rounds']}; "
              f"max difference between the loops {r['max_difference']:.1e}. Requirements on the fastest rounds: "
              f"{need['min_real_time_factor']:g}x real time {met['real_time_factor']}, at most {need['max_ratio']:g} "
              f"times the cores {met['ratio']}. {r['steps']} steps of {r['step_size_s']:g} s, {r['rounds']} rounds of each. "
              + _machine(r))


def hosts(results: Path) -> str:
    r = _load(results, "hosts")
    master = next((row["us_per_step"] for row in r["hosts"] if row["host"] == "master" and "us_per_step" in row), None)
    rows = []
    for row in r["hosts"]:
        if "error" in row:
            rows.append([f"`{row['host']}`", f"cannot run: {row['error']}", "", "", "", ""])
            continue
        ratio = f"{row['us_per_step'] / master:.2f}" if master else "-"
        rows.append([f"`{row['host']}`", f"{row['us_per_step']:.1f}", ratio, f"{row['setup_ms']:.1f}",
                     f"{row['real_time_factor']:.1f}", f"{row['max_diff_from_master']:.1e}"])
    return (_table(["host", "us per step", "vs master", "setup ms", "x real time", "max diff E"], rows)
            + f"\n\nThe `{r['scenario']}` scenario, {r['duration_s']:g} s at {r['step_s']:g} s, medians of "
              f"{r['rounds']} rounds. " + _machine(r))


def sweep_scaling(results: Path) -> str:
    r = _load(results, "sweep_scaling")
    rows = []
    for workers, seconds in r["scaling_seconds"].items():
        s = statistics.median(seconds)
        rows.append([f"{workers} worker(s)", str(r["scaling_runs"]), f"{s:.1f}", f"{s / r['scaling_runs']:.3f}",
                     f"{60 * r['scaling_runs'] / s:.0f}", f"{r['startup_seconds'][workers]:.1f}"])
    full = r["full_seconds"]
    rows.append([f"full ({r['cpus']} workers)", str(r["full_runs"]), f"{full:.1f}", f"{full / r['full_runs']:.3f}",
                 f"{60 * r['full_runs'] / full:.0f}", "incl."])
    rounds = ", ".join(f"{x:.2f}" for x in r["speedup_rounds"])
    return (_table(["cluster", "runs", "seconds", "s per run", "runs/min", "startup s"], rows)
            + f"\n\nspeedup 2 vs 1 worker: {r['speedup']:.2f} (rounds: {rounds}); tables identical: "
              f"{'yes' if r['tables_identical'] else 'no'}; failed runs in the full sweep: {r['full_failed']}. "
            + _machine(r))


def recorded_motion(results: Path) -> str:
    """benchmarks/recorded_motion.py: every predictor one frame ahead on each recorded point."""
    r = _load(results, "recorded_motion")
    columns = ("F", "hold", "AR(12)", "Fourier", "Fourier residual")
    rows = []
    for point, s in r["scores_mm"].items():
        goal = r["goal"][point]
        rows.append([point, *(f"{s[c]:.3f}" for c in columns), f"{goal['F_to_hold']:.3f}", f"{goal['F_to_ar12']:.3f}",
                     "PASS" if goal["pass"] else "**FAIL**"])
    ranges = []
    for name, (low, high) in r["readme_ranges_mm"].items():
        values = [s[name] for s in r["scores_mm"].values()]
        ranges.append(f"{name} {min(values):.3f}-{max(values):.3f} mm (README {low:.2f}-{high:.2f})")
    return (_table(["point", *(f"{c} [mm]" for c in columns), "F / hold", "F / AR(12)", "goal"], rows)
            + f"\n\nGoal on every point (F <= {r['max_to_hold']:g} x hold and <= {r['max_to_ar12']:g} x AR(12)): "
              f"{'PASS' if r['phantom_passed'] else 'FAIL'}. Baselines over the four points against the data README: "
            + "; ".join(ranges) + ".")


def recorded_ahead(results: Path) -> str:
    """benchmarks/recorded_motion.py: F_ahead on the phantom plant and on the recorded points."""
    r = _load(results, "recorded_motion")
    plant, recorded = r["ahead_mm"]["plant"], r["ahead_mm"]["recorded"]
    points = list(next(iter(recorded.values())))
    header = ["h [s]", "plant F_ahead", "plant F held"] + [f"point {k} {w}" for k in points for w in ("F_ahead", "hold")]
    rows = []
    for h, cells in plant.items():
        whole = abs(float(h) / r["frame_step_s"] - round(float(h) / r["frame_step_s"])) < 1e-9
        rows.append([h if whole else f"{h}*", f"{cells['F_ahead']:.3f}", f"{cells['F held']:.3f}",
                     *(f"{recorded[h][k][w]:.3f}" for k in points for w in ("F_ahead", "hold"))])
    return (_table(header, rows) + "\n\n3-D RMS [mm]. * between recorded frames: the record is interpolated "
            "linearly there, which averages two frames' noise (those rows read low).")


def recorded_records(results: Path) -> str:
    """benchmarks/recorded_motion.py: the three records by lead, every track, with and without readouts."""
    r = _load(results, "recorded_motion")["records"]
    leads = r["leads"]
    header = ["record", "track", "readouts"]
    for label in leads.values():
        header += [f"F {label}", "hold", "AR(12)"]
    header += ["rate error [%]", "octave", "REJECTED [%]", "E [mm]"]
    rows = []
    for s in r["tracks"]:
        for case in ("no readouts", "readouts"):
            run = s[case]
            cells = [s["record"], s["track"], case]
            for lead in leads:
                cells += [f"{run['F'][lead]:.3f}", f"{s['hold'][lead]:.3f}", f"{s['AR(12)'][lead]:.3f}"]
            cells += [f"{100 * run['rate']['error']:.1f}", "**yes**" if run["rate"]["octave"] else "no",
                      f"{100 * run['rejected']:.2f}", f"{run['E_rms']:.3f}"]
            rows.append(cells)
    readouts = r["readouts"]
    return (_table(header, rows) + "\n\n3-D RMS [mm] on the last fifth of each record (in vivo: frames 480-599), by "
            "how far past the last frame seen the prediction is; hold and AR(12) fitted directly for that lead on the "
            "first four fifths. Readouts: in vivo heart_rate "
            f"{readouts['in vivo']['heart_rate']:g} Hz and resp_rate {readouts['in vivo']['resp_rate']:g} Hz; phantom "
            f"{readouts['phantom']['heart_rate']:g} Hz and {readouts['phantom']['resp_rate']:.3f} Hz (the batch fit's "
            "respiration); porcine the plant's own. Rate error: heart_rate_est's mean relative error after 10 s (in vivo: "
            "its distance to 1.66-1.73 Hz). Octave: nearer a half or a double of the truth than the truth itself for "
            "over 1 s.")


def recorded_goals(results: Path) -> str:
    """benchmarks/recorded_motion.py: issue 22's goals, PASS/FAIL with what was measured."""
    r = _load(results, "recorded_motion")
    rows = [[g["goal"], "PASS" if g["pass"] else "**FAIL**", g["measured"]] for g in r["records"]["goals"]]
    return (_table(["goal", "result", "measured"], rows, right=False)
            + f"\n\nAll goals, the phantom's table below included: {'PASS' if r['passed'] else 'FAIL'}. "
              f"Porcine seeds {r['records']['porcine_seeds'][0]}-{r['records']['porcine_seeds'][-1]}; the whole "
              f"benchmark ran in {r['seconds']:.0f} s.")


def uncertainty(results: Path) -> str:
    """benchmarks/uncertainty.py: the coverage of the deviations on the test bed and the recorded tracks."""
    r = _load(results, "uncertainty")
    low, high = r["coverage_goal"]

    def cells(values: list[float]) -> str:
        marked = [f"{100 * v:.1f}" if low <= v <= high else f"**{100 * v:.1f}**" for v in values]
        return " / ".join(marked)
    rows = []
    for name, row in r["testbed"].items():
        nees = row["E NEES"]
        rows.append([name, *(cells(row[q]) for q in ("E", "F", "F_ahead")),
                     f"{nees:.2f}" if r["nees_goal"][0] <= nees <= r["nees_goal"][1] else f"**{nees:.2f}**",
                     f"{100 * row['cardiac_phase']:.1f}", f"{100 * row['heart_rate']:.1f}"])
    bed = _table(["test bed", "E [%]", "F [%]", "F_ahead [%]", "E NEES", "cardiac phase [%]", "heart rate [%]"], rows)
    horizons = list(next(iter(r["recorded"].values()))["per_horizon"])
    rows = [[name, *(cells(row["per_horizon"][h]) for h in horizons), cells(row["pooled"])]
            for name, row in r["recorded"].items()]
    record = _table(["record", *(f"h = {h} s [%]" for h in horizons), "pooled [%]"], rows)
    failed = [goal for goal, ok in r["goals"].items() if not ok]
    return (bed + "\n\n" + record + f"\n\nShare within 1.96 sigma, x / y / z, {r['seeds']} seeds, after "
            f"{r['after_s']:g} s; goal {100 * low:g}-{100 * high:g} % (bold: outside), E NEES "
            f"{r['nees_goal'][0]:g}-{r['nees_goal'][1]:g}. Goals failing: "
            + ("none" if not failed else "; ".join(failed)) + ".")


def signals(results: Path) -> str:
    """The closed loop's connections, by shared name as the master and the SSP make them."""
    from estimator_fmu import interface as estimator
    from plant_fmu import interface as plant
    rows = []
    for source, target, inputs, outputs in (("plant", "estimator", estimator.INPUTS, plant.OUTPUTS),
                                            ("estimator", "plant", plant.INPUTS, estimator.OUTPUTS)):
        by_name = {v.name: v for v in outputs}
        for v in inputs:
            origin = by_name.get(v.name)
            link = f"{source} -> {target}" if origin else f"(start value) -> {target}"
            rows.append([f"`{v.name}`", link, v.kind, v.unit or "-", (origin or v).description])
    return _table(["signal", "from -> to", "type", "unit", "what"], rows, right=False)


TABLES: dict[str, Callable[[Path], str]] = {f.__name__: f for f in (
    estimator_cost, estimator_accuracy, rate_tracking, closed_loop_speed, hosts, sweep_scaling, recorded_motion,
    recorded_ahead, recorded_records, recorded_goals, uncertainty, signals)}


def _load(results: Path, name: str) -> dict:
    path = results / f"{name}.json"
    if not path.exists():
        raise SystemExit(f"{path} is missing: run python benchmarks/{name}.py first")
    return json.loads(path.read_text())


def render(text: str, results: Path = RESULTS) -> str:
    """The text with every generated region made anew."""
    def fill(match: re.Match) -> str:
        begin, name, _, end = match.groups()
        if name not in TABLES:
            raise SystemExit(f"unknown table '{name}' (known: {', '.join(TABLES)})")
        return f"{begin}{TABLES[name](results)}\n{end}"
    return REGION.sub(fill, text)


def stale(docs: Path = DOCS, results: Path = RESULTS) -> list[str]:
    """The pages whose generated regions differ from what the JSON and interface files give."""
    return [page.name for page in sorted(docs.glob("*.md")) if render(page.read_text(), results) != page.read_text()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="rewrite nothing; exit 1 if a region is out of date")
    args = parser.parse_args(argv)
    if args.check:
        pages = stale()
        for page in pages:
            print(f"docs/{page}: generated tables out of date (run python docs/tables.py)", file=sys.stderr)
        return 1 if pages else 0
    for page in sorted(DOCS.glob("*.md")):
        text = page.read_text()
        if render(text) != text:
            page.write_text(render(text))
            print(f"wrote {page.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
