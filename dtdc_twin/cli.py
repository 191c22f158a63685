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
    p.add_argument("--log", type=Path, nargs="+", metavar="LOG",
                   help="identify from these logs' held commands (e.g. of `excite --design "
                   "steps`) instead of the twin")
    p.add_argument("--points", type=int, default=41,
                   help=f"commands on [-1, 1] (odd, 3 … {MAX_POINTS})")
    p.add_argument("--settle", type=float, default=0.3,
                   help=f"settling time [s] (0 … {MAX_IDENTIFY_TIME:g})")
    p.add_argument("--window", type=float, default=0.1,
                   help=f"averaging window [s] (a period … {MAX_IDENTIFY_TIME:g})")
    p.set_defaults(command=_identify)

    p = command("excite", "design an excitation experiment for the excavator, or run one on "
                "the twin and log it", overrides)
    p.add_argument("scenario", type=Path, help="an excavator scenario: the twin to design on "
                   "(or to run on, with --log)")
    p.add_argument("--out", type=Path, help="write the designed experiment (.yaml)")
    p.add_argument("--experiment", type=Path,
                   help="an experiment written by --out, instead of designing one")
    p.add_argument("--log", type=Path, help="run the experiment on the scenario's twin and "
                   "write its log (.csv, .parquet or .rrd; one per payload: _<m>kg added)")
    p.add_argument("--design", default="steps", help="steps or prbs")
    p.add_argument("--payloads", default=None,
                   help="comma-separated payloads [kg] (default: the scenario's)")
    p.add_argument("--levels", type=int, default=10, help="steps: levels per sign")
    p.add_argument("--hold", type=float, default=0.4, help="steps: hold per level [s]")
    p.add_argument("--duration", type=float, default=10.0, help="prbs: length [s]")
    p.add_argument("--seed", type=int, default=0, help="prbs: seed of the draws")
    p.add_argument("--noise", type=float, default=0.05,
                   help="stroke sensor noise σ [mm] for judging excitation")
    p.set_defaults(command=_excite)

    p = command("calibrate", "fit the twin's parameters to logs of a machine", overrides)
    p.add_argument("scenario", type=Path, help="the base scenario (excavator or two-link)")
    p.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                   help="logs to fit (.csv, .parquet, .rrd)")
    p.add_argument("--fit", action="append", required=True, metavar="KEY,KEY,...",
                   help="scenario keys to fit, e.g. plant.hydraulics.pump_flow (repeatable)")
    p.add_argument("--holdout", type=Path, nargs="+", default=[], metavar="LOG",
                   help="logs to validate on, not fitted")
    p.add_argument("--out", type=Path, required=True,
                   help="the calibrated scenario (.yaml)")
    p.add_argument("--report", type=Path,
                   help="the report figure (.png; default: --out with .png)")
    p.add_argument("--noise", type=float,
                   help="measurement noise σ for judging identifiability [mm of stroke, "
                   "mrad of angle] (default 0.05)")
    p.add_argument("--pressure-weight", type=float, default=0.0,
                   help="fit a logged supply pressure too, with this weight [mm per bar]: "
                   "the stroke noise over the pressure noise (0: strokes only)")
    p.add_argument("--max-iterations", type=int, default=40, help="of the optimizer")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(command=_calibrate)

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
    if args.log:
        return _identify_from_logs(args, sc, source)
    if not 3 <= args.points <= MAX_POINTS or args.points % 2 == 0:
        raise ScenarioError("--points", "", f"must be odd, 3 … {MAX_POINTS}, got "
                            f"{args.points}")
    _check_settle(args)
    if not sc.period <= args.window <= MAX_IDENTIFY_TIME:
        raise ScenarioError("--window", "", f"must be at least a period ({sc.period:g} s) "
                            f"and at most {MAX_IDENTIFY_TIME:g} s, got {args.window:g}")
    _check_characteristic_outputs(args, sc.name)
    characteristic = identify(
        lambda n: build_plant([config] * n, sc.period, sc.sensors.lowpass_time_constant,
                              [source] * n),
        sc.period, args.points, args.settle, args.window)
    _save_characteristic(characteristic, args, f"identified on {sc.name}")
    return 0


def _check_settle(args: argparse.Namespace) -> None:
    if not 0 <= args.settle <= MAX_IDENTIFY_TIME:
        raise ScenarioError("--settle", "", f"must be 0 … {MAX_IDENTIFY_TIME:g} s, got "
                            f"{args.settle:g}")


def _check_characteristic_outputs(args: argparse.Namespace, name: str) -> None:
    """identify's table (default runs/NAME_characteristic.csv) and plot, writable."""
    args.out = args.out or Path("runs") / f"{name}_characteristic.csv"
    check_writable(args.out, ".csv", "--out")
    if args.png is not None:
        check_writable(args.png, ".png", "--png")


def _identify_from_logs(args: argparse.Namespace, sc: Any, source: str) -> int:
    from dtdc_twin.calibration import logs
    from dtdc_twin.calibration.replay import machine_for
    from dtdc_twin.machines.excavator.identification import identify_from_logs

    _check_settle(args)
    if not 0 < args.window <= MAX_IDENTIFY_TIME:
        raise ScenarioError("--window", "", f"must be above 0 and at most "
                            f"{MAX_IDENTIFY_TIME:g} s, got {args.window:g}")
    _check_characteristic_outputs(args, sc.name)
    machine = machine_for(sc, source)
    read = logs.read_all(args.log, machine.schema(sc))
    characteristic = identify_from_logs(read, args.settle, args.window)
    names = ", ".join(Path(p).name for p in args.log)
    _save_characteristic(characteristic, args, f"identified from {names}")
    return 0


def _save_characteristic(characteristic: Any, args: argparse.Namespace, title: str) -> None:
    characteristic.save(args.out)
    if args.png is not None:
        from dtdc_twin.plots import plot_characteristic
        plot_characteristic(characteristic, args.png, title=title)
    zones = characteristic.dead_zone()
    print(f"valve characteristic: {args.out}")
    for i, name in enumerate(("boom", "stick", "bucket")):
        print(f"  {name:<6} dead zone u in [{zones[i, 0]:+.2f}, {zones[i, 1]:+.2f}], "
              f"v from {characteristic.v_min[i] * 1e3:+.1f} to "
              f"{characteristic.v_max[i] * 1e3:+.1f} mm/s")


def _excite(args: argparse.Namespace) -> int:
    from dtdc_twin import scenario
    from dtdc_twin.calibration import excitation
    from dtdc_twin.errors import ScenarioError
    from dtdc_twin.machines.excavator.config import ExcavatorScenario

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    if not isinstance(sc, ExcavatorScenario):
        raise ScenarioError(source, "plant.kind", f"excite designs valve experiments for the "
                            f"excavator (allowed: excavator), got {sc.plant.kind}; log a "
                            "closed-loop run of the arm instead (README, Calibration)")
    if args.out is None and args.log is None:
        raise OutputError("excite: nothing to write: give --out EXPERIMENT.yaml and/or "
                          "--log LOG")
    if args.experiment is not None and args.out is not None:
        raise OutputError("--out: an experiment given with --experiment is not redesigned")
    if args.out is not None:
        check_writable(args.out, ".yaml", "--out")
    if args.experiment is not None:
        experiment = excitation.Experiment.load(args.experiment)
    else:
        payloads = _payloads(args.payloads, sc.plant.payload_mass)
        for name, low in (("levels", 1), ("hold", 0.0), ("duration", 0.0), ("noise", 0.0)):
            if not getattr(args, name) > low:
                raise OutputError(f"--{name}: must be > {low}, got {getattr(args, name)}")
        experiment = excitation.design(sc, source, args.design, payloads, args.levels,
                                       args.hold, args.duration, args.seed, args.noise)
    log_paths = []
    if args.log is not None:
        log_paths = _log_paths(args.log, [r.payload for r in experiment.runs])
    if args.out is not None:
        experiment.save(args.out, source)
        print(f"experiment: {args.out}")
    print(_excitation_table(experiment))
    for run, path in zip(experiment.runs, log_paths, strict=False):
        _write_twin_log(sc, source, experiment, run, path)
        print(f"log of the twin ({run.payload:g} kg): {path}")
    return 0


def _payloads(text: str | None, default: float) -> list[float]:
    if text is None:
        return [default]
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or any(not 0.0 <= v <= 2.0 for v in values):
        raise OutputError(f"--payloads {text}: expected comma-separated masses in [0, 2] kg")
    return values


def _log_paths(path: Path, payloads: Sequence[float]) -> list[Path]:
    from dtdc_twin.calibration.logs import FORMATS

    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise OutputError(f"--log {path}: must end in {', '.join(FORMATS)}")
    paths = [path] if len(payloads) == 1 else [
        path.with_name(f"{path.stem}_{m:g}kg{path.suffix}") for m in payloads]
    for p in paths:
        check_writable(p, path.suffix, "--log")
    return paths


def _excitation_table(experiment: Any) -> str:
    runs = ", ".join(f"{r.payload:g} kg: {r.duration:.2f} s" for r in experiment.runs)
    lines = [f"{experiment.design} experiment, T = {experiment.period:g} s; runs: {runs}",
             "RMS stroke change for +1 % of each parameter, on the twin (first run):"]
    width = max(len(k) for k in experiment.sensitivity)
    for key, value in experiment.sensitivity.items():
        mark = "not excited" if key in experiment.not_excited else "excited"
        lines.append(f"  {key:<{width}}  {value:10.3g} mm  {mark}")
    lines += [f"  {key}: {why}" for key, why in experiment.not_excited.items()]
    return "\n".join(lines)


def _write_twin_log(sc: Any, source: str, experiment: Any, run: Any, path: Path) -> None:
    from dtdc_twin import recording, scenario
    from dtdc_twin.assemble import spec_of
    from dtdc_twin.calibration import excitation, logs
    from dtdc_twin.calibration.replay import machine_for
    from dtdc_twin.metrics import summarize

    ran, trajectory, simulation = excitation.play(sc, source, run, experiment.period)
    if path.suffix.lower() == ".rrd":
        spec = spec_of(ran)
        summary = summarize(trajectory, ran.metrics, spec)
        content = recording.RecordingContent(ran.name, scenario.dump(ran), summary.as_dict(),
                                             units=summary.units, views=spec.views,
                                             model=simulation.plant.model)
        recording.write(trajectory, content, path)
        return
    schema = machine_for(sc, source).schema(sc)
    logs.write(path, excitation.as_log(trajectory, schema, run.payload, str(path)), schema)


def _calibrate(args: argparse.Namespace) -> int:
    import yaml

    from dtdc_twin import scenario
    from dtdc_twin.calibration import fit, logs, parameters, report
    from dtdc_twin.calibration.replay import machine_for

    source = str(args.scenario)
    sc = scenario.load(args.scenario, args.overrides)
    machine = machine_for(sc, source)
    check_writable(args.out, ".yaml", "--out")
    report_path = args.report or args.out.with_suffix(".png")
    check_writable(report_path, ".png", "--report")
    if args.noise is not None and not args.noise > 0:
        raise OutputError(f"--noise: must be > 0, got {args.noise}")
    if not args.pressure_weight >= 0 or args.max_iterations < 1:
        raise OutputError("--pressure-weight must be >= 0 and --max-iterations >= 1")
    parameters.parse(args.fit, machine.keys, machine.values(sc, source), machine.kind)
    schema = machine.schema(sc)
    fit_logs = logs.read_all(args.logs, schema)
    holdout = logs.read_all(args.holdout, schema) if args.holdout else []
    options = fit.Options(pressure_weight=args.pressure_weight,
                          max_iterations=args.max_iterations,
                          **({"noise": args.noise} if args.noise is not None else {}))
    result = fit.calibrate(machine, sc, source, fit_logs, holdout, args.fit, options)
    calibrated = scenario.with_overrides(
        sc, [f"name={sc.name}_calibrated", *parameters.overrides(result.fitted)], source)
    raw = calibrated.model_dump(mode="json", by_alias=True, exclude_unset=True)
    text = report.table(result)
    header = "".join(f"# {line}\n".replace("# \n", "#\n") for line in [
        f"Calibrated by `dtdc-twin calibrate` from {source} on "
        + ", ".join(str(p) for p in args.logs) + ":", *text.splitlines()])
    from dtdc_twin.output import atomic_path

    with atomic_path(args.out) as tmp:
        tmp.write_text(header + yaml.safe_dump(raw, sort_keys=False))
    report.plot(result, report_path, f"{sc.name}: calibration on "
                + ", ".join(p.name for p in args.logs))
    if args.json:
        _print_json({**report.as_dict(result), "scenario": str(args.out),
                     "report": str(report_path)})
    else:
        print(text)
        print(f"calibrated scenario: {args.out}\nreport: {report_path}")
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
