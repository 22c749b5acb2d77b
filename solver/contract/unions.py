"""Open discriminated unions of spec classes: the ``model`` and ``cost`` of a problem spec.

A spec field such as ``model`` holds one of several pydantic classes told apart by their
``type`` (``{"type": "planar2", ...}``). A :class:`SpecUnion` is that union kept open: a
model or cost registered later (:func:`solver.formulation.models.register_model`,
:func:`solver.formulation.costs.register_cost`, or from outside the package) adds its spec
class here, and every schema that holds the union, built before or after, validates it,
lists it in its JSON schema and serializes it, with the errors, locations and strictness of
pydantic's own tagged unions (``model.planar2.l1``).

A new model or cost with its spec class is shown in docs/extending.md.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Union, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    GetCoreSchemaHandler,
    GetJsonSchemaHandler,
    TypeAdapter,
    ValidationInfo,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, core_schema

__all__ = ["Strict", "TypedSpec", "SpecUnion", "tag_of"]


class Strict(BaseModel):
    """Base of the spec classes: unknown fields are refused, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class TypedSpec(Strict):
    """A spec class of an open union: its ``type`` (a ``Literal`` in each subclass) names it."""

    type: str


def tag_of(cls: type[BaseModel]) -> str:
    """The ``type`` tag of a spec class (the one value of its ``Literal`` annotation).

    Raises
    ------
    TypeError
        The class has no ``type`` field of a single literal value.
    """
    field = cls.model_fields.get("type")
    values = get_args(field.annotation) if field is not None else ()
    if len(values) != 1 or not isinstance(values[0], str):
        raise TypeError(f"{cls.__name__} needs a field type: Literal['<name>'] to join a union")
    return values[0]


class SpecUnion:
    """The spec classes of one concept by their ``type`` tag, an open tagged union.

    Used as ``Annotated[TypedSpec, union]`` in a pydantic field. Validation is delegated to
    a tagged union of the classes registered at the time (rebuilt when one is added), in the
    outer validation's mode (Python or JSON) and strictness.

    Parameters
    ----------
    name : str
        What the union holds (``"model"``, ``"cost"``), for messages.
    parent : SpecUnion, optional
        A union whose classes this one shares, but for the tags in ``exclude`` (the costs
        a term of a sum may be: every cost but the sum).
    exclude : iterable of str
        Tags of ``parent`` left out.
    """

    def __init__(
        self, name: str, parent: SpecUnion | None = None, exclude: tuple[str, ...] = ()
    ) -> None:
        self.name = name
        self._parent = parent
        self._exclude = frozenset(exclude)
        self._own: dict[str, type[TypedSpec]] = {}
        self._adapter: tuple[tuple[type[TypedSpec], ...], TypeAdapter[Any]] | None = None

    def register(self, cls: type[TypedSpec]) -> type[TypedSpec]:
        """Add a spec class (usable as a class decorator); registering it again is a no-op.

        Raises
        ------
        ValueError
            Another class has the same tag, or this union is a view of a parent.
        """
        if self._parent is not None:
            raise ValueError(f"register {cls.__name__} in the parent union of {self.name!r}")
        tag = tag_of(cls)
        if self._own.get(tag, cls) is not cls:
            raise ValueError(f"a {self.name} spec of type {tag!r} is registered already")
        self._own[tag] = cls
        return cls

    def classes(self) -> dict[str, type[TypedSpec]]:
        """The registered classes by tag, in registration order."""
        if self._parent is None:
            return dict(self._own)
        return {k: c for k, c in self._parent.classes().items() if k not in self._exclude}

    def adapter(self) -> TypeAdapter[Any]:
        """The tagged union of the classes registered now."""
        classes = tuple(self.classes().values())
        if not classes:
            raise ValueError(f"no {self.name} spec class is registered")
        if self._adapter is None or self._adapter[0] != classes:
            union: Any = (
                classes[0]
                if len(classes) == 1
                else Annotated[Union[classes], Field(discriminator="type")]  # noqa: UP007
            )
            self._adapter = (classes, TypeAdapter(union))
        return self._adapter[1]

    def _validator(self, strict: bool) -> CoreSchema:
        def validate(value: Any, info: ValidationInfo) -> Any:
            adapter = self.adapter()
            if info.mode == "json":
                return adapter.validate_json(json.dumps(value), strict=strict, context=info.context)
            return adapter.validate_python(value, strict=strict, context=info.context)

        return core_schema.with_info_plain_validator_function(validate)

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> CoreSchema:
        return core_schema.lax_or_strict_schema(
            lax_schema=self._validator(False), strict_schema=self._validator(True)
        )

    def __get_pydantic_json_schema__(
        self, schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        return handler(self.adapter().core_schema)
