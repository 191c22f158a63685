"""What a calibration prints and draws: the parameter table, the residuals before and after,
and the report figure (measured vs twin, residuals over time, parameter correlations)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dtdc_twin.calibration.fit import Calibration, Residuals
from dtdc_twin.output import atomic_path


def _g(x: float | None, digits: int = 5) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def table(c: Calibration) -> str:
    """The parameter table and the RMS residuals, as printed by ``dtdc-twin calibrate``."""
    rows = [("parameter", "initial", "fitted", "95 % interval", "unit")]
    for e in c.estimates:
        p = e.parameter
        fitted = "not identifiable" if e.fitted is None else _g(e.fitted, 6)
        interval = "-" if e.interval is None else f"± {_g(e.interval, 3)}"
        rows.append((p.label, _g(p.initial, 6), fitted, interval, p.unit))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
             for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    notes = [f"  {e.parameter.label}: {e.note}" for e in c.estimates if e.note]
    if notes:
        lines += ["", "notes:", *notes]
    lines += ["", f"RMS residual of the {_what(c)} [{c.output_unit}], twin − measured:",
              *_residual_lines("fit", c.fit, c.output_unit)]
    if c.holdout is not None:
        lines += _residual_lines("hold-out", c.holdout, c.output_unit)
    lines.append(f"{c.iterations} optimizer iterations, {c.wall_time:.1f} s")
    return "\n".join(lines)


def _what(c: Calibration) -> str:
    return "strokes" if c.output_unit == "mm" else "joint angles"


def _residual_lines(name: str, r: Residuals, unit: str) -> list[str]:
    ratio = r.total_before / r.total_after if r.total_after > 0 else math.inf
    out = [f"  {name:<8} {_g(r.total_before, 4):>10} before  {_g(r.total_after, 4):>10} after"
           f"  ({_g(ratio, 3)}× lower; {len(r.sources)} log(s))"]
    if not all(math.isnan(p) for p in r.pressure_before):
        out.append(f"  {'':<8} supply pressure [bar]: "
                   + ", ".join(f"{_g(b, 3)} → {_g(a, 3)}" for b, a in
                               zip(r.pressure_before, r.pressure_after, strict=True)))
    if len(r.sources) > 1:
        out += [f"    {s}: {_g(b, 4)} → {_g(a, 4)} {unit}"
                for s, b, a in zip(r.sources, r.before, r.after, strict=True)]
    return out


def as_dict(c: Calibration) -> dict[str, Any]:
    """The calibration as JSON-ready data (values in the parameters' units, residuals in
    the output unit and bar)."""
    def residuals(r: Residuals | None) -> dict[str, Any] | None:
        if r is None:
            return None
        return {"logs": r.sources, f"rms_before_{c.output_unit}": r.before,
                f"rms_after_{c.output_unit}": r.after,
                "pressure_rms_before_bar": [None if math.isnan(x) else x
                                            for x in r.pressure_before],
                "pressure_rms_after_bar": [None if math.isnan(x) else x
                                           for x in r.pressure_after],
                f"total_rms_before_{c.output_unit}": r.total_before,
                f"total_rms_after_{c.output_unit}": r.total_after}

    return {
        "machine": c.machine,
        "parameters": [{"parameter": e.parameter.label, "unit": e.parameter.unit,
                        "initial": e.parameter.initial, "fitted": e.fitted,
                        "interval_95": e.interval, "identifiable": e.fitted is not None,
                        f"sensitivity_{c.output_unit}_per_percent": e.sensitivity,
                        "note": e.note} for e in c.estimates],
        "correlation": {"parameters": c.correlated, "matrix": c.correlation.tolist()},
        "fit": residuals(c.fit), "holdout": residuals(c.holdout),
        "iterations": c.iterations, "wall_time_s": c.wall_time,
    }


def plot(c: Calibration, path: str | Path, title: str) -> None:
    """The report figure: per log (the first fitted and the first hold-out one) measured vs
    the twin before and after; the residuals after over time, every log; the fitted
    parameters' correlation matrix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_fit = len(c.fit.sources)
    shown = [c.traces[0]] + ([c.traces[n_fit]] if c.holdout is not None else [])
    kinds = ["fitted"] + (["hold-out"] if c.holdout is not None else [])
    factor = c.output_factor
    fig = plt.figure(figsize=(14, 3.0 * (len(shown) + 1)), constrained_layout=True)
    grid = fig.add_gridspec(len(shown) + 1, 3, width_ratios=(1.0, 1.0, 0.9))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    from matplotlib.lines import Line2D

    styles = [Line2D([], [], color="0.4", lw=2.0, alpha=0.45, label="measured"),
              Line2D([], [], color="0.2", lw=0.9, ls=":", label="twin, initial values"),
              Line2D([], [], color="0.2", lw=0.9, ls="--", label="twin, fitted values")]
    channel_handles = [Line2D([], [], color=colors[j % len(colors)], lw=1.5, label=channel)
                       for j, channel in enumerate(c.channels)]
    for row, (trace, kind) in enumerate(zip(shown, kinds, strict=True)):
        ax = fig.add_subplot(grid[row, :2])
        for j in range(len(c.channels)):
            color = colors[j % len(colors)]
            ax.plot(trace.t, trace.measured[:, j] * factor, color=color, lw=2.0, alpha=0.45)
            ax.plot(trace.t, trace.before[:, j] * factor, color=color, lw=0.9, ls=":")
            ax.plot(trace.t, trace.after[:, j] * factor, color=color, lw=0.9, ls="--")
        ax.set_title(f"{kind} log {Path(trace.source).name}: measured vs twin", fontsize=10)
        ax.set_ylabel(f"[{c.output_unit}]")
        ax.legend(handles=channel_handles + styles, fontsize=7, ncol=2, loc="upper left",
                  bbox_to_anchor=(1.0, 1.0))
    ax = fig.add_subplot(grid[len(shown), :2])
    for i, trace in enumerate(c.traces):
        for j in range(len(c.channels)):
            ax.plot(trace.t, (trace.after[:, j] - trace.measured[:, j]) * factor, lw=0.7,
                    color=colors[j % len(colors)], ls="-" if i < n_fit else "--")
    ax.set_title("residual after calibration, twin − measured (solid: fitted logs, dashed: "
                 "hold-out)", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"[{c.output_unit}]")
    ax.legend(handles=channel_handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax = fig.add_subplot(grid[:, 2])
    ax.axis("off")
    if c.correlation.size:
        ax.axis("on")
        image = ax.imshow(c.correlation, vmin=-1, vmax=1, cmap="RdBu_r")
        labels = [name.removeprefix("plant.").removeprefix("hydraulics.")
                  for name in c.correlated]
        ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        for (a, b), value in np.ndenumerate(c.correlation):
            ax.text(b, a, f"{value:+.2f}", ha="center", va="center", fontsize=6)
        fig.colorbar(image, ax=ax, shrink=0.5, label="correlation")
    ax.set_title("correlation of the fitted parameters", fontsize=10)
    fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
