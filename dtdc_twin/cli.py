"""The `dtdc-twin` command line: run, check and sweep scenarios headless.

Every command runs in one `output.transaction`: its outputs are checked before any work and
renamed into place together at its end, so a command that fails replaces none of them. Bad
input is one line on stderr and exit code 2. Heavy modules (rerun, matplotlib) are imported
only by the commands that write recordings or figures.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from dtdc_twin import __version__
from dtdc_twin.errors import DtdcError, OutputError, ScenarioError, quiet_numerics
from dtdc_twin.output import check_writable, transaction

EXIT_USAGE = 2
#: Longest error line [characters].
MAX_ERROR = 1000
#: Bounds of `identify`'s experiment: points on [-1, 1], settle and window times [s].
MAX_POINTS = 201
MAX_IDENTIFY_TIME = 10.0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    os.environ.setdefault("RUST_LOG", "off")  # Rerun's own log lines: the error is ours
    quiet_numerics()
    try:
        with transaction():
            try:
                return int(args.command(args))
            except BrokenPipeError:  # e.g. `dtdc-twin run … | head`: the reader left, the
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # outputs
                return 0  # are complete and kept
    except DtdcError as exc:
        print(f"dtdc-twin: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("dtdc-twin: interrupted", file=sys.stderr)
        return 130


def _one_line(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= MAX_ERROR else text[: MAX_ERROR - 1] + "…"


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line too (argparse prints the usage block first)."""

    def error(self, message: str) -> NoReturn:
        print(f"dtdc-twin: error: {self.prog}: {_one_line(message)} (see {self.prog} --help)",
              file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


class _HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, where it has a meaningful one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        meaningless = action.default is None or action.default is False or action.default in (
            [], argparse.SUPPRESS)
        if "%(default)" not in text and "default" not in text and not meaningless \
                and action.option_strings:
            text += " (default: %(default)s)"
        return text


def _strict_json(value: Any) -> Any:
    """`value` with every non-finite float as None: strict JSON (the rows' status says
    why a figure is missing)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict_json(v) for v in value]
    return value


def _print_json(value: Any) -> None:
    print(json.dumps(_strict_json(value), indent=2, allow_nan=False))


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dtdc-twin", description="Digital twin of a hydraulic excavator arm under "
        "discrete-time Time Delay Control: run scenarios headless, record them to Rerun.",
        formatter_class=_HelpFormatter)
    parser.add_argument("--version", action="version", version=f"dtdc_twin {__version__}")
    commands = parser.add_subparsers(required=True, metavar="COMMAND")

    def command(name: str, text: str, *parents: _Parser
                ) -> argparse.ArgumentParser:
        return commands.add_parser(name, parents=list(parents), help=text, description=text,
                                   formatter_class=_HelpFormatter)

    scenario_help = "the scenario YAML file"
    overrides = _Parser(add_help=False)
    overrides.add_argument("--set", dest="overrides", action="append", default=[],
                           metavar="KEY=VALUE",
                           help="override a scenario key, e.g. --set period=0.02 (repeatable)")

    p = command("run", "run one scenario", overrides)
    p.add_argument("scenario", type=Path, help=scenario_help)
    p.add_argument("--out", type=Path,
                   help="the .rrd recording to write (default: runs/<name>.rrd)")
    p.add_argument("--no-record", action="store_true", help="write no recording")
    p.add_argument("--spawn", action="store_true",
                   help="also open the Rerun viewer on the run")
    p.add_argument("--png", type=Path, help="also write a PNG figure of the run")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(command=_run)

    p = command("compare", "run several scenarios, print one table, plot them side by side",
                overrides)
    p.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    p.add_argument("--png", type=Path, help="write the side-by-side PNG figure")
    p.add_argument("--json", action="store_true", help="print the summaries as JSON")
    p.set_defaults(command=_compare)

    p = command("identify", "identify the excavator's valve characteristics (paper Fig. 10)",
                overrides)
    p.add_argument("scenario", type=Path, help="an excavator scenario: its plant and period")
    p.add_argument("--out", type=Path,
                   help="the characteristic table (.csv) (default: runs/<name>_characteristic"
                   ".csv)")
    p.add_argument("--png", type=Path, help="also plot it")
    p.add_argument("--points", type=int, default=41,
                   help=f"commands on [-1, 1] (odd, 3 … {MAX_POINTS})")
    p.add_argument("--settle", type=float, default=0.3,
                   help=f"settling time [s] (0 … {MAX_IDENTIFY_TIME:g})")
    p.add_argument("--window", type=float, default=0.1,
                   help=f"averaging window [s] (a period … {MAX_IDENTIFY_TIME:g})")
    p.set_defaults(command=_identify)

    p = command("export", "write a recording's time series as one table")
    p.add_argument("recording", type=Path, help="a run's .rrd recording")
    p.add_argument("--out", type=Path, required=True,
                   help="the table: .parquet or .csv (columns sim_time [s], "
                   "<series>/<channel>)")
    p.set_defaults(command=_export)

    p = command("report", "regenerate every reproduced paper figure and its numbers")
    p.add_argument("--out", type=Path, default=Path("docs/figures"),
                   help="folder for the PNGs and report.md (default: docs/figures)")
    p.set_defaults(command=_report)

    p = command("check", "validate scenarios without running", overrides)
    p.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    p.set_defaults(command=_check)

    p = command("robustness", "run a scenario's controller at several payloads, check bounds "
                "(exit 1 if one is exceeded)", overrides)
    p.add_argument("scenario", type=Path, help=scenario_help)
    p.add_argument("--payloads", metavar="M1,M2,...",
                   help="payload masses [kg] (default: the machine's, e.g. 0,100,300,600,1000 "
                   "for the arm)")
    p.add_argument("--bound", dest="bounds", action="append", default=[],
                   metavar="NAME[@PAYLOAD]=LIMIT",
                   help="e.g. peak_error_rad=0.08 or peak_error_ratio@300=3.5 (repeatable; "
                   "an unknown NAME lists them all)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(command=_robustness)

    p = command("sweep", "run a scenario over a grid of keys and Monte-Carlo samples",
                overrides)
    p.add_argument("scenario", type=Path, help=scenario_help)
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a key and its values (repeatable)")
    p.add_argument("--samples", type=int, default=0,
                   help="Monte-Carlo samples of the uncertainty per grid point")
    p.add_argument("--seed", type=int, default=0, help="seed of the samples' generator")
    p.add_argument("--uncertain", action="append", default=[],
                   metavar="KEY=uniform:LOW:HIGH|KEY=normal:MEAN:STD",
                   help="an uncertain key, added to the scenario's uncertainty (repeatable)")
    p.add_argument("--jobs", type=int,
                   help="local worker processes (default: one per CPU; 1: in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead (needs dtdc_twin[dask])")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write DIR/results.csv as runs finish (a re-run resumes from it) and "
                   "DIR/<metric>.png")
    p.add_argument("--record", action="store_true", help="also write DIR/runs/<key>.rrd")
    p.add_argument("--csv", type=Path, help="write the result table as CSV")
    p.add_argument("--png", type=Path, help="plot --metric against the first numeric key")
    p.add_argument("--metric", help="figure to plot and summarize, e.g. peak_error_after_x "
                   "(default: the machine's first headline figure)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(command=_sweep)
    return parser


def _run(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import assemble, spec_of
    from dtdc_twin.metrics import summarize
    from dtdc_twin.simulation import run

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    out = None if args.no_record else check_writable(
        args.out or Path("runs") / f"{sc.name}.rrd", ".rrd", "--out")
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    if args.spawn and sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise DtdcError("--spawn: no display to open the Rerun viewer on (DISPLAY is not "
                        "set); write a file with --out and open it with `rerun FILE`")
    if args.spawn:  # a viewer that cannot start fails the command before it runs
        from dtdc_twin.recording import start_viewer

        start_viewer()
    simulation = assemble(sc, source)
    recorded = out is not None or args.spawn
    with _sample_progress(simulation.n_samples) as progress:
        trajectory = run(simulation, poses=recorded, progress=progress)
    spec = spec_of(sc)
    summary = summarize(trajectory, sc.metrics, spec)
    views = spec.views
    if recorded:
        from dtdc_twin import recording

        content = recording.RecordingContent(
            sc.name, scenario.dump(sc), summary.as_dict(), units=summary.units, views=views,
            model=simulation.plant.model)
        recording.write(trajectory, content, out, spawn=args.spawn)
    if args.png is not None:
        from dtdc_twin.plots import plot_runs
        plot_runs([(sc.name, trajectory)], args.png, views)
    if args.json:
        _print_json({"scenario": sc.name, **summary.as_dict(), "units": dict(summary.units),
                     "recording": str(out) if out else None})
    else:
        print(_summary_table(summary, title=f"{sc.name}: {sc.controller.kind} on "
                             f"{sc.plant.kind}, T = {sc.period:g} s"))
        if out is not None:
            print(f"recording: {out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import assemble, simulate_batch, spec_of
    from dtdc_twin.metrics import summarize

    sources = [str(p) for p in args.scenarios]
    loaded = [scenario.load(p, args.overrides) for p in args.scenarios]
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    for sc, source in zip(loaded, sources, strict=True):  # every error before any run
        assemble(sc, source)
    trajectories = simulate_batch(loaded, sources)
    runs = [(sc.name, tr, sc) for sc, tr in zip(loaded, trajectories, strict=True)]
    summaries = [summarize(tr, sc.metrics, spec_of(sc)) for _, tr, sc in runs]
    if args.png is not None:
        from dtdc_twin.plots import plot_runs
        plot_runs([(name, tr) for name, tr, _ in runs], args.png, spec_of(loaded[0]).views)
    if args.json:
        _print_json([{"scenario": sc.name, **s.as_dict(), "units": dict(s.units)}
                     for sc, s in zip(loaded, summaries, strict=True)])
    else:
        units = {k: u for s in summaries for k, u in s.units.items()}
        columns = ["scenario", "status", *_headline_columns([spec_of(sc) for sc in loaded])]
        rows = [{"scenario": sc.name, **s.as_dict()} for sc, s in zip(loaded, summaries,
                                                                     strict=True)]
        print(_table([{c: r.get(c, "") for c in columns} for r in rows], title="comparison",
                     units=units))
    return 0


def _identify(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.machines.excavator import build_plant
    from dtdc_twin.machines.excavator.config import ExcavatorScenario
    from dtdc_twin.machines.excavator.identification import identify

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    if not isinstance(sc, ExcavatorScenario):
        raise ScenarioError(source, "plant.kind", f"identify needs an excavator scenario "
                            f"(allowed: excavator), got {sc.plant.kind}")
    config = sc.plant
    if not 3 <= args.points <= MAX_POINTS or args.points % 2 == 0:
        raise ScenarioError("--points", "", f"must be odd, 3 … {MAX_POINTS}, got "
                            f"{args.points}")
    if not 0 <= args.settle <= MAX_IDENTIFY_TIME:
        raise ScenarioError("--settle", "", f"must be 0 … {MAX_IDENTIFY_TIME:g} s, got "
                            f"{args.settle:g}")
    if not sc.period <= args.window <= MAX_IDENTIFY_TIME:
        raise ScenarioError("--window", "", f"must be at least a period ({sc.period:g} s) "
                            f"and at most {MAX_IDENTIFY_TIME:g} s, got {args.window:g}")
    args.out = args.out or Path("runs") / f"{sc.name}_characteristic.csv"
    check_writable(args.out, ".csv", "--out")
    if args.png is not None:
        check_writable(args.png, ".png", "--png")
    characteristic = identify(
        lambda n: build_plant([config] * n, sc.period, sc.sensors.lowpass_time_constant,
                              [source] * n),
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


def _export(args: argparse.Namespace) -> int:
    from dtdc_twin.export import export

    rows = export(args.recording, args.out)  # the output is checked before the input is read
    print(f"{rows} samples: {args.out}")
    return 0


def _report(args: argparse.Namespace) -> int:
    import time

    from dtdc_twin.report import generate

    check_writable(args.out, None, "--out")
    start = time.perf_counter()

    def progress(title: str) -> None:
        if sys.stderr.isatty():
            print(f"[{time.perf_counter() - start:6.1f} s] {title}", file=sys.stderr,
                  flush=True)

    page = generate(args.out, progress)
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


def _robustness(args: argparse.Namespace) -> int:
    from dtdc_twin import robustness, scenario

    sc = scenario.load(args.scenario, args.overrides)
    payloads = None if args.payloads is None else robustness.parse_payloads(args.payloads)
    result = robustness.check(sc, str(args.scenario), payloads,
                              robustness.parse_bounds(args.bounds))
    if args.json:
        _print_json(result.as_dict())
    else:
        print(result.table())
    return 0 if result.passed else 1


def _sweep(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.assemble import spec_of
    from dtdc_twin.metrics import figure_units
    from dtdc_twin.sweep import RESULTS, parse_grid, parse_uncertain, sweep, units_of, write_csv

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    grid = parse_grid(args.grid)
    if not grid and not args.samples:
        raise ScenarioError("sweep", "", "nothing to sweep: give --grid KEY=V1,V2,... "
                            "and/or --samples N")
    spec = spec_of(sc)
    args.metric = args.metric or spec.headline[0]
    _check_sweep_outputs(args)
    _check_metric_name(args.metric, figure_units(spec))
    jobs = os.cpu_count() or 1 if args.jobs is None else args.jobs
    try:
        rows = sweep(sc, grid, source, samples=args.samples, seed=args.seed,
                     uncertain=parse_uncertain(args.uncertain), jobs=jobs,
                     scheduler=args.scheduler, out=args.out, record=args.record,
                     progress=_progress)
    except KeyboardInterrupt:
        kept = f"; the finished runs are in {args.out / RESULTS}" if args.out else ""
        print(f"dtdc-twin: interrupted{kept}", file=sys.stderr)
        return 130
    units = units_of(sc, rows)
    if args.csv is not None:
        write_csv(rows, args.csv, units=units)
    title = f"{sc.name}: {args.metric}"
    for path in (args.png, args.out / f"{args.metric}.png" if args.out else None):
        if path is not None:
            _sweep_plot(rows, grid, args.metric, path, title, units)
    if args.json:
        _print_json({"units": units, "rows": rows})
    else:
        print(_sweep_table(rows, grid, args.metric, f"{sc.name}: sweep of "
                           f"{', '.join(grid) or 'its uncertainty'}", spec, units))
    return 0


def _check_metric_name(metric: str, figures: Iterable[str]) -> None:
    """`metric` is a figure of this machine's runs (`dtdc_twin.metrics.figure_units`):
    checked up front."""

    allowed = list(figures)
    if metric not in allowed:
        raise ScenarioError("--metric", metric, f"not a figure of these runs (allowed: "
                            f"{', '.join(allowed)})")


def _check_sweep_outputs(args: argparse.Namespace) -> None:
    """Every output of `dtdc-twin sweep` writable, before anything runs."""
    from dtdc_twin.sweep import RESULTS

    if args.record and args.out is None:
        raise OutputError("--record: needs --out DIR")
    if args.out is not None:
        check_writable(args.out, None, "--out")
    outputs = [(args.csv, ".csv", "--csv"), (args.png, ".png", "--png")]
    if args.out is not None:
        outputs += [(args.out / RESULTS, ".csv", "--out"),
                    (args.out / f"{args.metric}.png", ".png", "--out")]
    for path, suffix, what in outputs:
        if path is not None:
            check_writable(path, suffix, what)


def _sweep_plot(rows: Sequence[dict[str, Any]], grid: dict[str, list[Any]], metric: str,
                path: Path, title: str, units: dict[str, str]) -> None:
    """A heat map of `metric` over two numeric grid keys (the mean over the runs at each
    point), else lines of it against the first numeric key, one per value of the next key
    (the mean and the spread of the runs at each point)."""
    from dtdc_twin.plots import plot_heatmap, plot_sweep
    from dtdc_twin.sweep import aggregate

    numeric = [k for k, values in grid.items()
               if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)]
    if not numeric:
        print(f"dtdc-twin: no plot {path}: no numeric grid key", file=sys.stderr)
        return
    heat_map = len(grid) == len(numeric) == 2
    group = None if heat_map else next((k for k in grid if k != numeric[0]), None)
    keys = numeric if heat_map else [numeric[0], *([group] if group else [])]
    points = aggregate(rows, keys, metric)
    if len(points) < len(rows):
        title += " (mean over the runs at each point)" if heat_map else " (mean and spread)"
    if heat_map:
        plot_heatmap(points, keys[0], keys[1], metric, path, title, units)
    else:
        plot_sweep(rows, keys[0], metric, group, path, title, units)


def _sweep_table(rows: Sequence[dict[str, Any]], grid: dict[str, list[Any]], metric: str,
                 title: str, spec: Any, units: dict[str, str]) -> str:
    """One line per run (the grid values, the status, the machine's headline figures and
    `metric`), or per grid point (mean and max of `metric`) with samples."""
    from dtdc_twin.sweep import aggregate

    if "sample" not in rows[0]:
        columns = [*grid, "status", *dict.fromkeys([*_headline_columns([spec]), metric])]
        return _table([{c: r.get(c, "") for c in columns} for r in rows], title=title,
                      units=units)
    return _table(aggregate(rows, list(grid), metric),
                  title=f"{title}: {metric} over the samples of each point",
                  units=units | {f"{metric}_max": units.get(metric, "")})


def _headline_columns(specs: Sequence[Any]) -> list[str]:
    """The machines' headline figures, then their own metrics, each once."""
    return list(dict.fromkeys([*(h for s in specs for h in s.headline),
                               *(m for s in specs for m in s.metric_units)]))


@contextlib.contextmanager
def _sample_progress(total: int) -> Iterator[Callable[[int], None] | None]:
    """A progress bar of a run's samples on stderr when it is a terminal (shown once the
    run has taken a second), else nothing."""
    if not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, unit="sample", file=sys.stderr, dynamic_ncols=True, delay=1.0,
              leave=False) as bar:
        yield lambda k: bar.update(k - bar.n)


def _progress(rows: Iterator[dict[str, Any]], total: int) -> Iterator[dict[str, Any]]:
    """The finished rows, with a progress bar and an ETA on stderr when it is a terminal."""
    from tqdm import tqdm

    if not total:
        print("dtdc-twin: nothing to run, every run is in the results already", file=sys.stderr)
    with tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True,
              disable=not total or not sys.stderr.isatty()) as bar:
        for row in rows:
            bar.set_postfix_str(str(row.get("status"))[:40], refresh=False)
            bar.update()
            yield row


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _summary_table(summary: Any, title: str) -> str:
    """A run's summary: one line per figure, its name (as `sweep --metric` takes it), value
    and unit."""
    rows = [("status", summary.status, ""),
            *((k, _fmt(v), summary.units[k]) for k, v in summary.values.items())]
    name_width = max(len(k) for k, _, _ in rows)
    value_width = max(len(v) for _, v, _ in rows)
    body = [f"  {k:<{name_width}}  {v:<{value_width}}  {u}".rstrip() for k, v, u in rows]
    return "\n".join([title, f"  {'figure':<{name_width}}  {'value':<{value_width}}  unit",
                      *body])


def _table(rows: Sequence[dict[str, Any]], title: str,
           units: dict[str, str] | None = None) -> str:
    """Rows as columns; a column's header is its name and ``[unit]`` where it has one."""
    keys = list(rows[0])
    headers = [f"{k} [{units[k]}]" if units and units.get(k) else k for k in keys]
    cells = [[_fmt(r[k]) for k in keys] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(headers)]
    line = "  ".join(k.ljust(w) for k, w in zip(headers, widths, strict=True))
    body = ["  ".join(c.ljust(w) for c, w in zip(cell, widths, strict=True)) for cell in cells]
    return "\n".join([title, line, "-" * len(line), *body])


if __name__ == "__main__":
    sys.exit(main())
