"""Payload robustness: a scenario's controller run at several payloads (one batch), each
run's errors checked against bounds, as `dtdc-twin robustness` and `assert_robust` (one
line in a user's tests) do.

Every quantity has one unit, in its name:

- per tracked channel c of unit u (``slug(u)``: ``rad``, ``m_per_s``, ``rad_per_s``, …):
  ``peak_error_<c>_<u>`` (max |e_c| over the run), ``peak_error_after_<c>_<u>`` (for
  t ≥ ``metrics.transient``), ``rms_error_after_<c>_<u>``;
- the same without the channel, ``peak_error_<u>``…: the max over the channels of unit u;
- the machine's own metrics with their unit: ``peak_path_error_m``, …;
- each of them without its unit and with ``_ratio`` instead: its value over that of the
  0 kg run (dimensionless; ``peak_error_ratio`` is the max over the channels of each
  channel's ratio).

A bound ``NAME=LIMIT`` holds when the quantity is ≤ LIMIT at every payload;
``NAME@PAYLOAD=LIMIT`` at that payload [kg] only. Every run must also finish (neither
diverge nor fail).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dtdc_twin import machines
from dtdc_twin.assemble import assemble, simulate_batch, spec_of
from dtdc_twin.errors import ScenarioError
from dtdc_twin.scenario import Scenario, load, with_overrides
from dtdc_twin.trajectory import Trajectory

#: The payloads [kg] this project's own tests check, per machine (the default).
DEFAULT_PAYLOADS: Mapping[str, tuple[float, ...]] = {
    "two_link_arm": (0.0, 100.0, 300.0, 600.0, 1000.0), "excavator": (0.0, 0.1, 0.2)}
_QUANTITIES = ("peak_error", "peak_error_after", "rms_error_after")


@dataclass(frozen=True)
class Bound:
    """quantity `name` ≤ `limit` at every payload, or at `payload` [kg] only."""

    name: str
    limit: float
    payload: float | None = None

    @property
    def label(self) -> str:
        return self.name if self.payload is None else f"{self.name}@{self.payload:g}"


@dataclass(frozen=True)
class Verdict:
    """A bound's worst value over its payloads and where it is; `held` if ≤ the limit."""

    bound: Bound
    worst: float
    at: float
    held: bool


@dataclass(frozen=True)
class Robustness:
    """The runs at each payload and the bounds' verdicts.

    Attributes:
      title: the scenario, its controller and machine.
      payloads: the payload masses [kg], in run order.
      statuses: each run's status.
      values: per payload, quantity name → value.
      units: quantity name → its unit (``1`` for ratios).
      verdicts: one per bound, in the order given.
      shown: the quantities of the table (the bounded ones, else the peak errors after
        the transient per channel).
    """

    title: str
    payloads: tuple[float, ...]
    statuses: tuple[str, ...]
    values: tuple[Mapping[str, float], ...]
    units: Mapping[str, str]
    verdicts: tuple[Verdict, ...]
    shown: tuple[str, ...] = field(default=())

    @property
    def finished(self) -> bool:
        """Every run neither diverged nor failed."""
        return not any(s.startswith(("diverged", "failed")) for s in self.statuses)

    @property
    def passed(self) -> bool:
        return self.finished and all(v.held for v in self.verdicts)

    def table(self) -> str:
        """The runs, one line per payload, then the bounds and the verdict."""
        head = ["payload [kg]", *(f"{q} [{self.units[q]}]" for q in self.shown), "status"]
        rows = [[f"{m:g}", *(_fmt(v.get(q, math.nan)) for q in self.shown), s]
                for m, v, s in zip(self.payloads, self.values, self.statuses, strict=True)]
        lines = [self.title, *_columns(head, rows)]
        if self.verdicts:
            lines += ["", *_columns(
                ["bound", "limit", "worst", "at [kg]", "result"],
                [[v.bound.label, _fmt(v.bound.limit) + _unit(self.units[v.bound.name]),
                  _fmt(v.worst), f"{v.at:g}", "ok" if v.held else "EXCEEDED"]
                 for v in self.verdicts])]
        exceeded = sum(not v.held for v in self.verdicts)
        unfinished = sum(s.startswith(("diverged", "failed")) for s in self.statuses)
        lines.append("")
        if self.passed:
            lines.append(f"robustness: ok, {len(self.verdicts)} bounds held at "
                         f"{len(self.payloads)} payloads")
        else:
            lines.append("robustness: FAILED, " + ", ".join(
                part for part in (f"{exceeded} of {len(self.verdicts)} bounds exceeded"
                                  if exceeded else "",
                                  f"{unfinished} runs did not finish" if unfinished else "")
                if part))
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {"title": self.title, "passed": self.passed, "units": dict(self.units),
                "runs": [{"payload": m, "status": s, **v} for m, s, v in
                         zip(self.payloads, self.statuses, self.values, strict=True)],
                "bounds": [{"bound": v.bound.label, "limit": v.bound.limit,
                            "worst": v.worst, "at": v.at, "held": v.held}
                           for v in self.verdicts]}


def parse_bounds(items: Sequence[str]) -> list[Bound]:
    """``NAME=LIMIT`` or ``NAME@PAYLOAD=LIMIT`` strings → bounds (the names are checked
    against the machine's quantities by `check`)."""
    out = []
    for item in items:
        key, sep, text = item.partition("=")
        name, at, payload = key.strip().partition("@")
        try:
            limit = float(text)
            mass = float(payload) if at else None
        except ValueError:
            limit, mass = math.nan, None
        if not sep or not name or not math.isfinite(limit) or limit < 0 or (
                at and (mass is None or not math.isfinite(mass))):
            raise ScenarioError(f"--bound {item}", "", "expected NAME=LIMIT or "
                                "NAME@PAYLOAD=LIMIT, LIMIT a number >= 0, PAYLOAD in kg")
        out.append(Bound(name, limit, mass))
    return out


def parse_payloads(text: str) -> tuple[float, ...]:
    """``0,100,300`` → payload masses [kg]."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) and v >= 0 for v in values) or \
            len(set(values)) < len(values):
        raise ScenarioError(f"--payloads {text}", "", "expected distinct masses [kg] >= 0 "
                            "separated by commas, e.g. 0,100,300")
    return values


def check(scenario: Scenario, source: str, payloads: Sequence[float] | None = None,
          bounds: Sequence[Bound] = ()) -> Robustness:
    """Run `scenario` at each payload [kg] (default: `DEFAULT_PAYLOADS` of its machine) in
    one batch and check the bounds; bad input raises `ScenarioError` before any run."""
    machine = scenario.plant.kind
    if "payload_mass" not in type(scenario.plant).model_fields:
        having = [k for k in machines.kinds() if _has_payload(k)]
        raise ScenarioError(source, "plant.kind", f"robustness varies plant.payload_mass, "
                            f"which {machine} has not (allowed: {', '.join(having)})")
    masses = tuple(payloads) if payloads is not None else DEFAULT_PAYLOADS.get(machine, ())
    if not masses:
        raise ScenarioError("--payloads", "", "give the payloads to run")
    variants = []
    for mass in masses:
        try:
            variants.append(with_overrides(scenario, [f"plant.payload_mass={mass:g}"], source))
        except ScenarioError as exc:
            raise ScenarioError("--payloads", exc.key, exc.message) from None
    plant = assemble(variants[0], source).plant  # every error before any run
    spec, tracked = spec_of(scenario), plant.tracked_names
    quantities = _quantities(tracked, spec.units.channels(), spec.metric_units)
    units = _units(quantities)
    for bound in bounds:
        if bound.name not in units:
            raise ScenarioError(f"--bound {bound.label}={bound.limit:g}", "", f"unknown "
                                f"bound {bound.name!r} (allowed: {', '.join(units)})")
        if bound.name.endswith("_ratio") and 0.0 not in masses:
            raise ScenarioError(f"--bound {bound.label}={bound.limit:g}", "", "a ratio to "
                                "the 0 kg run needs 0 among --payloads")
        if bound.payload is not None and bound.payload not in masses:
            raise ScenarioError(f"--bound {bound.label}={bound.limit:g}", "", f"{bound.payload:g}"
                                f" kg is not among --payloads ({', '.join(map(_kg, masses))})")
    trajectories = simulate_batch(variants, [source] * len(variants))
    values = [_values(tr, tracked, quantities, scenario.metrics.transient)
              for tr in trajectories]
    if 0.0 in masses:
        base = dict(values[masses.index(0.0)])
        for v in values:
            v.update(_ratios(v, base, tracked, quantities))
    verdicts = tuple(_verdict(b, masses, values) for b in bounds)
    shown = tuple(dict.fromkeys(b.name for b in bounds)) or tuple(
        f"peak_error_after_{c}{_suffix(spec.units.tracked.get(c, '1'))}" for c in tracked)
    return Robustness(
        title=f"robustness of {scenario.name}: {scenario.controller.kind} on {machine}, "
              f"T = {scenario.period:g} s, errors after t = {scenario.metrics.transient:g} s",
        payloads=masses, statuses=tuple(tr.status_text for tr in trajectories),
        values=tuple(values), units=units, verdicts=verdicts, shown=shown)


def assert_robust(scenario: str | Path, bounds: Mapping[str, float],
                  payloads: Sequence[float] | None = None,
                  overrides: Sequence[str] = ()) -> Robustness:
    """`check` a scenario file, for a test: raises AssertionError with the table unless
    every run finishes and every bound holds, e.g.
    ``assert_robust("my_law.yaml", {"peak_error_rad": 0.08, "peak_error_ratio@300": 3.5})``.
    """
    loaded = load(scenario, list(overrides))
    result = check(loaded, str(scenario), payloads,
                   parse_bounds([f"{k}={v}" for k, v in bounds.items()]))
    if not result.passed:
        raise AssertionError("\n" + result.table())
    return result


def slug(unit: str) -> str:
    """A unit as a name part: ``m/s`` → ``m_per_s``, ``N·m`` → ``N_m``, ``1`` → ``""``."""
    if unit in ("", "1"):
        return ""
    return unit.replace("/", "_per_").replace("·", "_").replace("²", "2").replace(" ", "_")


def _suffix(unit: str) -> str:
    return f"_{slug(unit)}" if slug(unit) else ""


def _quantities(tracked: Sequence[str], units: Mapping[str, str],
                metric_units: Mapping[str, str]) -> dict[str, tuple[str, str | None]]:
    """Every quantity with a unit: name → (unit, the name of its ratio, None for the
    max over the channels of a unit, whose ratio is the max of the channels' ratios)."""
    out: dict[str, tuple[str, str | None]] = {}
    for q in _QUANTITIES:
        for c in tracked:
            out[f"{q}_{c}{_suffix(units.get(c, '1'))}"] = (units.get(c, "1"), f"{q}_{c}_ratio")
        for u in dict.fromkeys(units.get(c, "1") for c in tracked):
            out[f"{q}{_suffix(u)}"] = (u, None)
    for name, unit in metric_units.items():
        out[f"{name}{_suffix(unit)}"] = (unit, f"{name}_ratio")
    return out


def _units(quantities: Mapping[str, tuple[str, str | None]]) -> dict[str, str]:
    """Every bound name → its unit: the quantities, then their ratios (``1``)."""
    out = {name: unit for name, (unit, _) in quantities.items()}
    out.update({f"{q}_ratio": "1" for q in _QUANTITIES})
    out.update({ratio: "1" for _, ratio in quantities.values() if ratio})
    return out


def _values(trajectory: Trajectory, tracked: Sequence[str],
            quantities: Mapping[str, tuple[str, str | None]], transient: float
            ) -> dict[str, float]:
    """A run's quantities (without the ratios)."""
    t, e = trajectory.t, np.abs(trajectory["error"])
    after = e[t >= transient - 1e-12]
    if after.size == 0:
        after = e[-1:]
    per = {"peak_error": e.max(axis=0), "peak_error_after": after.max(axis=0),
           "rms_error_after": np.sqrt(np.mean(after**2, axis=0))}
    out: dict[str, float] = {}
    for q, values in per.items():
        by_unit: dict[str, list[float]] = {}
        for c, v in zip(tracked, values.tolist(), strict=True):
            name = next(n for n, (_, r) in quantities.items() if r == f"{q}_{c}_ratio")
            out[name] = v
            by_unit.setdefault(quantities[name][0], []).append(v)
        for u, vs in by_unit.items():
            out[f"{q}{_suffix(u)}"] = max(vs)
    for name, (_, ratio) in quantities.items():
        if name not in out and ratio:
            out[name] = float(trajectory.metrics.get(ratio.removesuffix("_ratio"), math.nan))
    return out


def _ratios(values: Mapping[str, float], base: Mapping[str, float], tracked: Sequence[str],
            quantities: Mapping[str, tuple[str, str | None]]) -> dict[str, float]:
    """Each quantity over the 0 kg run's (the groups: the max over their channels)."""
    out = {ratio: _ratio(values[name], base[name])
           for name, (_, ratio) in quantities.items() if ratio}
    for q in _QUANTITIES:
        out[f"{q}_ratio"] = max(out[f"{q}_{c}_ratio"] for c in tracked)
    return out


def _ratio(value: float, base: float) -> float:
    if base > 0:
        return value / base
    return 1.0 if value == base else math.inf


def _verdict(bound: Bound, masses: Sequence[float], values: Sequence[Mapping[str, float]]
             ) -> Verdict:
    pairs = [(v.get(bound.name, math.nan), m) for m, v in zip(masses, values, strict=True)
             if bound.payload is None or m == bound.payload]
    worst, at = max(pairs, key=lambda p: math.inf if math.isnan(p[0]) else p[0])
    return Verdict(bound, worst, at, bool(worst <= bound.limit))


def _has_payload(machine: str) -> bool:
    spec = machines.find(machine)
    field = spec.scenario.model_fields.get("plant") if spec else None
    annotation = getattr(field, "annotation", None)
    return isinstance(annotation, type) and "payload_mass" in getattr(
        annotation, "model_fields", {})


def _unit(unit: str) -> str:
    return "" if unit == "1" else f" {unit}"


def _kg(mass: float) -> str:
    return f"{mass:g}"


def _fmt(value: float) -> str:
    return f"{value:.4g}"


def _columns(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))
    return [line.rstrip(), "-" * len(line.rstrip()), *(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows)]
