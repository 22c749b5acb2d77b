"""Bounded numbers of the request bodies (the API's edge protection), defined once for the
similarity schemas and the fits."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

__all__ = ["MAX_MAGNITUDE", "Value"]

#: Largest magnitude of a sample, time, coefficient or filter value: far beyond any
#: measured movement, and small enough that the projections (powers up to the 2m-th of
#: the samples, eqs 13, 20) and d_AB (eq. 22) cannot overflow.
MAX_MAGNITUDE = 1e12
#: A finite float within ``[-MAX_MAGNITUDE, MAX_MAGNITUDE]``.
Value = Annotated[float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False)]
