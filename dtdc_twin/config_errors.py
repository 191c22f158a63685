"""Pydantic's validation errors as one line: the user's key path and what is allowed."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from types import UnionType
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel

from dtdc_twin.config import EntryDefaults, KeyedError
from dtdc_twin.inputs import quote


def related_keys(error: Mapping[str, Any]) -> tuple[str, ...]:
    """The other keys a cross-field error depends on (`KeyedError.related`)."""
    cause = (error.get("ctx") or {}).get("error")
    return cause.related if isinstance(cause, KeyedError) else ()


def describe(error: Mapping[str, Any], raw: Any, root: type[BaseModel]) -> tuple[str, str]:
    """(key path, message) for one pydantic error of validating `raw` as `root`, allowed
    values spelt out."""
    kind, ctx, value = error["type"], error.get("ctx") or {}, error.get("input")
    if kind == "value_error" and isinstance(ctx.get("error"), KeyedError):
        return ctx["error"].key, str(ctx["error"])
    loc = list(error["loc"])
    path, holder = _locate(loc[:-1] if kind == "missing" else loc, raw, root)
    if kind == "missing":
        path.append(str(loc[-1]))
    key = ".".join(path)
    if kind == "extra_forbidden":
        allowed = names(holder.model_fields) if holder else "none"
        where = f" in {'.'.join(path[:-1])}" if len(path) > 1 else ""
        return key, f"unknown key{where} (allowed: {allowed})"
    if kind == "missing":
        return key, "required key is missing"
    if kind == "union_tag_invalid":
        allowed = str(ctx.get("expected_tags", "")).replace("'", "")
        return f"{key}.kind" if key else "kind", (
            f"unknown kind {quote(ctx.get('tag'))} (allowed: {allowed})")
    if kind == "union_tag_not_found":
        return key, "needs a 'kind' key"
    if kind == "literal_error" and path and path[-1] == "kind":  # a section of one kind
        allowed = str(ctx.get("expected", "")).replace("'", "")
        return key, f"unknown kind {quote(value)} (allowed: {allowed})"
    message = re.sub(r"^(Input|String|Value|List|Tuple|Dictionary) should ", "must ",
                     str(error["msg"]).removeprefix("Value error, "))
    if kind.endswith(("_type", "_parsing")):
        message = f"{message}, got {quote(value)}"
    return key, " ".join(message.split())


def _locate(loc: Sequence[Any], raw: Any, root: type[BaseModel]
            ) -> tuple[list[str], type[BaseModel] | None]:
    """Follow pydantic's `loc` through the raw data: the user's key path (union-member
    labels dropped) and the model class holding the last key."""
    path: list[str] = []
    node: Any = raw
    annotation: Any = root
    holder: type[BaseModel] | None = None
    for part in loc:
        if isinstance(node, dict) and part in node:
            model = _model_of(annotation, node)
            holder = model
            if model is not None:
                field = next((f for n, f in model.model_fields.items()
                              if (f.alias or n) == part), None)
                annotation = field.annotation if field else Any
            else:
                annotation = _mapping_value(annotation)
            path.append(str(part))
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            path.append(str(part))
            node, annotation = node[part], Any
    return path, holder


def members(annotation: Any) -> list[Any]:
    """The alternatives of a (possibly Annotated, Optional) union annotation."""
    if get_origin(annotation) is Annotated:
        return members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, UnionType):
        return [m for a in get_args(annotation) for m in members(a)]
    return [annotation]


def _model_of(annotation: Any, node: Mapping[str, Any]) -> type[BaseModel] | None:
    """The model class among `annotation`'s alternatives that validates `node`."""
    models = [m for m in members(annotation) if isinstance(m, type) and issubclass(m, BaseModel)]
    if len(models) == 1:
        return models[0]
    for model in models:
        tag = model.model_fields.get("kind")
        if tag is not None and node.get("kind") in get_args(tag.annotation):
            return model
    return None


def _mapping_value(annotation: Any) -> Any:
    for member in members(annotation):
        if get_origin(member) is dict:
            return get_args(member)[1]
    return Any


def default_value(root: type[BaseModel], raw: Any, path: Sequence[str | int]) -> Any:
    """The default of the scenario type `root` at key `path` (list indices as ints), the
    entries of a mapping with `EntryDefaults` included; None if there is none."""
    annotation: Any = root
    node: Any = raw
    entries: EntryDefaults | None = None
    for i, part in enumerate(path):
        last = i == len(path) - 1
        if isinstance(part, int):
            annotation, entries = Any, None
            node = node[part] if isinstance(node, list) and part < len(node) else None
            continue
        model = _model_of(annotation, node if isinstance(node, dict) else {})
        if model is not None:
            field = next((f for n, f in model.model_fields.items() if (f.alias or n) == part),
                         None)
            if field is None:
                return None
            if last:
                return field.get_default(call_default_factory=True)
            annotation = field.annotation
            entries = next((m for m in field.metadata if isinstance(m, EntryDefaults)), None)
        elif entries is not None:
            return entries.default(part) if last else None
        else:
            return None
        node = node.get(part) if isinstance(node, dict) else None
    return None


def names(fields: Mapping[str, Any]) -> str:
    return ", ".join(f.alias or name for name, f in fields.items())
