"""Analysis of a run's record: metrics, the paper's evaluation and baseline, predictors,
run summaries (results), figures and the HTML report."""
