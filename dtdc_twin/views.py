"""The panels of the figures and recordings: each shows channels of one unit, and says it.

A machine declares `View`s (title, series, unit); `panels` resolves them against a run: each
panel holds the channels of its series that are in its unit (a series mixing units, such as
the excavator's V_x, V_z [m/s] and Ω [rad/s], is drawn in one panel per unit). A view without
a unit becomes one panel per unit among its channels. Plots may show a panel in a display
unit of the same dimension (Pa as bar); Rerun views show the data's SI unit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from dtdc_twin.trajectory import Series
from dtdc_twin.units import factor


@dataclass(frozen=True)
class View:
    """A panel of a machine's figures and recordings.

    Attributes:
      title: what it shows (without the unit).
      series: the series it draws (those of them that a run has).
      unit: the SI unit of the channels it draws (channels of the series in other units are
        left to other views); None: one panel per unit found among the series' channels.
      display: the unit a plot shows it in (same dimension, e.g. ``bar`` for ``Pa``), or
        None for `unit` itself.
      figure: drawn in the PNG figures too (False: in recordings only).
    """

    title: str
    series: tuple[str, ...]
    unit: str | None = None
    display: str | None = None
    figure: bool = True


@dataclass(frozen=True)
class Panel:
    """A view resolved against a run: the series' channels it draws, all in `unit`.

    Attributes:
      title: the view's title.
      unit: the SI unit of every channel drawn ("" if the series declare none).
      display: the unit the plot's axis shows (`unit` unless the view converts).
      channels: series name → indices of its channels drawn here.
    """

    title: str
    unit: str
    display: str
    channels: Mapping[str, tuple[int, ...]]

    @property
    def scale(self) -> float:
        """Factor from `unit` to `display`."""
        return factor(self.unit, self.display) if self.unit else 1.0

    @property
    def label(self) -> str:
        """The axis label and view name: ``Pressures [bar]``."""
        return f"{self.title} [{self.display}]" if self.display else self.title


def panels(views: Sequence[View], series: Mapping[str, Series]) -> list[Panel]:
    """The non-empty panels of `views` for a run with these `series`, in order."""
    out = []
    for view in views:
        present = [s for s in view.series if s in series]
        found = list(dict.fromkeys(u for s in present for u in _units(series[s])))
        for unit in ([view.unit] if view.unit is not None else found):
            channels = {s: tuple(i for i, u in enumerate(_units(series[s])) if u == unit)
                        for s in present}
            channels = {s: c for s, c in channels.items() if c}
            if not channels:
                continue
            display = (view.display or unit) if view.unit is not None else unit
            out.append(Panel(view.title, unit, display, channels))
    return out


def _units(series: Series) -> tuple[str, ...]:
    """The unit of each channel ("" for each if the series declares none)."""
    return series.units or ("",) * len(series.channels)
