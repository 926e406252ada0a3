"""The one error of a sweep that cannot run."""
from __future__ import annotations

from ..runs.scenarios import ScenarioError


class SweepError(ScenarioError):
    """A sweep that cannot run: a bad --vary, spec file or output folder (one line)."""
