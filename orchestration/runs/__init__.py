"""Runs: scenario files (scenarios), a run through the FMUs with its files (runner), the
estimator alone on recorded inputs (replay, recording, recorded_motion) and their data."""
