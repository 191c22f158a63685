"""PNG figures of runs and sweeps (matplotlib, headless)."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm

from dtdc_twin.machines.excavator.characteristic import ValveCharacteristic
from dtdc_twin.machines.spec import DEFAULT_VIEWS
from dtdc_twin.output import atomic_path
from dtdc_twin.trajectory import Series, Trajectory
from dtdc_twin.views import View, panels


def plot_runs(runs: Sequence[tuple[str, Trajectory]], path: str | Path,
              views: Sequence[View] = DEFAULT_VIEWS) -> None:
    """One column per run, one row per panel (`dtdc_twin.views.panels` of the views drawn
    in figures: one unit per axis, said in its label), shared time axis; the legend of each
    row beside its last panel, off the data."""
    merged: dict[str, Series] = {}
    for _, tr in runs:
        for name, series in tr.series.items():
            merged.setdefault(name, series)
    rows = panels([v for v in views if v.figure], merged)
    fig, axes = plt.subplots(len(rows), len(runs), figsize=(5.0 * len(runs) + 2.2,
                                                            2.2 * len(rows)),
                             sharex="col", squeeze=False)
    for col, (label, tr) in enumerate(runs):
        axes[0, col].set_title(f"{label}\n({tr.status_text})", fontsize=10)
        for row, panel in enumerate(rows):
            ax = axes[row, col]
            for name, channels in panel.channels.items():
                if name not in tr.series:
                    continue
                series = tr.series[name]
                style = "--" if name == "desired" else "-"
                for i in channels:
                    kwargs: dict[str, Any] = {"lw": 1.2, "ls": style,
                                              "label": f"{name.split('/')[-1]} "
                                              f"{series.channels[i]}"}
                    values = series.values[:, i] * panel.scale
                    if name == "control":
                        ax.step(tr.t, values, where="post", **kwargs)
                    else:
                        ax.plot(tr.t, values, **kwargs)
            ax.set_ylabel(_wrap(panel.label), fontsize=8)
            ax.grid(alpha=0.3)
            if col == len(runs) - 1 and ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                          borderaxespad=0.0)
        axes[-1, col].set_xlabel("t [s]")
    fig.tight_layout()
    _save(fig, path)


#: How the status of a run that did not finish begins.
_FAILED = ("diverged", "failed", "error")


def _wrap(text: str, width: int = 28) -> str:
    """An axis label on lines of at most about `width` characters."""
    return "\n".join(textwrap.wrap(text, width)) or text


def plot_sweep(rows: Sequence[Mapping[str, Any]], x_key: str, metric: str,
               group_key: str | None, path: str | Path, title: str,
               units: Mapping[str, str | None] | None = None) -> None:
    """`metric` against the numeric `x_key`, one line per value of `group_key`: the mean
    over the runs at each point, with the spread of several runs there (Monte-Carlo
    samples) as a band from their least to their largest value and a dot per run. Each
    axis is logarithmic when its values are positive and span more than a decade, else
    linear (a zero stays on the plot). Runs that diverged or failed are crosses on the top
    edge. `units`: key or metric → its unit, for the axis labels and the legend; the legend
    is beside the axes."""
    fig, ax = plt.subplots(figsize=(8.5, 4.0))
    groups: dict[Any, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(row.get(group_key) if group_key else None, []).append(row)
    ok_rows = [r for r in rows if _ok(r, metric)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    edge = ax.get_xaxis_transform()  # x in data, y in axes coordinates
    for index, (group, members) in enumerate(groups.items()):
        unit = (units or {}).get(group_key or "")
        label = f"{group_key} = {group}{f' {unit}' if unit else ''}" if group_key else metric
        color = colors[index % len(colors)]
        at: dict[float, list[float]] = {}
        for row in members:
            if _ok(row, metric):
                at.setdefault(float(row[x_key]), []).append(float(row[metric]))
        xs = sorted(at)
        if xs:
            ax.plot(xs, [float(np.mean(at[x])) for x in xs], "o-", color=color, label=label)
        if any(len(v) > 1 for v in at.values()):
            ax.fill_between(xs, [min(at[x]) for x in xs], [max(at[x]) for x in xs],
                            color=color, alpha=0.15, lw=0)
            ax.plot([x for x in xs for _ in at[x]], [v for x in xs for v in at[x]], ".",
                    color=color, ms=3, alpha=0.5)
        bad = sorted({float(r[x_key]) for r in members if not _ok(r, metric)})
        if bad:
            ax.plot(bad, [0.97] * len(bad), "x", color=color, ms=9, transform=edge,
                    label=f"{label}: diverged or failed")
    ax.set_xscale(_scale([float(r[x_key]) for r in rows]))
    ax.set_yscale(_scale([float(r[metric]) for r in ok_rows]))
    ax.set_xlabel(f"{x_key}{_unit(units, x_key)}")
    ax.set_ylabel(f"{metric}{_unit(units, metric)}")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    _save(fig, path)


def _ok(row: Mapping[str, Any], metric: str) -> bool:
    """A run that did not diverge or fail, with a finite `metric`."""
    value = row.get(metric)
    return not str(row.get("status")).startswith(_FAILED) and isinstance(
        value, int | float) and bool(np.isfinite(value))


def _scale(values: Sequence[float]) -> str:
    """``log`` for positive values spanning more than a decade, else ``linear``."""
    finite = [v for v in values if np.isfinite(v)]
    if finite and min(finite) > 0 and max(finite) / min(finite) > 10:
        return "log"
    return "linear"


def plot_heatmap(rows: Sequence[Mapping[str, Any]], x_key: str, y_key: str, metric: str,
                 path: str | Path, title: str,
                 units: Mapping[str, str | None] | None = None) -> None:
    """`metric` over two numeric keys, one cell per row, its value written in it (log colour
    scale when every value is positive); runs that diverged or failed are crosses."""
    xs = sorted({float(r[x_key]) for r in rows})
    ys = sorted({float(r[y_key]) for r in rows})
    cells = np.full((len(ys), len(xs)), np.nan)
    crosses = []
    for row in rows:
        at = (ys.index(float(row[y_key])), xs.index(float(row[x_key])))
        if str(row["status"]).startswith(_FAILED):
            crosses.append(at)
        else:
            cells[at] = float(row[metric])
    finite = cells[np.isfinite(cells)]
    norm = LogNorm() if finite.size and finite.min() > 0 else None
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    image = ax.imshow(np.ma.masked_invalid(cells), origin="lower", aspect="auto", norm=norm,
                      cmap="viridis")
    shades = np.asarray(image.norm(cells), dtype=float)
    for i, j in zip(*np.nonzero(np.isfinite(cells)), strict=True):
        ax.text(j, i, f"{cells[i, j]:.3g}", ha="center", va="center", fontsize=7,
                color="k" if shades[i, j] > 0.6 else "w")
    for i, j in crosses:
        ax.text(j, i, "×", ha="center", va="center", fontsize=14, color="tab:red")
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
    ax.set_xlabel(f"{x_key}{_unit(units, x_key)}")
    ax.set_ylabel(f"{y_key}{_unit(units, y_key)}")
    ax.set_title(title, fontsize=10)
    fig.colorbar(image, ax=ax, label=f"{metric}{_unit(units, metric)}")
    fig.tight_layout()
    _save(fig, path)


def plot_characteristic(characteristic: ValveCharacteristic, path: str | Path,
                        title: str) -> None:
    """Γ_i(u) per cylinder, as the paper's Fig. 10."""
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    for i, name in enumerate(("boom", "stick", "bucket")):
        ax.plot(characteristic.u, characteristic.v[:, i] * 1e3, "o-", ms=3, label=name)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("PWM command u [-]")
    ax.set_ylabel("settled cylinder velocity [mm/s]")
    ax.set_title(f"Valve characteristics Γ ({title})", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def _unit(units: Mapping[str, str | None] | None, key: str | None) -> str:
    """`` [unit]`` of `key`, or "" if it has none."""
    unit = (units or {}).get(key or "")
    return f" [{unit}]" if unit else ""


def _save(fig: Any, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
