"""The plug-in member of every machine's ``controller`` section.

A machine's scenario type declares its controller section as
``Annotated[ShippedA | ShippedB | PluginControllerConfig, ControllerKinds("machine")]``: a
``kind`` of one of its shipped sections picks that section; any other kind is looked up
among the plug-ins (`dtdc_twin.plugins`) and the rest of the section validated by the
plug-in's own options model, with the same one-line errors (the key path, what is allowed).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Annotated, Any, Union, get_args

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    GetCoreSchemaHandler,
    SerializationInfo,
    Tag,
    ValidationError,
    model_serializer,
)
from pydantic_core import CoreSchema

from dtdc_twin import plugins
from dtdc_twin.config import KeyedError
from dtdc_twin.config_errors import describe, members, names

#: The union tag of the plug-in member.
PLUGIN = "plug-in"


class PluginControllerConfig(BaseModel):
    """A controller section of a plug-in's kind: ``{kind: KIND, **options}``.

    Attributes:
      kind: the plug-in's kind.
      options: its validated options (an instance of the plug-in's options model).
      plugin: the `ControllerPlugin` found for the kind when the scenario was validated.
    """

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)

    kind: str
    options: BaseModel
    plugin: plugins.ControllerPlugin

    @model_serializer(mode="wrap")
    def _flat(self, handler: Callable[[Any], Any], info: SerializationInfo) -> dict[str, Any]:
        """As written in a scenario: the kind and the options side by side."""
        return {"kind": self.kind, **self.options.model_dump(
            mode=info.mode, by_alias=bool(info.by_alias), exclude_unset=info.exclude_unset,
            exclude_defaults=info.exclude_defaults, exclude_none=info.exclude_none)}


class ControllerKinds:
    """Marks a machine's controller union (its shipped sections and
    `PluginControllerConfig`): the member is chosen by ``kind``; a kind that no shipped
    section has is a plug-in's."""

    def __init__(self, machine: str) -> None:
        self.machine = machine

    def __get_pydantic_core_schema__(self, source: Any,
                                     handler: GetCoreSchemaHandler) -> CoreSchema:
        kinds = {kind_of(m): m for m in members(source) if m is not PluginControllerConfig}
        shipped = tuple(kinds)
        plugin = Annotated[PluginControllerConfig,
                           BeforeValidator(functools.partial(_resolve, self.machine, shipped))]
        tagged = (*(Annotated[m, Tag(k)] for k, m in kinds.items()),
                  Annotated[plugin, Tag(PLUGIN)])
        return handler.generate_schema(
            Annotated[Union[tagged], Discriminator(_chooser(frozenset(shipped)))])  # noqa: UP007


def kind_of(section: type[BaseModel]) -> str:
    """The ``kind`` a shipped controller section is written with (its Literal)."""
    field = section.model_fields.get("kind")
    values = get_args(field.annotation) if field is not None else ()
    if len(values) != 1 or not isinstance(values[0], str):
        raise TypeError(f"{section.__name__}.kind must be a Literal of one kind")
    return str(values[0])


def shipped_kinds() -> tuple[str, ...]:
    """Every controller kind a machine ships (no plug-in may take one)."""
    from dtdc_twin import machines

    out: list[str] = []
    for machine in machines.kinds():
        spec = machines.find(machine)
        field = spec.scenario.model_fields.get("controller") if spec else None
        if field is not None:
            out += [kind_of(m) for m in members(field.annotation)
                    if isinstance(m, type) and issubclass(m, BaseModel)
                    and m is not PluginControllerConfig and "kind" in m.model_fields]
    return tuple(dict.fromkeys(out))


def _chooser(shipped: frozenset[str]) -> Callable[[Any], str | None]:
    def kind(value: Any) -> str | None:
        tag = value.get("kind") if isinstance(value, dict) else getattr(value, "kind", None)
        if tag is None:
            return None
        return tag if isinstance(tag, str) and tag in shipped else PLUGIN
    return kind


def _resolve(machine: str, shipped: tuple[str, ...], value: Any) -> Any:
    """A raw section of a kind no shipped section has → `PluginControllerConfig`."""
    if isinstance(value, PluginControllerConfig):
        return value
    kind = value.get("kind")
    available = plugins.installed()
    allowed = ", ".join(shipped) + (f"; installed plug-ins: {', '.join(available)}"
                                    if available else "")
    try:
        plugin = plugins.find(kind) if isinstance(kind, str) else None
    except plugins.PluginError as exc:
        raise KeyedError("controller.kind", str(exc)) from None
    if plugin is None:
        raise KeyedError("controller.kind", f"unknown kind {kind!r} (allowed: {allowed})")
    if plugin.machines and machine not in plugin.machines:
        raise KeyedError("controller.kind", f"plug-in {kind!r} does not run on {machine} "
                         f"(it runs on: {', '.join(plugin.machines)})")
    model = plugin.options
    raw = {k: v for k, v in value.items() if k != "kind"}
    known = {f.alias or n for n, f in model.model_fields.items()}
    for key in raw:
        if key not in known:
            allowed_keys = ", ".join(["kind", *([names(model.model_fields)] if known else [])])
            raise KeyedError(f"controller.{key}", f"unknown key in controller (allowed: "
                             f"{allowed_keys})")
    try:
        options = model.model_validate(raw)
    except ValidationError as exc:
        key, message = describe(exc.errors(include_url=False)[0], raw, model)
        raise KeyedError(f"controller.{key}" if key else "controller", message) from None
    return PluginControllerConfig(kind=kind, options=options, plugin=plugin)
