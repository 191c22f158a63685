"""Controllers from outside the package: plug-ins, each under a scenario ``controller.kind``.

A plug-in is a `ControllerPlugin`: the pydantic model of its options and a factory that
builds its controller from a `ControllerContext`, what a controller may know of the machine
(its period, the reference model, the names, units and ranges of its channels, the validated
options), never the plant or MuJoCo. Its kind is found among

- the plug-ins registered from Python (`register`), then
- the installed entry points of the group ``dtdc_twin.controllers`` (`ENTRY_POINTS`), each
  ``kind = "package.module:PLUGIN"`` naming a `ControllerPlugin`, loaded when a scenario
  first names its kind.

Nothing else is ever loaded: a scenario file names a kind, never code.

The factory returns a controller of the batched protocol (`dtdc_twin.controllers.base`:
``step(y (n, ny), r (n, m)) -> (n, p)``), or one written for a single run that says so with
``batched = False`` (``reset()``, ``step(y (ny,), r (m,)) -> (p,)``, diagnostics (k,)),
which `dtdc_twin.controllers.per_row.PerRow` steps once per simulation of a batch.
"""

from __future__ import annotations

import importlib.metadata
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict

from dtdc_twin.errors import DtdcError

if TYPE_CHECKING:
    from dtdc_twin.plant import Vector
    from dtdc_twin.reference import LinearReference

#: The entry-point group of installed controller plug-ins.
ENTRY_POINTS = "dtdc_twin.controllers"
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")


class NoOptions(BaseModel):
    """The options of a plug-in that takes none: any key is an error."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class ControllerContext:
    """What a controller may know of the machine it runs on (never the plant itself).

    Attributes:
      machine: the ``plant.kind``.
      kind: the ``controller.kind`` it was built for.
      period: the control period T [s]; the controller's ``period`` must equal it.
      reference: the desired dynamics at T (`LinearReference`: A, B, C, F, G).
      input_names, sensor_names, tracked_names: the channels of u (p), y (ny) and r (m).
      units: channel name → its unit (``rad``, ``N·m``, ``m/s``, ``1`` for dimensionless).
      u_min, u_max: the input range, (p,) each (±inf where unbounded); the plant
        saturates u beyond it.
      y_min, y_max: the sensors' range, (ny,) each (±inf where unbounded), before noise.
      options: the plug-in's options, validated by its own model.
    """

    machine: str
    kind: str
    period: float
    reference: LinearReference
    input_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    tracked_names: tuple[str, ...]
    units: Mapping[str, str]
    u_min: Vector
    u_max: Vector
    y_min: Vector
    y_max: Vector
    options: BaseModel


@dataclass(frozen=True)
class ControllerPlugin:
    """A controller that scenarios name by kind.

    Attributes:
      factory: context → the controller (a class taking the context works).
      options: the pydantic model of its scenario options (the ``controller`` keys besides
        ``kind``); unknown keys are refused whatever its config says.
      machines: the ``plant.kind`` values it runs on; empty for any.
      description: one line for listings.
    """

    factory: Callable[[ControllerContext], Any]
    options: type[BaseModel] = NoOptions
    machines: tuple[str, ...] = ()
    description: str = field(default="", compare=False)


_registered: dict[str, ControllerPlugin] = {}
_loaded: dict[str, ControllerPlugin] = {}


class PluginError(DtdcError, ValueError):
    """A plug-in cannot be registered or loaded."""


def register(kind: str, plugin: ControllerPlugin) -> None:
    """Make `plugin` the controller of scenarios saying ``controller: {kind: KIND, ...}``
    in this process (before any installed entry point of that name)."""
    if not isinstance(plugin, ControllerPlugin):
        raise PluginError(f"plug-in {kind!r}: expected a ControllerPlugin, got "
                          f"{_what(plugin)}")
    _check_name(kind)
    _registered[kind] = plugin


def unregister(kind: str) -> None:
    """Forget a plug-in registered from Python (installed entry points stay)."""
    _registered.pop(kind, None)


def installed() -> tuple[str, ...]:
    """The plug-in kinds there are: registered from Python, then the installed entry points
    (by name, none loaded)."""
    return tuple(dict.fromkeys([*_registered, *sorted(ep.name for ep in _entry_points())]))


def find(kind: str) -> ControllerPlugin | None:
    """The plug-in of this kind, loading its entry point on first use; None if there is
    none. Raises `PluginError` if its entry point fails to load or is not a plug-in."""
    if kind in _registered:
        return _registered[kind]
    if kind in _loaded:
        return _loaded[kind]
    point = next((ep for ep in _entry_points() if ep.name == kind), None)
    if point is None:
        return None
    where = f"entry point {point.name} = {point.value!r}"
    try:
        plugin = point.load()
    except Exception as exc:  # a broken installed package: say which, never a traceback
        raise PluginError(f"{where} cannot be loaded: {type(exc).__name__}: {exc}") from None
    if not isinstance(plugin, ControllerPlugin):
        raise PluginError(f"{where} names {_what(plugin)}, not a "
                          "dtdc_twin.plugins.ControllerPlugin")
    _check_name(kind)
    _loaded[kind] = plugin
    return plugin


def _what(obj: object) -> str:
    return f"the class {obj.__qualname__}" if isinstance(obj, type) else \
        f"a {type(obj).__name__}"


def _entry_points() -> importlib.metadata.EntryPoints:
    return importlib.metadata.entry_points(group=ENTRY_POINTS)


def _check_name(kind: str) -> None:
    from dtdc_twin.plugin_config import shipped_kinds

    if not isinstance(kind, str) or not _NAME.fullmatch(kind):
        raise PluginError(f"plug-in kind {kind!r}: must be a name (letters, digits, _ . -)")
    if kind in shipped_kinds():
        raise PluginError(f"plug-in kind {kind!r}: a shipped controller has this kind "
                          f"(taken: {', '.join(shipped_kinds())})")
