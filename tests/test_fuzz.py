"""Property: whatever a user hands the command line (a shipped scenario mutated, or a
command line put together from its options), the answer is exactly one line on stderr with
exit code 2, or a clean run (exit 0, nothing on stderr); never a traceback, never a hang,
and a refused command touches no output.

Runs `dtdc_twin.cli.main` in this process. Budget (kept modest for the suite): 60 mutated
scenarios and 40 command lines, derandomized (the same cases every run, so CI is
reproducible), a 10 s Hypothesis deadline and a 20 s alarm per case (a hang fails the case
instead of the suite); a mutated scenario that passes `check` is also run when it has at
most 2,000 samples (one that asks for more is a valid, merely long, run).
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import tempfile
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dtdc_twin import scenario
from dtdc_twin.cli import main
from dtdc_twin.errors import DtdcError
from dtdc_twin.paths import SCENARIOS_DIR

SHIPPED = sorted(SCENARIOS_DIR.rglob("*.yaml"))
RAW = {path: yaml.safe_load(path.read_text()) for path in SHIPPED}
#: Largest run a property case makes (samples).
MAX_RUN_SAMPLES = 2_000
#: Wall-clock limit of one case [s]: beyond it the case has hung.
CASE_TIMEOUT = 20
EARLIER = b"earlier output"
#: Overrides that make a long scenario short, for the command lines that run it.
SHORTEN = ["--set", "duration=0.8", "--set", "metrics.transient=0", "--set",
           "metrics.final_window=0.4"]


def budget(examples: int) -> settings:
    """The suite's budget; ``DTDC_TWIN_FUZZ_EXAMPLES=N`` makes a longer, random campaign."""
    campaign = int(os.environ.get("DTDC_TWIN_FUZZ_EXAMPLES", "0"))
    return settings(max_examples=campaign or examples, deadline=timedelta(seconds=10),
                    derandomize=not campaign, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


class Hung(Exception):
    """A case ran past `CASE_TIMEOUT`."""


@contextlib.contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    def expire(signum: int, frame: Any) -> None:
        raise Hung(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of the command in this process."""
    out, err = io.StringIO(), io.StringIO()
    with time_limit(CASE_TIMEOUT), contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: --help, or a usage error
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def assert_clean_or_one_line(code: int, err: str, argv: list[str]) -> None:
    assert "Traceback" not in err, (argv, err)
    if code == 0:  # nothing on stderr but the command's notices ("no plot: …")
        assert all(line.startswith("dtdc-twin: ") for line in err.splitlines()), (argv, err)
    else:
        assert code == 2, (argv, code, err)
        assert err.startswith("dtdc-twin: error: ") and err.count("\n") == 1, (argv, err)


# --- mutated scenarios ---------------------------------------------------------------------


def key_paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a YAML tree (mapping keys and list indices)."""
    paths = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            paths += key_paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            paths += key_paths(value, (*prefix, index))
    return paths


FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -1.0, 1e-300, 5e-324, 1e300, 1e-13, 1e9, 0.02, 0.4, 7.9])
VALUES = st.one_of(
    FLOATS, st.integers(-10**20, 10**20), st.booleans(), st.none(), st.text(max_size=12),
    st.sampled_from(["../../x", "/dev/zero", "a\0b", "x" * 300, "", "0.02", "lqr", "dt_tdc",
                     "excavator", "first_order", "uniform", "step"]),
    st.lists(FLOATS, max_size=4), st.lists(st.lists(st.floats(-5, 5), max_size=3), max_size=3),
    st.dictionaries(st.sampled_from(["kind", "value", "time", "final", "key"]),
                    FLOATS | st.sampled_from(["constant", "step", "uniform"]), max_size=3))


def _set(tree: Any, path: tuple[Any, ...], value: Any) -> None:
    for part in path[:-1]:
        tree = tree[part]
    tree[path[-1]] = value


def _delete(tree: Any, path: tuple[Any, ...]) -> None:
    for part in path[:-1]:
        tree = tree[part]
    del tree[path[-1]]


@st.composite
def mutated_scenario(draw: st.DrawFn) -> tuple[str, bytes]:
    """(shipped file name, mutated file content)."""
    path = draw(st.sampled_from(SHIPPED))
    original = path.read_bytes()
    how = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "bytes"]))
    if how == "bytes":
        at = draw(st.integers(0, len(original)))
        cut = draw(st.integers(0, 8))
        return path.name, original[:at] + draw(st.binary(max_size=8)) + original[at + cut:]
    tree = yaml.safe_load(original)
    target = draw(st.sampled_from(key_paths(tree)))
    if how == "replace":
        _set(tree, target, draw(VALUES))
    elif how == "delete":
        _delete(tree, target)
    else:
        holder = tree
        for part in target[:-1]:
            holder = holder[part]
        if isinstance(holder, dict):
            holder[draw(st.sampled_from(["colour", "kind", "gain", "x", "plant"]))] = \
                draw(VALUES)
    return path.name, yaml.safe_dump(tree, allow_unicode=True).encode()


def _runs_quickly(path: Path) -> bool:
    try:
        return scenario.load(path).n_samples <= MAX_RUN_SAMPLES
    except DtdcError:
        return False


@budget(60)
@given(case=mutated_scenario(), record=st.booleans())
def test_a_mutated_scenario_is_refused_in_one_line_or_runs_cleanly(
        case: tuple[str, bytes], record: bool) -> None:
    name, content = case
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        path = root / name
        path.write_bytes(content)
        code, _, err = run_cli(["check", str(path)])
        assert_clean_or_one_line(code, err, ["check", name])
        if code != 0 or not _runs_quickly(path):
            return
        out = root / "earlier.rrd"
        out.write_bytes(EARLIER)
        argv = ["run", str(path), *(["--out", str(out)] if record else ["--no-record"]),
                "--json"]
        code, _, err = run_cli(argv)
        assert_clean_or_one_line(code, err, argv)
        if code != 0 or not record:
            assert out.read_bytes() == EARLIER
            assert sorted(p.name for p in root.iterdir()) == sorted([name, out.name])


# --- command lines --------------------------------------------------------------------------

KEYS = sorted({".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in path).replace(
    ".[", "[") for raw in RAW.values() for path in key_paths(raw)} | {
    "plant.hydraulics.dead_zone[0]", "plant.hydraulics.dead_zone", "nonexistent.key",
    "controller.delay", "plant.max_step", "a..b", "x[", "[0]"})
TEXT = st.sampled_from(["0", "-1", "1e9", "1e-300", "inf", ".nan", "true", "'0.02'", "[1, 2]",
                        "[[1,2],[3]]", "{", "null", "x" * 300, "[" * 100, "/dev/zero",
                        "../../x", "&a [*a]", "0.1", "0.02"]) | st.text(max_size=10)
OPTIONS = {
    "run": [("--out", ["{dir}/x.rrd", "/proc/x.rrd", "{dir}/afile/x.rrd", "{dir}/x.txt"]),
            ("--png", ["/proc/f.png", "{dir}/f.png", "{dir}/afile/f.png"]),
            ("--json", None), ("--no-record", None)],
    "check": [],
    "compare": [("--png", ["/proc/f.png", "{dir}/f.png"]), ("--json", None)],
    "sweep": [("--grid", ["period=0.2,0.4", "perod=1", "plant.x0=0,0.2", "name=[[[",
                          "period=", "controller.kind=dt_tdc,lqr"]),
              ("--samples", ["0", "2", "-1", "x"]), ("--seed", ["0", "-3", "x"]),
              ("--uncertain", ["plant.x0=uniform:0:1", "plant.x0=normal:0:-1", "x=uniform",
                               "nope.key=uniform:0:1", "plant.x0=uniform:inf:1"]),
              ("--jobs", ["1", "0", "-1", "x"]), ("--metric", ["peak_error", "nope"]),
              ("--out", ["{dir}/sweep", "/proc/s", "{dir}/afile"]), ("--json", None),
              ("--csv", ["{dir}/s.csv", "/proc/s.csv"])],
    "identify": [("--out", ["{dir}/g.csv", "/proc/g.csv", "{dir}/g.txt"]),
                 ("--points", ["3", "4", "-1", "1e9", "x"]),
                 ("--settle", ["inf", "-1", "nan", "1e300", "0.05"]),
                 ("--window", ["inf", "0", "0.04", "x"])],
}


@st.composite
def command_line(draw: st.DrawFn, folder: str) -> list[str]:
    command = draw(st.sampled_from(sorted(OPTIONS)))
    files = [str(p) for p in SHIPPED] + ["/dev/zero", f"{folder}/missing.yaml", folder]
    argv = [command, draw(st.sampled_from(files))]
    if command == "identify":
        argv[1] = draw(st.sampled_from([str(p) for p in SHIPPED if "excavator" in str(p)]
                                       + ["/dev/zero"]))
    for _ in range(draw(st.integers(0, 3))):
        option, values = draw(st.sampled_from(OPTIONS[command] or [("--set", None)]))
        argv.append(option)
        if values is not None:
            argv.append(draw(st.sampled_from(values)).format(dir=folder))
    for _ in range(draw(st.integers(0, 2))):
        argv += ["--set", f"{draw(st.sampled_from(KEYS))}={draw(TEXT)}"]
    if command in ("run", "sweep", "compare") and _too_long(argv[1]):
        argv += SHORTEN
    if command == "sweep":
        argv += ["--jobs", "1"]
    return argv


@budget(40)
@given(data=st.data())
def test_a_command_line_is_refused_in_one_line_or_runs_cleanly(data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        (root / "afile").write_bytes(EARLIER)
        argv = data.draw(command_line(folder))
        code, _, err = run_cli(argv)
        assert_clean_or_one_line(code, err, argv)
        if code != 0:
            assert sorted(p.name for p in root.iterdir()) == ["afile"], argv
            assert (root / "afile").read_bytes() == EARLIER


def _too_long(file: str) -> bool:
    """A shipped scenario of more than `MAX_RUN_SAMPLES` samples."""
    path = Path(file)
    return path.suffix == ".yaml" and path.is_file() and not _runs_quickly(path)
