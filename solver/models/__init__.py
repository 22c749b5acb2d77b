"""Mechanical models of the paper: planar two-link arm, four-DOF arm, planar paths."""
