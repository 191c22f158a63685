"""The arm's δ predicted from its own slope: the README's experiment that was measured and
not kept (the payload estimate was).

`ExtrapolatingTDC` is the shipped DT-TDC with δ̂(k) = δ(k−1) + β[δ(k−1) − δ(k−1−N)]/N
instead of eq 3's δ(k−1): N = 1 is the linear extrapolation, larger N the slope over the
last N samples. Each variant runs the designed scenario (`designed_dt_tdc_0kg.yaml`, ω = 7
rad/s) at 0, 300 and 1000 kg; printed per run: status, the larger joint's peak error after
the transient [mrad] and the larger joint's peak torque [kN·m].

Run: `.venv/bin/python benchmarks/delta_prediction.py` (about ten seconds).
"""

from __future__ import annotations

import sys
from collections import deque
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dtdc_twin import scenario  # noqa: E402
from dtdc_twin.assemble import assemble, simulate, spec_of  # noqa: E402
from dtdc_twin.controllers.base import Vector  # noqa: E402
from dtdc_twin.controllers.dt_tdc import DiscreteTDC, FiniteDifferenceState  # noqa: E402
from dtdc_twin.design_report import after, peak_torque  # noqa: E402
from dtdc_twin.metrics import summarize  # noqa: E402
from dtdc_twin.paths import SCENARIOS_DIR  # noqa: E402

DESIGNED = SCENARIOS_DIR / "two_link" / "designed_dt_tdc_0kg.yaml"
VARIANTS = ((0.0, 1), (0.2, 1), (0.5, 1), (1.0, 1), (1.0, 5), (1.0, 10), (1.0, 20))


class ExtrapolatingTDC(DiscreteTDC):
    """The DT-TDC with δ̂ extrapolated by β times the slope over the last `window` samples."""

    def __init__(self, shipped: DiscreteTDC, beta: float, window: int) -> None:
        self.beta, self.window = beta, window
        super().__init__(shipped.model, shipped.reference, shipped.gain)

    def reset(self, n: int) -> None:
        super().reset(n)
        self._past: deque[Vector] = deque(maxlen=self.window + 1)

    def step(self, y: Vector, r: Vector) -> Vector:
        if not self._first:  # δ(k−1) by eq 2; eq 6 then takes δ(k−1) + β·slope
            delta = (y - self._x_prev) / self.period - self._drift_prev
            self._past.append(delta)
            if len(self._past) > self.window:
                self._drift_prev = self._drift_prev - self.beta * (delta - self._past[0]) / (
                    self.window)
        return super().step(y, r)


def main() -> None:
    for beta, window in VARIANTS:
        cells = []
        for mass in (0, 300, 1000):
            sc = scenario.load(DESIGNED, [f"plant.payload_mass={mass}"])
            shipped = assemble(sc).controller
            assert isinstance(shipped, FiniteDifferenceState)
            assert isinstance(shipped.inner, DiscreteTDC)
            law = FiniteDifferenceState(ExtrapolatingTDC(shipped.inner, beta, window))
            summary = summarize(simulate(sc, controller=law), sc.metrics, spec_of(sc))
            cells.append(f"{mass} kg {summary.status} {1e3 * after(summary.values):.2f} mrad "
                         f"{peak_torque(summary.values) / 1e3:.0f} kN·m")
        print(f"beta {beta:g}, window {window:2d}:  " + "  |  ".join(cells))


if __name__ == "__main__":
    main()
