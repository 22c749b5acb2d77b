"""Bodies of the probes (``/healthz``, ``/readyz``) and of the example specs
(``/v1/examples``)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, RootModel

__all__ = ["Health", "Readiness", "ExampleRef", "ExampleList", "ExampleSpec"]


class Health(BaseModel):
    """The process is up."""

    status: str = Field(description='"ok".')


class Readiness(BaseModel):
    """The database and the broker answer."""

    status: str = Field(description='"ready".')
    checks: dict[str, str] = Field(description='Per dependency (database, broker): "ok".')


class ExampleRef(BaseModel):
    """One example spec."""

    name: str
    label: str
    href: str


class ExampleList(BaseModel):
    """The example specs of the paper's cases."""

    items: list[ExampleRef]


class ExampleSpec(RootModel[dict[str, Any]]):
    """A problem spec as stored in ``examples/`` (the body of ``POST /v1/jobs``)."""

    model_config = ConfigDict(json_schema_extra={"$comment": "a ProblemSpec"})
