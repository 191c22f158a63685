"""The `dtdc-twin` command line: run, check and sweep scenarios headless."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from dtdc_twin import __version__
from dtdc_twin.errors import DtdcError, OutputError
from dtdc_twin.output import atomic_path, check_writable

EXIT_USAGE = 2


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.command(args))
    except DtdcError as exc:
        print(f"dtdc-twin: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("dtdc-twin: interrupted", file=sys.stderr)
        return 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dtdc-twin", description="Digital twin of a hydraulic excavator arm under "
        "discrete-time Time Delay Control: run scenarios headless, record them to Rerun.")
    parser.add_argument("--version", action="version", version=f"dtdc_twin {__version__}")
    sub = parser.add_subparsers(required=True, metavar="COMMAND")
    overrides = argparse.ArgumentParser(add_help=False)
    overrides.add_argument("--set", dest="overrides", action="append", default=[],
                           metavar="KEY=VALUE",
                           help="override a scenario key, e.g. --set period=0.02 (repeatable)")

    p = sub.add_parser("run", parents=[overrides], help="run one scenario")
    p.add_argument("scenario", type=Path)
    p.add_argument("--out", type=Path,
                   help="the .rrd recording to write (default: runs/<name>.rrd)")
    p.add_argument("--no-record", action="store_true", help="write no recording")
    p.add_argument("--spawn", action="store_true",
                   help="also open the Rerun viewer on the run")
    p.add_argument("--png", type=Path, help="also write a PNG figure of the run")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(command=_run)

    p = sub.add_parser("compare", parents=[overrides],
                       help="run several scenarios, print one table, plot them side by side")
    p.add_argument("scenarios", type=Path, nargs="+")
    p.add_argument("--png", type=Path, help="write the side-by-side PNG figure")
    p.add_argument("--json", action="store_true", help="print the summaries as JSON")
    p.set_defaults(command=_compare)

    p = sub.add_parser("identify", parents=[overrides],
                       help="identify the excavator's valve characteristics (paper Fig. 10)")
    p.add_argument("scenario", type=Path, help="an excavator scenario: its plant and period")
    p.add_argument("--out", type=Path, required=True, help="the characteristic table (.csv)")
    p.add_argument("--png", type=Path, help="also plot it")
    p.add_argument("--points", type=int, default=41, help="commands on [-1, 1] (odd)")
    p.add_argument("--settle", type=float, default=0.3, help="settling time [s]")
    p.add_argument("--window", type=float, default=0.1, help="averaging window [s]")
    p.set_defaults(command=_identify)

    p = sub.add_parser("report", help="regenerate every reproduced paper figure and its numbers")
    p.add_argument("--out", type=Path, default=Path("docs/figures"),
                   help="folder for the PNGs and report.md (default: docs/figures)")
    p.set_defaults(command=_report)

    p = sub.add_parser("check", parents=[overrides], help="validate scenarios without running")
    p.add_argument("scenarios", type=Path, nargs="+")
    p.set_defaults(command=_check)

    p = sub.add_parser("sweep", parents=[overrides], help="run a scenario over a grid of keys")
    p.add_argument("scenario", type=Path)
    p.add_argument("--grid", action="append", default=[], required=True,
                   metavar="KEY=V1,V2,...", help="a key and its values (repeatable)")
    p.add_argument("--csv", type=Path, help="write the result table as CSV")
    p.add_argument("--png", type=Path, help="plot --metric against the first grid key")
    p.add_argument("--metric", default="peak_error_after", help="metric to plot")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(command=_sweep)
    return parser


def versions() -> dict[str, str]:
    """Versions of this package and of the ones its results depend on."""
    out = {"dtdc_twin": __version__}
    for name in ("mujoco", "dm-control", "rerun-sdk", "numpy", "scipy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def _run(args: argparse.Namespace) -> int:
    from dtdc_twin import recording, scenario
    from dtdc_twin.assemble import assemble
    from dtdc_twin.metrics import summarize
    from dtdc_twin.runner import run

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    out = None if args.no_record else check_writable(
        args.out or Path("runs") / f"{sc.name}.rrd", ".rrd", "--out")
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    parts = assemble(sc, source)
    trajectory = run(sc, source, parts)
    summary = summarize(trajectory, sc.metrics)
    if out is not None or args.spawn:
        content = recording.RecordingContent(
            sc.name, scenario.dump(sc), versions(), summary.as_dict(),
            views=getattr(parts.plant, "views", recording.DEFAULT_VIEWS),
            model=getattr(parts.plant, "model", None))
        recording.write(trajectory, content, out, spawn=args.spawn)
    if args.png is not None:
        from dtdc_twin.plots import RUN_PANELS, plot_runs
        plot_runs([(sc.name, trajectory)], args.png,
                  getattr(parts.plant, "views", RUN_PANELS))
    if args.json:
        print(json.dumps({"scenario": sc.name, **summary.as_dict(),
                          "recording": str(out) if out else None}, indent=2))
    else:
        print(_table([summary.as_dict()], title=f"{sc.name}: {sc.controller.kind} on "
                     f"{sc.plant.kind}, T = {sc.period:g} s", transpose=True))
        if out is not None:
            print(f"recording: {out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import assemble
    from dtdc_twin.metrics import summarize
    from dtdc_twin.runner import run

    loaded = [(str(p), scenario.load(p, args.overrides)) for p in args.scenarios]
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    assemblies = [assemble(sc, source) for source, sc in loaded]
    runs = [(sc.name, run(sc, source, parts), sc)
            for (source, sc), parts in zip(loaded, assemblies, strict=True)]
    rows = [{"scenario": name, **summarize(tr, sc.metrics).as_dict()} for name, tr, sc in runs]
    if args.png is not None:
        from dtdc_twin.plots import RUN_PANELS, plot_runs
        plot_runs([(name, tr) for name, tr, _ in runs], args.png,
                  getattr(assemblies[0].plant, "views", RUN_PANELS))
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        columns = ["scenario", "status", "peak_error", "peak_error_after", "rms_error_after",
                   "final_error", "control_peak", *_extra_columns(rows)]
        print(_table([{c: r.get(c, "") for c in columns} for r in rows], title="comparison"))
    return 0


def _identify(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import build_excavator
    from dtdc_twin.errors import ScenarioError
    from dtdc_twin.excavator.identification import identify
    from dtdc_twin.scenario import ExcavatorPlantConfig

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    config = sc.plant
    if not isinstance(config, ExcavatorPlantConfig):
        raise ScenarioError(source, "plant.kind", f"identify needs an excavator scenario "
                            f"(allowed: excavator), got {config.kind}")
    if args.points < 3 or args.points % 2 == 0:
        raise ScenarioError("--points", "", f"must be odd and >= 3, got {args.points}")
    check_writable(args.out, ".csv", "--out")
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    characteristic = identify(
        lambda: build_excavator(config, sc.period, sc.sensors.lowpass_time_constant, source),
        sc.period, args.points, args.settle, args.window)
    characteristic.save(args.out)
    if args.png is not None:
        from dtdc_twin.plots import plot_characteristic
        plot_characteristic(characteristic, args.png, title=f"identified on {sc.name}")
    zones = characteristic.dead_zone()
    print(f"valve characteristic: {args.out}")
    for i, name in enumerate(("boom", "stick", "bucket")):
        print(f"  {name:<6} dead zone u in [{zones[i, 0]:+.2f}, {zones[i, 1]:+.2f}], "
              f"v from {characteristic.v_min[i] * 1e3:+.1f} to "
              f"{characteristic.v_max[i] * 1e3:+.1f} mm/s")
    return 0


def _report(args: argparse.Namespace) -> int:
    from dtdc_twin.report import generate

    if args.out.exists() and not args.out.is_dir():
        raise OutputError(f"--out {args.out}: not a folder")
    page = generate(args.out, lambda title: print(f"  {title}", file=sys.stderr, flush=True))
    print(f"report: {page}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import assemble

    for path in args.scenarios:
        sc = scenario.load(path, args.overrides)
        assemble(sc, str(path))
        print(f"ok: {path} ({sc.name}: {sc.controller.kind} on {sc.plant.kind}, "
              f"T = {sc.period:g} s, {sc.n_samples} samples)")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.sweep import parse_grid, sweep, variants

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    grid = parse_grid(args.grid)
    variants(sc, grid, source)  # every point valid before anything runs
    for path, suffix in ((args.csv, ".csv"), (args.png, ".png")):
        if path is not None:
            check_writable(path, suffix, f"--{suffix[1:]}")
    rows = sweep(sc, grid, source, on_row=None if args.json else _progress(grid))
    if args.csv is not None:
        with atomic_path(args.csv) as tmp, tmp.open("w", newline="") as f:
            fields = list(dict.fromkeys(key for row in rows for key in row))
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)
    if args.png is not None:
        from dtdc_twin.plots import plot_sweep
        keys = list(grid)
        plot_sweep(rows, keys[0], args.metric, keys[1] if len(keys) > 1 else None, args.png,
                   title=f"{sc.name}: {args.metric}")
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        columns = [*grid, "status", "peak_error", "peak_error_after", "rms_error",
                   "final_error", "control_peak", *_extra_columns(rows)]
        print(_table([{c: r.get(c, "") for c in columns} for r in rows],
                     title=f"{sc.name}: sweep of {', '.join(grid)}"))
    return 0


def _extra_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The plant-specific metrics present in any row (those not in every `Summary`)."""
    from dtdc_twin.metrics import Summary

    common = set(Summary.__dataclass_fields__)
    return list(dict.fromkeys(k for r in rows for k in r if k.startswith(("peak_", "rms_"))
                              and k not in common))


def _progress(grid: dict[str, list[Any]]) -> Any:
    total = 1
    for values in grid.values():
        total *= len(values)
    done = [0]

    def report(row: dict[str, Any]) -> None:
        done[0] += 1
        print(f"[{done[0]}/{total}] {row.get('status')}", file=sys.stderr, flush=True)
    return report


def _table(rows: Sequence[dict[str, Any]], title: str, transpose: bool = False) -> str:
    def fmt(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)
    if transpose:
        width = max(len(k) for k in rows[0])
        body = [f"  {k.replace('_', ' '):<{width}}  {fmt(v)}" for k, v in rows[0].items()]
        return "\n".join([title, *body])
    keys = list(rows[0])
    cells = [[fmt(r[k]) for k in keys] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    line = "  ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True))
    body = ["  ".join(c.ljust(w) for c, w in zip(cell, widths, strict=True)) for cell in cells]
    return "\n".join([title, line, "-" * len(line), *body])


if __name__ == "__main__":
    sys.exit(main())
