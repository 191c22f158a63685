"""Units: every number of the package is in SI, and says which unit it is in.

Unit strings are what the package prints and stores (``"m/s"``, ``"rad/s²"``, ``"N·m"``,
``"m³/s"``; ``"1"`` for a dimensionless number). A scenario value may be written with a
unit (``period: 20 ms``, ``relief_pressure: 10 bar``, ``pump_flow: 0.5 L/min``): the types
below parse it with pint and convert it to the field's SI unit; a plain number is already in
that unit. pint is imported only when a value with a unit is parsed or a unit converted for
display (it costs about 0.5 s).

The scenario types are ``Annotated[float, …]`` with a `Unit` marker in their metadata, so that
the unit of any scenario key can be read back (`dtdc_twin.config.unit_of`).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import Field, GetCoreSchemaHandler
from pydantic_core import core_schema

if TYPE_CHECKING:
    import pint

#: The unit of a dimensionless number (a normalised command, a ratio): the SI unit one.
DIMENSIONLESS = "1"

#: What a quantity of each SI unit is called, and an example written with another unit.
_KINDS: dict[str, tuple[str, str]] = {
    "s": ("a time", "20 ms"),
    "1/s": ("a rate", "11 1/s"),
    "Hz": ("a frequency", "2 Hz"),
    "kg": ("a mass", "200 g"),
    "m": ("a length", "16 mm"),
    "m²": ("an area", "1.2 mm²"),
    "rad": ("an angle", "30 deg"),
    "m/s": ("a velocity", "35 mm/s"),
    "rad/s": ("an angular velocity", "90 deg/s"),
    "N": ("a force", "10 N"),
    "Pa": ("a pressure", "10 bar"),
    "m³/s": ("a volume flow", "0.5 L/min"),
    "kg/m³": ("a density", "0.87 g/cm³"),
    DIMENSIONLESS: ("a dimensionless number", "20 %"),
}


class UnitError(ValueError):
    """A value with a unit that cannot be read as the quantity expected."""


class Unit(str):
    """Metadata of an annotated scenario type, ``Annotated[float, Unit("Pa")]``: the SI unit
    of its values; pydantic converts a string with a unit to it first (`to_si`)."""

    __slots__ = ()

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler
                                     ) -> core_schema.CoreSchema:
        return core_schema.no_info_before_validator_function(
            functools.partial(to_si, unit=str(self)), handler(source))


@functools.cache
def registry() -> pint.UnitRegistry:
    """The one pint registry (imported and built on first use)."""
    import pint

    return pint.UnitRegistry()


def _pint(unit: str) -> str:
    return "dimensionless" if unit == DIMENSIONLESS else unit


def describe(unit: str) -> str:
    """``a pressure as a number in Pa or with a unit (e.g. '10 bar')``, for messages."""
    if unit not in _KINDS:
        return f"a number in {unit} or a value with a unit of its dimension"
    kind, example = _KINDS[unit]
    return f"{kind} as a number in {unit} or with a unit (e.g. '{example}')"


def to_si(value: Any, unit: str) -> float:
    """A number (already in `unit`) or a string with a unit, as a float in `unit`.

    Raises:
      UnitError: the string is not a number with a unit of `unit`'s dimension (or is not
        finite), or is a number without one (a quoted number: ``'0.02'``, refused as
        everywhere in a scenario), or the value is a bool.
    """
    if isinstance(value, bool):
        raise UnitError(f"must be {describe(unit)}, got {value}")
    if not isinstance(value, str):
        return value  # numbers (and what pydantic reports itself) pass through
    try:  # a quoted number: a string, not a number (the scenario YAML reads 1e-6 as a number)
        float(value)
    except ValueError:
        pass
    else:
        raise UnitError(f"{value!r} is a string without a unit: expected {describe(unit)}, "
                        "a number without quotes")
    import pint

    try:
        parsed: Any = registry().Quantity(value.strip())
        magnitude = float(parsed.to(_pint(unit)).magnitude)
    except pint.DimensionalityError:
        got = "has no unit" if parsed.dimensionless else f"is in {parsed.units:~P}"
        raise UnitError(f"{value!r} {got}: expected {describe(unit)}") from None
    except (pint.UndefinedUnitError, pint.errors.DefinitionSyntaxError, AttributeError,
            TypeError, ValueError, SyntaxError) as exc:
        what = f"unknown unit {exc.args[0]!r}" if isinstance(exc, pint.UndefinedUnitError) \
            and exc.args else "not a number with a unit"
        raise UnitError(f"{value!r}: {what}: expected {describe(unit)}") from None
    if not math.isfinite(magnitude):
        raise UnitError(f"{value!r} is not finite: expected {describe(unit)}")
    return magnitude


def factor(unit: str, display: str) -> float:
    """What a value in `unit` is multiplied by to be in `display` (1e-5 from Pa to bar)."""
    if unit == display:
        return 1.0
    return float(registry().Quantity(1.0, _pint(unit)).to(_pint(display)).magnitude)


def label(unit: str) -> str:
    """``[m/s]``: a unit as printed after a name."""
    return f"[{unit}]"


def unit_in(metadata: Any) -> str | None:
    """The `Unit` among an annotation's or a field's metadata, if any."""
    return next((m for m in metadata if isinstance(m, Unit)), None)


# --- one type per dimension ---------------------------------------------------------------

Seconds = Annotated[float, Unit("s")]
PositiveSeconds = Annotated[float, Unit("s"), Field(gt=0.0)]
NonNegativeSeconds = Annotated[float, Unit("s"), Field(ge=0.0)]
PerSecond = Annotated[float, Unit("1/s")]
Hertz = Annotated[float, Unit("Hz"), Field(gt=0.0)]
Kilograms = Annotated[float, Unit("kg")]
Metres = Annotated[float, Unit("m")]
PositiveMetres = Annotated[float, Unit("m"), Field(gt=0.0)]
Radians = Annotated[float, Unit("rad")]
MetresPerSecond = Annotated[float, Unit("m/s")]
RadiansPerSecond = Annotated[float, Unit("rad/s")]
Newtons = Annotated[float, Unit("N")]
Pascals = Annotated[float, Unit("Pa")]
CubicMetresPerSecond = Annotated[float, Unit("m³/s")]
SquareMetres = Annotated[float, Unit("m²")]
KilogramsPerCubicMetre = Annotated[float, Unit("kg/m³")]
Dimensionless = Annotated[float, Unit(DIMENSIONLESS)]
