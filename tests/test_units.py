"""Units: scenario values written with units, the unit of every channel and figure of every
machine, one unit per panel, and bounds judged channel by channel."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtdc_twin import machines, scenario
from dtdc_twin.assemble import assemble, simulate, spec_of
from dtdc_twin.cli import main
from dtdc_twin.config import unit_of
from dtdc_twin.errors import ScenarioError
from dtdc_twin.machines.excavator.config import ExcavatorScenario
from dtdc_twin.machines.excavator.hydraulics import HydraulicParams
from dtdc_twin.machines.spec import DEFAULT_VIEWS
from dtdc_twin.metrics import ERROR_FIGURES, RUN_FIGURES, figure_units, summarize
from dtdc_twin.sweep import sweep
from dtdc_twin.units import DIMENSIONLESS, factor, registry
from dtdc_twin.views import panels
from tests.helpers import EXCAVATOR, FIRST_ORDER

TWO_LINK = FIRST_ORDER.parent / "two_link"
LEVELLING = EXCAVATOR / "levelling_dt_tdc_0kg.yaml"
HOLD = EXCAVATOR / "hold_payload.yaml"
#: A short run of each machine.
RUNS = {"first_order": (FIRST_ORDER / "fig2_dt_tdc_T004.yaml", ["duration=3"]),
        "two_link_arm": (TWO_LINK / "fig5_dt_tdc_300kg.yaml",
                         ["duration=2", "metrics.transient=1"]),
        "excavator": (LEVELLING, ["duration=2"])}


@pytest.mark.parametrize(("path", "override", "read", "expected"), [
    (LEVELLING, "period=20 ms", lambda s: s.period, 0.02),
    (LEVELLING, "plant.hydraulics.relief_pressure=10 bar",
     lambda s: s.plant.hydraulics["relief_pressure"], 1e6),
    (LEVELLING, "plant.hydraulics.pump_flow=0.5 L/min",
     lambda s: s.plant.hydraulics["pump_flow"], 0.5e-3 / 60),
    (LEVELLING, "plant.hydraulics.bore=16 mm", lambda s: s.plant.hydraulics["bore"], 0.016),
    (LEVELLING, "plant.hydraulics.dead_zone=[20 %, 0.15, 0.25]",
     lambda s: s.plant.hydraulics["dead_zone"], (0.2, 0.15, 0.25)),
    (LEVELLING, "plant.payload_mass=200 g", lambda s: s.plant.payload_mass, 0.2),
    (LEVELLING, "joystick.max_cylinder_speed=35 mm/s",
     lambda s: s.joystick.max_cylinder_speed, 0.035),
    (TWO_LINK / "fig3_dt_tdc_0kg.yaml", "plant.payload_mass=300 kg",
     lambda s: s.plant.payload_mass, 300.0),
    (TWO_LINK / "fig3_dt_tdc_0kg.yaml", "plant.q0=[30 deg, -60 deg]",
     lambda s: s.plant.q0, (np.pi / 6, -np.pi / 3)),
    (TWO_LINK / "steps_pid_0kg.yaml", "controller.kp=[1.6 kN*m/rad, 1e5]",
     lambda s: s.controller.kp, (1600.0, 1e5)),
    (FIRST_ORDER / "fig2_dt_tdc_T004.yaml", "inputs.x={kind: step, time: 500 ms, final: 1}",
     lambda s: s.inputs["x"].time, 0.5),
    (FIRST_ORDER / "fig2_dt_tdc_T004.yaml", "metrics.transient=2 min",
     lambda s: s.metrics.transient, 120.0),
])
def test_values_written_with_units_are_converted_to_si(
        path: Path, override: str, read: Callable[[Any], Any], expected: Any) -> None:
    value = read(scenario.load(path, [override, "duration=200"]))
    np.testing.assert_allclose(value, expected, rtol=1e-12)


def test_plain_numbers_are_si_even_without_a_dot() -> None:
    """1e6 (no dot) is a number, as in YAML 1.2 (PyYAML's YAML 1.1 reads a string): the
    number in Pa."""
    sc = scenario.load(LEVELLING, ["plant.hydraulics.relief_pressure=1e6"])
    assert sc.plant.hydraulics == {"relief_pressure": 1e6}
    assert isinstance(sc, ExcavatorScenario) and sc.period == 0.02  # "20 ms" in the file


@pytest.mark.parametrize(("override", "message"), [
    ("period=20 kg", "--set period=20 kg: period: '20 kg' is in kg: expected a time as a "
     "number in s or with a unit (e.g. '20 ms')"),
    ("plant.hydraulics.relief_pressure=10 bar/s", "--set plant.hydraulics.relief_pressure=10 "
     "bar/s: plant.hydraulics.relief_pressure: '10 bar/s' is in bar/s: expected a pressure "
     "as a number in Pa or with a unit (e.g. '10 bar')"),
    ("plant.hydraulics.relief_pressure=10", "--set plant.hydraulics.relief_pressure=10: "
     "plant.hydraulics.relief_pressure: 10 Pa is outside the plausible range 10000 … 1e+08 Pa "
     "(plain numbers are in SI: write the unit, e.g. '10 bar', '0.5 L/min', '16 mm')"),
    ("plant.hydraulics.pump_flow=0.5", "--set plant.hydraulics.pump_flow=0.5: "
     "plant.hydraulics.pump_flow: 0.5 m³/s is outside the plausible range 1e-08 … 0.01 m³/s "
     "(plain numbers are in SI: write the unit, e.g. '10 bar', '0.5 L/min', '16 mm')"),
    ("plant.hydraulics.bore=16 cm³", "--set plant.hydraulics.bore=16 cm³: "
     "plant.hydraulics.bore: '16 cm³' is in cm³: expected a length as a number in m or with a "
     "unit (e.g. '16 mm')"),
    ("plant.hydraulics.dead_zone=[0.1, 0.2]", "--set plant.hydraulics.dead_zone=[0.1, 0.2]: "
     "plant.hydraulics.dead_zone: needs 3 values (one per valve: boom, stick, bucket) or one "
     "for all, got 2"),
    ("period='0.02'", "--set period='0.02': period: '0.02' is a string without a unit: "
     "expected a time as a number in s or with a unit (e.g. '20 ms'), a number without "
     "quotes"),
    ("plant.hydraulics.viscosity=32 cSt", "--set plant.hydraulics.viscosity=32 cSt: "
     "plant.hydraulics.viscosity: unknown key in plant.hydraulics (allowed: bore, bypass_area, "
     "bypass_exponent, dead_zone, discharge_coefficient, metering_area, oil_density, "
     "pump_flow, relief_pressure, rod, servo_rate_limit, servo_time_constant, tank_pressure, "
     "vapour_pressure)"),
    ("plant.payload_mass=0.2 furlongs", "--set plant.payload_mass=0.2 furlongs: "
     "plant.payload_mass: '0.2 furlongs' is in fur: expected a mass as a number in kg or with "
     "a unit (e.g. '200 g')"),
    ("plant.payload_mass=lots", "--set plant.payload_mass=lots: plant.payload_mass: 'lots': "
     "unknown unit 'lots': expected a mass as a number in kg or with a unit (e.g. '200 g')"),
    ("plant.payload_mass=true", "--set plant.payload_mass=true: plant.payload_mass: must be a "
     "mass as a number in kg or with a unit (e.g. '200 g'), got True"),
    ("plant.q0=[0.5, 1 m, 0]", "--set plant.q0=[0.5, 1 m, 0]: plant.q0.1: '1 m' is in m: "
     "expected an angle as a number in rad or with a unit (e.g. '30 deg')"),
    ("period=inf ms", "--set period=inf ms: period: 'inf ms' is not finite: expected a time "
     "as a number in s or with a unit (e.g. '20 ms')"),
])
def test_a_wrong_unit_is_one_line_naming_the_key_and_the_unit(override: str,
                                                              message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario.load(LEVELLING, [override])
    assert str(info.value) == message


def test_the_cli_refuses_a_relief_pressure_meant_in_bar(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The value that used to run at 10 Pa and diverge is refused before anything runs."""
    out = tmp_path / "run.rrd"
    assert main(["run", str(LEVELLING), "--out", str(out),
                 "--set", "plant.hydraulics.relief_pressure=10"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "10 Pa is outside the plausible range" in err
    assert not out.exists()


def test_every_hydraulic_parameter_has_a_unit_and_a_plausible_range_around_its_default() -> None:
    defaults = HydraulicParams()
    names = {f.name for f in dataclasses.fields(HydraulicParams)}
    assert set(HydraulicParams.UNITS) == names == set(HydraulicParams.PLAUSIBLE)
    for name, unit in HydraulicParams.UNITS.items():
        registry().Unit("dimensionless" if unit == DIMENSIONLESS else unit)
        low, high = HydraulicParams.PLAUSIBLE[name]
        assert all(low <= v <= high for v in np.atleast_1d(getattr(defaults, name))), name
    # a hydraulics override is a number in its field's unit: the 1:14 machine's 10 bar
    sc = scenario.load(LEVELLING, ["plant.hydraulics={relief_pressure: 1 MPa, rod: 8 mm}"])
    assert sc.plant.hydraulics == {"relief_pressure": 1e6, "rod": 0.008}


@pytest.mark.parametrize(("key", "unit"), [
    ("period", "s"), ("plant.payload_mass", "kg"), ("plant.q0", "rad"),
    ("reference.time_constant", "s"), ("joystick.max_cylinder_speed", "m/s"),
    ("joystick.end_margin", "m"), ("plant.load_time_constant", "s"),
    ("controller.kp", "s/m"), ("name", None), ("metrics.tolerance", None),
])
def test_the_unit_of_a_scenario_key_can_be_read_back(key: str, unit: str | None) -> None:
    assert unit_of(ExcavatorScenario, key) == unit


@pytest.mark.parametrize("kind", list(RUNS))
def test_every_channel_and_figure_has_exactly_one_unit_of_its_machine(kind: str) -> None:
    path, overrides = RUNS[kind]
    sc = scenario.load(path, overrides)
    spec = spec_of(sc)
    assert spec is machines.spec_of(kind)
    trajectory = simulate(sc)
    for name, series in trajectory.series.items():
        assert len(series.units) == len(series.channels), name
        for unit in series.units:  # units pint understands (the display conversions)
            registry().Unit("dimensionless" if unit == DIMENSIONLESS else unit)
    summary = summarize(trajectory, sc.metrics, spec)
    assert set(summary.values) == set(summary.units) == set(figure_units(spec))
    machine_units = {*spec.units.tracked.values(), *spec.units.inputs.values(),
                     *spec.metric_units.values(), *RUN_FIGURES.values()}
    assert set(summary.units.values()) <= machine_units
    for channel, unit in spec.units.tracked.items():
        for figure in ERROR_FIGURES:
            assert summary.units[f"{figure}_{channel}"] == unit
        e = np.abs(trajectory["error"][:, list(spec.units.tracked).index(channel)])
        assert summary[f"peak_error_{channel}"] == e.max()
    for name in spec.headline:
        assert name in summary.units
    assert summary.units["sim_time"] == "s" and summary["sim_time"] == pytest.approx(
        sc.duration)


@pytest.mark.parametrize("kind", list(RUNS))
def test_each_panel_shows_one_unit_and_every_channel_is_in_some_panel(kind: str) -> None:
    path, overrides = RUNS[kind]
    sc = scenario.load(path, overrides)
    trajectory = simulate(sc)
    resolved = panels(spec_of(sc).views, trajectory.series)
    assert len(resolved) == len(spec_of(sc).views)  # no view of a machine is empty
    shown = set()
    for panel in resolved:
        assert panel.unit and panel.label.endswith(f"[{panel.display}]")
        for name, channels in panel.channels.items():
            units = trajectory.series[name].units
            assert {units[i] for i in channels} == {panel.unit}
            shown |= {(name, i) for i in channels}
    every = {(name, i) for name, s in trajectory.series.items() for i in range(len(s.channels))}
    assert every == shown


def test_mixed_units_split_and_plots_may_convert_for_display() -> None:
    sc = scenario.load(LEVELLING, ["duration=1"])
    trajectory = simulate(sc)
    resolved = panels(DEFAULT_VIEWS, trajectory.series)  # views without a unit: one per unit
    state = [p for p in resolved if p.title == "State vs desired"]
    assert [(p.unit, p.channels) for p in state] == [
        ("m/s", {"tracked": (0, 1), "desired": (0, 1), "input": (0, 1)}),
        ("rad/s", {"tracked": (2,), "desired": (2,), "input": (2,)}),
        ("m", {"measured": (0, 1, 2)})]  # the strokes
    by_label = {p.label: p for p in panels(spec_of(sc).views, trajectory.series)}
    assert by_label["Path error [mm]"].scale == pytest.approx(1e3)
    assert by_label["Bucket angle drift [rad]"].channels == {"path/error": (2,)}
    assert factor("Pa", "bar") == pytest.approx(1e-5)
    assert factor("m³/s", "L/min") == pytest.approx(6e4)


def test_bounds_are_judged_channel_by_channel_in_each_channels_unit() -> None:
    """A tolerance per channel (with units): Ω held to 1e-9 rad/s alone keeps the hold from
    converging; a bound on Ω alone stops the run, naming Ω and its unit."""
    loose = "metrics.tolerance={vx: 1 m/s, vz: 1 m/s, omega: 1 rad/s}"
    tight = "metrics.tolerance={vx: 1 m/s, vz: 1 m/s, omega: 1e-9 rad/s}"
    assert simulate(scenario.load(HOLD, [loose, "duration=1"])).status == "converged"
    assert simulate(scenario.load(HOLD, [tight, "duration=1"])).status == "completed"
    bound = "metrics.max_abs_error={vx: 1 m/s, vz: 1 m/s, omega: 1 mrad/s}"
    stopped = simulate(scenario.load(LEVELLING, [bound]))
    assert stopped.status == "diverged"
    assert stopped.reason == ("the tracking error of omega left the bound "
                              "metrics.max_abs_error = 0.001 rad/s after the transient")


@pytest.mark.parametrize(("override", "message"), [
    ("metrics.tolerance={vx: 2 mm/s, vz: 2 mm/s}", "--set metrics.tolerance={vx: 2 mm/s, vz: "
     "2 mm/s}: metrics.tolerance: must name every tracked channel, each with its bound "
     "(allowed: vx [m/s], vz [m/s], omega [rad/s])"),
    ("metrics.tolerance={vx: 2 mm/s, vz: 2 mm/s, omega: 2 mm/s}", "--set metrics.tolerance="
     "{vx: 2 mm/s, vz: 2 mm/s, omega: 2 mm/s}: metrics.tolerance.omega: '2 mm/s' is in mm/s: "
     "expected an angular velocity as a number in rad/s or with a unit (e.g. '90 deg/s')"),
    ("metrics.max_abs_error={vx: 0, vz: 1, omega: 1}", "--set metrics.max_abs_error="
     "{vx: 0, vz: 1, omega: 1}: metrics.max_abs_error.vx: must be positive, got 0"),
])
def test_a_bad_channel_bound_is_refused_at_check(override: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        assemble(scenario.load(LEVELLING, [override]), str(LEVELLING))
    assert str(info.value) == message


def test_a_sweep_grid_with_units_gives_si_columns() -> None:
    sc = scenario.load(FIRST_ORDER / "fig2_dt_tdc_T004.yaml", ["duration=2",
                                                                "metrics.transient=1"])
    rows = sweep(sc, {"period": ["20 ms", "40 ms"]}, "test")
    assert [r["period"] for r in rows] == [0.02, 0.04]
    assert all(r["peak_error_after_x"] < 0.05 for r in rows), rows


def test_rerun_views_name_their_unit_and_hide_the_channels_of_other_units(
        tmp_path: Path) -> None:
    """In the recording's blueprint each plot view is named with its SI unit, and a view of a
    series mixing units (the excavator's V_x, V_z, Ω) shows only its unit's channels."""
    from dtdc_twin import recording

    sc = scenario.load(LEVELLING, ["duration=0.5"])
    trajectory = simulate(sc)
    path = tmp_path / "run.rrd"
    recording.write(trajectory, recording.RecordingContent(
        sc.name, scenario.dump(sc), views=spec_of(sc).views), path)
    names = {name for kind, name, _ in recording.blueprint_views(path) if kind == "TimeSeries"}
    assert {"Bucket tip velocity vs joystick [m/s]", "Bucket angular rate vs joystick [rad/s]",
            "Path error [m]", "Pressures: supply and chambers, absolute [Pa]"} <= names
    import rerun as rr

    masks = set()
    reader = rr.chunk.RrdReader(path)
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            rows = chunk.to_record_batch().to_pydict()
            if "/overrides/series/tracked/" in chunk.entity_path and \
                    "SeriesLines:visible_series" in rows:
                masks.add(tuple(rows["SeriesLines:visible_series"][-1]))
    assert masks == {(True, True, False), (False, False, True)}
