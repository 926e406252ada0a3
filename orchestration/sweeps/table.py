"""The run table: one row per run (its index, drawn values, metrics, wall time and error) and
its Arrow schema, a column per declared metric (analysis/metric_table.py) typed by its kind."""
from __future__ import annotations

import math

from ..analysis.metric_table import METRICS, declared
from ..extras import require
from .errors import SweepError
from .prepare import Sweep

RUN, WALL_TIME, ERROR = "run", "wall_time_s", "error"  # the run table's columns beside values and metrics
RUNS_DIR = "runs"  # a sweep folder's one JSON file per finished row


def row_file(index: int) -> str:
    """The path of run `index`'s row file, relative to the sweep's folder."""
    return f"{RUNS_DIR}/{index:06d}.json"


def row_of(index: int, values: dict[str, object], metrics: dict[str, object] | None, wall_time: float,
           error: str | None) -> dict[str, object]:
    """One run's row: its index, values, metrics (a time never reached as inf), wall time, error."""
    row: dict[str, object] = {RUN: index, **values}
    for name, value in (metrics or {}).items():
        row[name] = _never_as_inf(declared(name), value)
    row[WALL_TIME] = wall_time
    row[ERROR] = error
    return row


def _never_as_inf(metric, value):
    """A metric declared `never` holds a value never reached (None in the JSON summary) as inf."""
    if not metric.never:
        return value
    if metric.kind == "list":
        return None if value is None else [math.inf if v is None else v for v in value]
    return math.inf if value is None else value


def schema(sweep: Sweep):
    """The run table's Arrow schema: the run, the varied values, every declared metric, wall time, error."""
    require("pyarrow", "sweep")
    import pyarrow as pa
    kinds = {"Real": pa.float64(), "Integer": pa.int64(), "Boolean": pa.bool_()}
    metric_types = {"float": pa.float64(), "int": pa.int64(), "list": pa.list_(pa.float64())}
    fields = [pa.field(RUN, pa.int64())]
    fields += [pa.field(v.key, kinds[sweep.types[v.key]]) for v in sweep.variations]
    fields += [pa.field(metric.name, metric_types[metric.kind]) for metric in METRICS]
    fields += [pa.field(WALL_TIME, pa.float64()), pa.field(ERROR, pa.string())]
    return pa.schema(fields)


def arrow_table(sweep: Sweep, rows: list[dict[str, object]]):
    """The run table (pyarrow), one row per run in index order, typed columns. A row holding a
    column the schema lacks (a metric no longer declared) is a SweepError naming it."""
    require("pyarrow", "sweep")
    import pyarrow as pa
    table_schema = schema(sweep)
    known = set(table_schema.names)
    for row in rows:
        unknown = sorted(set(row) - known)
        if unknown:
            raise SweepError(f"run {row.get(RUN)}: {', '.join(unknown)} not in the run table "
                             "(an undeclared metric or a value the sweep does not vary)")
    ordered = sorted(rows, key=lambda row: row[RUN])
    return pa.Table.from_pylist([{name: row.get(name) for name in table_schema.names} for row in ordered],
                                schema=table_schema)
