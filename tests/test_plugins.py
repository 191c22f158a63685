"""Controller plug-ins: registered from Python or installed as entry points, validated like
the shipped kinds, built from what a controller may know, stepped in batches (per row when
they say so) exactly as alone, and stopped with a clear status when they misbehave."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
import pytest

import dtdc_twin
from dtdc_twin import plugins, scenario
from dtdc_twin.assemble import assemble, simulate, simulate_batch
from dtdc_twin.cli import main
from dtdc_twin.config import PositiveFloat, Strict
from dtdc_twin.controllers.per_row import PerRow
from dtdc_twin.errors import DtdcError, ParameterError, ScenarioError
from dtdc_twin.paths import SCENARIOS_DIR
from dtdc_twin.plugins import ControllerContext, ControllerPlugin
from dtdc_twin.sweep import sweep

FIG2 = SCENARIOS_DIR / "first_order" / "fig2_dt_tdc_T004.yaml"
P_LAW = """
name: p_law
plant: {kind: first_order, x0: 0.0, disturbance: {kind: step, time: 0.5, final: 0.5}}
controller: {kind: p_law, gain: 4.0}
reference: {kind: first_order, time_constant: 1.0}
inputs: {x: {kind: step, time: 0.0, final: 1.0}}
period: 0.04
duration: 2.0
"""


class Options(Strict):
    """gain [1/s]; a fault at sample `fail_at` of the runs starting from `fail_x0` (all
    runs if None)."""

    gain: PositiveFloat = 2.0
    fail_at: int | None = None
    fail_x0: float | None = None
    fault: Literal["raise", "shape", "nan", "diagnostic"] = "raise"


class Proportional:
    """u = gain·(r − y) + cos-free integral-less P law on the first-order plant, batched:
    y, r (n, 1) → u (n, 1)."""

    channels: ClassVar = {"e": ("x",)}
    contexts: ClassVar[list[ControllerContext]] = []

    def __init__(self, context: ControllerContext) -> None:
        Proportional.contexts.append(context)
        self.period = context.period
        self.options = context.options
        assert isinstance(self.options, Options)

    def reset(self, n: int) -> None:
        self.k, self.x0 = 0, None
        self._diagnostics = {"e": np.zeros((n, 1))}

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        if self.x0 is None:
            self.x0 = y[:, 0].copy()
        e = r - y
        u = self.options.gain * e
        self._diagnostics = {"e": e}
        o = self.options
        if o.fail_at == self.k and (o.fail_x0 is None or np.any(self.x0 == o.fail_x0)):
            if o.fault == "raise":
                raise RuntimeError("the law broke")
            if o.fault == "shape":
                return u[:, :0]
            if o.fault == "diagnostic":
                self._diagnostics = {"e": e[:, 0]}
            else:
                u = np.where((self.x0 == o.fail_x0)[:, None] if o.fail_x0 is not None
                             else True, np.nan, u)
        self.k += 1
        return u

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        return self._diagnostics


class ProportionalOneRun:
    """The same law written for one run (``batched = False``): y, r (1,) → u (1,)."""

    batched = False
    channels: ClassVar = {"e": ("x",)}

    def __init__(self, context: ControllerContext) -> None:
        self.period = context.period
        self.options = context.options
        assert isinstance(self.options, Options)

    def reset(self) -> None:
        self.k, self.x0 = 0, None
        self.diagnostics = {"e": np.zeros(1)}

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        assert y.shape == (1,) and r.shape == (1,)
        if self.x0 is None:
            self.x0 = float(y[0])
        o = self.options
        e = r - y
        self.diagnostics = {"e": e}
        self.k += 1
        if o.fail_at == self.k - 1 and o.fail_x0 in (None, self.x0):
            raise RuntimeError("the law broke")
        return o.gain * e


def _needs_gain_for_each_joint(context: ControllerContext) -> Proportional:
    raise ParameterError("gain", "needs one value per joint (2)")


@pytest.fixture
def p_law() -> Iterator[None]:
    plugins.register("p_law", ControllerPlugin(Proportional, Options, ("first_order",)))
    plugins.register("p_law_one_run", ControllerPlugin(ProportionalOneRun, Options))
    yield
    plugins.unregister("p_law")
    plugins.unregister("p_law_one_run")


def load(*overrides: str) -> scenario.Scenario:
    return scenario.parse(P_LAW, "p_law.yaml", list(overrides))


# --- validation ------------------------------------------------------------------------


@pytest.mark.usefixtures("p_law")
@pytest.mark.parametrize(("override", "message"), [
    ("controller.gian=1", "controller.gian: unknown key in controller (allowed: kind, gain, "
     "fail_at, fail_x0, fault)"),
    ("controller.gain=-1", "controller.gain: must be greater than 0"),
    ("controller.gain=fast", "controller.gain: must be a valid number, got 'fast'"),
    ("controller.fault=explode", "controller.fault: must be 'raise', 'shape', 'nan' or "
     "'diagnostic'"),
    ("controller.kind=lqr", "controller.kind: unknown kind 'lqr' (allowed: dt_tdc, "
     "continuous_tdc, naive_tdc; installed plug-ins: p_law, p_law_one_run)"),
    ("controller={gain: 1}", "controller: needs a 'kind' key"),
])
def test_plugin_options_are_validated_with_one_line_errors(override: str,
                                                           message: str) -> None:
    with pytest.raises(ScenarioError) as error:
        load(override)
    assert str(error.value) == f"--set {override}: {message}"
    with pytest.raises(ScenarioError) as error:  # in the file: the file is named
        key, _, value = override.partition("=")
        scenario.parse(P_LAW.replace("gain: 4.0}", f"{key.split('.')[-1]}: {value}}}")
                       if key != "controller" and key != "controller.kind" else
                       P_LAW.replace("{kind: p_law, gain: 4.0}", value if key == "controller"
                                     else f"{{kind: {value}}}"), "p_law.yaml")
    assert str(error.value) == f"p_law.yaml: {message}"


@pytest.mark.usefixtures("p_law")
def test_a_plugin_for_another_machine_is_refused() -> None:
    with pytest.raises(ScenarioError) as error:
        scenario.load(SCENARIOS_DIR / "two_link" / "fig3_dt_tdc_0kg.yaml",
                      ["controller={kind: p_law}"])
    assert str(error.value) == ("--set controller={kind: p_law}: controller.kind: plug-in "
                                "'p_law' does not run on two_link_arm (it runs on: "
                                "first_order)")


def test_unknown_kind_lists_only_the_shipped_ones_without_plugins() -> None:
    with pytest.raises(ScenarioError) as error:
        scenario.load(FIG2, ["controller.kind=p_law"])
    assert str(error.value) == ("--set controller.kind=p_law: controller.kind: unknown kind "
                                "'p_law' (allowed: dt_tdc, continuous_tdc, naive_tdc)")


def test_a_plugin_cannot_take_a_shipped_kind_or_be_anything_else() -> None:
    with pytest.raises(DtdcError, match=r"^plug-in kind 'pid': a shipped controller has this "
                                        r"kind \(taken: dt_tdc, continuous_tdc, naive_tdc, "):
        plugins.register("pid", ControllerPlugin(Proportional))
    with pytest.raises(DtdcError, match=r"^plug-in 'p': expected a ControllerPlugin, got "
                                        r"the class Proportional$"):
        plugins.register("p", Proportional)  # type: ignore[arg-type]


@pytest.mark.usefixtures("p_law")
def test_a_plugin_section_dumps_and_overrides_like_a_shipped_one() -> None:
    sc = load("controller.fail_at=3")
    assert scenario.dump(sc).count("controller:\n  kind: p_law\n  gain: 4.0\n  fail_at: 3\n")
    again = scenario.with_overrides(sc, ["controller.gain=8"], "--set")
    assert again.controller.options == Options(gain=8.0, fail_at=3)
    with pytest.raises(ScenarioError, match=r"^--set controller\.gain=0: controller\.gain: "
                                            r"must be greater than 0$"):
        scenario.with_overrides(sc, ["controller.gain=0"], "--set")


# --- building: what the factory gets --------------------------------------------------


@pytest.mark.usefixtures("p_law")
def test_the_factory_gets_what_a_controller_may_know_and_never_the_plant() -> None:
    Proportional.contexts.clear()
    simulation = assemble(load(), "p_law.yaml")
    (context,) = Proportional.contexts
    assert set(vars(context)) == {
        "machine", "kind", "period", "reference", "input_names", "sensor_names",
        "tracked_names", "units", "u_min", "u_max", "y_min", "y_max", "options"}
    assert (context.machine, context.kind, context.period) == ("first_order", "p_law", 0.04)
    assert context.reference is simulation.reference
    assert (context.input_names, context.sensor_names, context.tracked_names) == (
        ("u",), ("x",), ("x",))
    assert dict(context.units) == {"x": "1", "u": "1/s"}
    assert context.u_min.tolist() == [-1e4] and not context.u_min.flags.writeable
    assert context.y_max.tolist() == [np.inf]
    assert context.options == Options(gain=4.0)
    assert simulation.controller_name == "p_law"


def test_two_link_and_excavator_contexts_carry_their_ranges_and_units() -> None:
    captured: list[ControllerContext] = []

    def capture(context: ControllerContext) -> Proportional:
        captured.append(context)
        raise ParameterError("gain", "only looking")

    plugins.register("look", ControllerPlugin(capture))
    try:
        for path in (SCENARIOS_DIR / "two_link" / "fig3_dt_tdc_0kg.yaml",
                     SCENARIOS_DIR / "excavator" / "levelling_dt_tdc_0kg.yaml"):
            sc = scenario.load(path, ["controller={kind: look}"])
            with pytest.raises(ScenarioError, match=r"controller\.gain: only looking$"):
                assemble(sc, str(path))
    finally:
        plugins.unregister("look")
    arm, excavator = captured
    assert arm.units["q1"] == "rad" and arm.units["tau2"] == "N·m"
    assert arm.u_max.tolist() == [2.5e5, 6e4]
    assert np.all(np.isfinite(arm.y_min)) and np.all(arm.y_min < arm.y_max)
    assert excavator.tracked_names == ("vx", "vz", "omega")
    assert excavator.units["omega"] == "rad/s" and excavator.units["s_boom"] == "m"
    assert excavator.y_min.tolist() == [0.0, 0.0, 0.0]
    assert excavator.y_max.tolist() == pytest.approx([0.09, 0.08, 0.07])


def test_factory_errors_are_scenario_errors() -> None:
    plugins.register("per_joint", ControllerPlugin(_needs_gain_for_each_joint))
    try:
        sc = scenario.load(FIG2, ["controller={kind: per_joint}"])
        with pytest.raises(ScenarioError) as error:
            assemble(sc, str(FIG2))
        assert str(error.value) == ("--set controller={kind: per_joint}: controller.gain: "
                                    "needs one value per joint (2)")
    finally:
        plugins.unregister("per_joint")


@pytest.mark.usefixtures("p_law")
def test_a_controller_of_another_period_is_refused() -> None:
    plugins.register("slow", ControllerPlugin(lambda c: type("Slow", (), {
        "period": 0.1, "reset": None, "step": None})()))
    try:
        with pytest.raises(ScenarioError) as error:
            assemble(load("controller={kind: slow}"), "p_law.yaml")
        assert str(error.value) == ("--set controller={kind: slow}: controller: plug-in 'slow' "
                                    "built a controller of period 0.1, not the scenario's "
                                    "0.04 s")
    finally:
        plugins.unregister("slow")


# --- running: batches, per-row adapter -------------------------------------------------


@pytest.mark.usefixtures("p_law")
@pytest.mark.parametrize("kind", ["p_law", "p_law_one_run"])
def test_a_batch_gives_each_run_what_it_gives_alone(kind: str) -> None:
    variants = [load(f"controller.kind={kind}", f"plant.x0={x}", f"seed={i}",
                     "sensors.noise_std=0.01") for i, x in enumerate((0.0, 0.3, -0.2, 0.5))]
    together = simulate_batch(variants)
    assert isinstance(assemble(variants).controller,
                      Proportional if kind == "p_law" else PerRow)
    for sc, batched in zip(variants, together, strict=True):
        alone = simulate(sc)
        for name in ("measured", "control", "controller/e", "error"):
            np.testing.assert_array_equal(batched[name], alone[name])
        assert batched.status == alone.status == "completed"


@pytest.mark.usefixtures("p_law")
def test_the_law_runs_as_theory_says() -> None:
    """u = g(r − x) on ẋ = cos x + u + d, u held: after the disturbance it settles where
    cos x + g(1 − x) + 0.5 = 0 (g = 4), the offset a P law cannot remove."""
    from scipy.optimize import brentq

    tr = simulate(load("duration=20"))
    x_eq = brentq(lambda x: np.cos(x) + 4.0 * (1.0 - x) + 0.5, 1.0, 1.5)
    assert tr["tracked"][-1, 0] == pytest.approx(x_eq, abs=1e-9)
    np.testing.assert_array_equal(tr["control"][:, 0], 4.0 * (1.0 - tr["measured"][:, 0]))


# --- faults ----------------------------------------------------------------------------


@pytest.mark.usefixtures("p_law")
@pytest.mark.parametrize(("fault", "status"), [
    ("raise", "failed at t = 0.200 s: controller 'p_law' raised RuntimeError at sample 5: "
              "the law broke"),
    ("shape", "failed at t = 0.200 s: controller 'p_law' returned a control of shape (1, 0), "
              "expected (n, p) = (1, 1) at sample 5"),
    ("nan", "failed at t = 0.200 s: controller 'p_law' returned a non-finite control at "
            "sample 5: u = [nan]"),
    ("diagnostic", "failed at t = 0.200 s: controller 'p_law' returned a diagnostic 'e' of "
                   "shape (1,), expected (1, 1) at sample 5"),
])
def test_a_misbehaving_controller_stops_its_run_with_a_clear_status(fault: str,
                                                                   status: str) -> None:
    tr = simulate(load("controller.fail_at=5", f"controller.fault={fault}"))
    assert tr.status == "failed" and tr.status_text == status
    assert tr.t[-1] == pytest.approx(0.2) and len(tr["control"]) == 6
    assert np.all(np.isfinite(tr["control"][:5])) and np.isnan(tr["control"][5, 0])
    assert np.all(np.isfinite(tr["measured"]))
    good = simulate(load())  # what came before the fault is what a good run logs
    np.testing.assert_array_equal(tr["control"][:5], good["control"][:5])


@pytest.mark.usefixtures("p_law")
@pytest.mark.parametrize("kind", ["p_law", "p_law_one_run"])
def test_a_fault_in_one_run_of_a_batch_leaves_the_others_as_alone(kind: str) -> None:
    variants = [load(f"controller.kind={kind}", f"plant.x0={x}", "controller.fail_at=3",
                     "controller.fail_x0=0.3") for x in (0.0, 0.3, 0.5)]
    runs = simulate_batch(variants)
    assert [tr.status for tr in runs] == ["completed", "failed", "completed"]
    assert runs[1].status_text == (f"failed at t = 0.120 s: controller '{kind}' raised "
                                   "RuntimeError at sample 3: the law broke")
    for sc, tr in zip(variants, runs, strict=True):
        np.testing.assert_array_equal(tr["control"], simulate(sc)["control"])


@pytest.mark.usefixtures("p_law")
def test_a_failed_run_is_recorded_up_to_its_fault(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from dtdc_twin import recording

    path = tmp_path / "p_law.yaml"
    path.write_text(P_LAW)
    out = tmp_path / "failed.rrd"
    assert main(["run", str(path), "--out", str(out), "--json", "--set",
                 "controller.fail_at=5"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"].startswith("failed at t = 0.200 s: controller 'p_law' raised")
    assert summary["control_peak_u"] == pytest.approx(4.0)  # |u(0)|: the finite samples
    assert summary["units"]["control_peak_u"] == "1/s"
    name = recording.entity("control")
    t, control = recording.read(out, [name])[name]
    np.testing.assert_allclose(t, np.arange(6) * 0.04, atol=1e-9)
    assert np.all(np.isfinite(control[:5])) and np.isnan(control[5]).all()
    assert "failed at t = 0.200 s" in recording.read_text(out, "/summary")


# --- from Python, and through the commands ---------------------------------------------


def test_simulate_with_a_python_object_reproduces_the_scenario_run() -> None:
    sc = scenario.load(FIG2)
    expected = simulate(sc, str(FIG2))
    mine = dtdc_twin.simulate(FIG2, controller=assemble(sc).controller)
    np.testing.assert_array_equal(mine["control"], expected["control"])
    assert mine.status_text == expected.status_text


@pytest.mark.usefixtures("p_law")
def test_simulate_with_a_one_run_object_and_its_faults() -> None:
    sc = load()
    expected = simulate(sc)  # the plug-in's batched law, built from the scenario
    context = Proportional.contexts[-1]

    def one_run(options: Options) -> ProportionalOneRun:
        return ProportionalOneRun(dataclasses.replace(context, options=options))

    tr = dtdc_twin.simulate(sc, one_run(Options(gain=4.0)))
    np.testing.assert_array_equal(tr["control"], expected["control"])
    tr = dtdc_twin.simulate(sc, one_run(Options(gain=4.0, fail_at=2)))
    assert tr.status_text == ("failed at t = 0.080 s: controller 'ProportionalOneRun' raised "
                              "RuntimeError at sample 2: the law broke")
    with pytest.raises(DtdcError, match=r"^controller object has no period, reset, step "):
        dtdc_twin.simulate(sc, object())


@pytest.mark.usefixtures("p_law")
def test_check_run_compare_and_sweep_take_a_plugin(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "p_law.yaml"
    path.write_text(P_LAW)
    assert main(["check", str(path)]) == 0
    assert capsys.readouterr().out.startswith(f"ok: {path} (p_law: p_law on first_order")
    assert main(["compare", str(path), str(FIG2), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["scenario"] for r in rows] == ["p_law", "fig2_dt_tdc_T004"]
    assert main(["check", str(path), "--set", "controller.gain=0"]) == 2
    assert capsys.readouterr().err == ("dtdc-twin: error: --set controller.gain=0: "
                                       "controller.gain: must be greater than 0\n")
    sc = scenario.load(path)
    serial = sweep(sc, {"controller.gain": [1.0, 4.0], "plant.x0": [0.0, 0.5]}, str(path))
    parallel = sweep(sc, {"controller.gain": [1.0, 4.0], "plant.x0": [0.0, 0.5]}, str(path),
                     jobs=2)  # worker processes get the plug-in with the scenario
    assert [r["status"] for r in serial] == ["completed"] * 4
    assert [r["peak_error_after_x"] for r in serial] == [r["peak_error_after_x"] for r in
                                                          parallel]


def test_an_installed_entry_point_is_loaded_by_name(monkeypatch: pytest.MonkeyPatch) -> None:
    points = importlib.metadata.EntryPoints([
        importlib.metadata.EntryPoint("p_law_ep", "tests.test_plugins:P_LAW_PLUGIN",
                                      plugins.ENTRY_POINTS),
        importlib.metadata.EntryPoint("broken", "tests.no_such_module:PLUGIN",
                                      plugins.ENTRY_POINTS),
        importlib.metadata.EntryPoint("not_one", "tests.test_plugins:Options",
                                      plugins.ENTRY_POINTS)])
    monkeypatch.setattr(plugins, "_entry_points", lambda: points)
    monkeypatch.setattr(plugins, "_loaded", {})
    assert plugins.installed() == ("broken", "not_one", "p_law_ep")
    tr = simulate(scenario.parse(P_LAW.replace("kind: p_law,", "kind: p_law_ep,"), "x"))
    assert tr.status == "completed"
    with pytest.raises(ScenarioError) as error:
        scenario.parse(P_LAW.replace("kind: p_law,", "kind: broken,"), "x.yaml")
    assert str(error.value) == ("x.yaml: controller.kind: entry point broken = "
                                "'tests.no_such_module:PLUGIN' cannot be loaded: "
                                "ModuleNotFoundError: No module named 'tests.no_such_module'")
    with pytest.raises(ScenarioError) as error:
        scenario.parse(P_LAW.replace("kind: p_law,", "kind: not_one,"), "x.yaml")
    assert str(error.value) == ("x.yaml: controller.kind: entry point not_one = "
                                "'tests.test_plugins:Options' names the class Options, not "
                                "a dtdc_twin.plugins.ControllerPlugin")


P_LAW_PLUGIN = ControllerPlugin(Proportional, Options, ("first_order",))


class ValvesClosed:
    """All valves closed, u = 0 (n, 3): what the excavator does with no controller."""

    def __init__(self, context: ControllerContext) -> None:
        self.period, self.channels = context.period, {}
        self.p = len(context.input_names)

    def reset(self, n: int) -> None:
        self.n = n

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.zeros((self.n, self.p))

    diagnostics: ClassVar = {}


def test_a_plugin_runs_the_excavator_with_its_analysis() -> None:
    plugins.register("closed", ControllerPlugin(ValvesClosed, machines=("excavator",)))
    try:
        path = SCENARIOS_DIR / "excavator" / "hold_payload.yaml"
        tr = simulate(scenario.load(path, ["controller={kind: closed}", "duration=1"]))
    finally:
        plugins.unregister("closed")
    # the arm starts in static equilibrium and closed valves hold it: within tolerance
    # from the first sample on
    assert tr.status == "converged" and tr["control"].shape == (51, 3)
    assert tr.metrics["peak_path_error"] < 1e-9  # [m]: closed valves hold the arm
