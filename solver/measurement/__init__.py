"""Measured samples before they are expanded: gaps in recordings filled (pure numpy/scipy)."""

from solver.measurement.gaps import Gap, GapError, fill_gaps, missing_runs

__all__ = ["Gap", "GapError", "fill_gaps", "missing_runs"]
