"""The recovery table of the README's calibration section, measured on the tests' logs.

Builds the logs of `tests/test_calibration_excavator.py` and `tests/test_calibration_arm.py`
(the same experiments, hidden parameters, sensor noise and seeds), calibrates the twin on
each as the tests do, and prints per parameter the true, initial and fitted values, the
error, the 95 % interval and whether it holds the true value, then the hold-out RMS
residuals before and after. ``--figure`` also writes the report figure of the noisy
excavator fit; ``--seeds N`` repeats the noisy fits over N noise seeds and counts how many
true values fall inside their 95 % intervals.

Run: `.venv/bin/python benchmarks/calibration.py [--figure docs/figures/calibration.png]
[--seeds 8]`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dtdc_twin import scenario  # noqa: E402
from dtdc_twin.calibration import excitation, fit, report  # noqa: E402
from dtdc_twin.calibration.replay import machine_for  # noqa: E402
from tests import test_calibration_arm as arm  # noqa: E402
from tests import test_calibration_excavator as exc  # noqa: E402

Case = Callable[[int], tuple[fit.Calibration, dict[str, float]]]


def excavator_cases() -> dict[str, Case]:
    base = scenario.load(exc.BASE)
    assert isinstance(base, exc.ExcavatorScenario)
    designs = {"steps": excitation.design(base, str(exc.BASE), "steps", [0.0], levels=3,
                                          hold=0.3),
               "prbs": excitation.design(base, str(exc.BASE), "prbs", [0.0], duration=4.0,
                                         seed=1)}
    machine = machine_for(base, str(exc.BASE))

    def case(truth: dict[str, float], noise: list[str], seeds: tuple[int, int]) -> Case:
        def run(shift: int) -> tuple[fit.Calibration, dict[str, float]]:
            extra = [[*noise, f"seed={s + shift}"] if noise else [] for s in seeds]
            fitted = exc.machine_log(base, designs["steps"], truth, extra[0], "steps")
            held = exc.machine_log(base, designs["prbs"], truth, extra[1], "prbs")
            return fit.calibrate(machine, base, str(exc.BASE), [fitted], [held],
                                 exc.KEYS), truth
        return run

    return {"excavator, noise-free": case(exc.SLOW, [], (0, 0)),
            "excavator, stroke sensor": case(exc.FAST, exc.NOISE, (2, 3))}


def arm_cases() -> dict[str, Case]:
    base = scenario.load(arm.EXPERIMENT, ["duration=5"])
    machine = machine_for(base, str(arm.EXPERIMENT))

    def case(truth: dict[str, float], noise: list[str], seeds: tuple[int, int]) -> Case:
        def run(shift: int) -> tuple[fit.Calibration, dict[str, float]]:
            extra = [[*noise, f"seed={s + shift}"] if noise else [] for s in seeds]
            fitted = arm.machine_log(arm.EXPERIMENT, truth, ["duration=5", *extra[0]], "sines")
            held = arm.machine_log(arm.STEPS, truth, ["duration=4", *extra[1]], "steps")
            return fit.calibrate(machine, base, str(arm.EXPERIMENT), [fitted], [held],
                                 arm.KEYS), truth
        return run

    return {"arm, noise-free": case(arm.HEAVY, [], (0, 0)),
            "arm, encoders": case(arm.WORN, arm.NOISE, (1, 2))}


def rows(name: str, result: fit.Calibration, truth: dict[str, float]) -> list[str]:
    """Table rows; on a noise-free log the interval only measures the replay's rounding
    (s² ≈ 0), so whether it holds the true value is not asked."""
    out = []
    for e in result.estimates:
        p, true = e.parameter, truth[e.parameter.label]
        assert e.fitted is not None and e.interval is not None
        error = 100 * (e.fitted - true) / true
        inside = "n/a" if "noise-free" in name else (
            "yes" if abs(e.fitted - true) <= e.interval else "**no**")
        out.append(f"| {name} | {p.label.removeprefix('plant.')} | {p.unit} | {true:.5g} | "
                   f"{p.initial:.5g} | {e.fitted:.6g} | {error:+.3f} % | ± {e.interval:.3g} | "
                   f"{inside} |")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", type=Path, help="write the noisy excavator fit's report")
    parser.add_argument("--seeds", type=int, default=0,
                        help="coverage of the 95 %% intervals over this many noise seeds")
    args = parser.parse_args()
    cases = {**excavator_cases(), **arm_cases()}
    table = ["| log | parameter | unit | true | initial | fitted | error | 95 % interval | "
             "true inside |", "|---|---|---|---|---|---|---|---|---|"]
    residuals = ["| log | unit | fit before | fit after | hold-out before | hold-out after | "
                 "hold-out ratio | wall time [s] |", "|---|---|---|---|---|---|---|---|"]
    for name, case in cases.items():
        start = time.perf_counter()
        result, truth = case(0)
        wall = time.perf_counter() - start
        table += rows(name, result, truth)
        h = result.holdout
        assert h is not None
        residuals.append(
            f"| {name} | {result.output_unit} | {result.fit.total_before:.4g} | "
            f"{result.fit.total_after:.3g} | {h.total_before:.4g} | {h.total_after:.3g} | "
            f"{h.total_before / h.total_after:.3g}× | {wall:.1f} |")
        if args.figure is not None and name == "excavator, stroke sensor":
            report.plot(result, args.figure, "excavator twin fitted to a steps log (stroke "
                        "sensor noise), held out on a prbs log")
    print("\n".join(table), "", "\n".join(residuals), sep="\n")
    for name in ("excavator, stroke sensor", "arm, encoders"):
        if args.seeds:
            inside = total = 0
            for shift in range(1, args.seeds + 1):
                result, truth = cases[name](10 * shift)
                for e in result.estimates:
                    assert e.fitted is not None and e.interval is not None
                    inside += abs(e.fitted - truth[e.parameter.label]) <= e.interval
                    total += 1
            print(f"\n{name}: {inside} of {total} true values inside their 95 % intervals "
                  f"over {args.seeds} other noise seeds")


if __name__ == "__main__":
    main()
