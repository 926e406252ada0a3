"""Analysis of a run's record: the metric declarations (metric_table) and the signals they are
computed from, the paper's evaluation and baseline, predictors, run summaries (results),
figures (PNG and zoomable) and the HTML report."""
