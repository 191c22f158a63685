"""Bounded nonlinear least squares of the twin on logs, with `mujoco.sysid`.

The unknowns are the fitted parameters θ, each in units of its scale, and per replayed
segment its initial state z_j (`dtdc_twin.calibration.replay`). `mujoco.sysid` holds them
(`Parameter`/`ParameterDict` with bounds; a parameter that is not fitted is a frozen one),
minimises Σ r² with its ``mujoco`` optimizer (`mujoco.minimize.least_squares`: Levenberg–
Marquardt with box bounds) and gives the 95 % intervals from the Jacobian at the optimum
(`calculate_intervals`: t-quantile × √(s² (JᵀJ)⁻¹ᵢᵢ), s² from the residuals, infinite along a
null direction). sysid's rollout machinery (`build_residual_fn` and its ``custom_rollout``
hook) is not used: it compiles one MjModel per parameter set from an MjSpec and resamples
the logged controls onto the physics step, while the twin's parameters live outside the
MjModel (the hydraulic truth model; per-simulation fields of a `mujoco.batch`) and its
commands are held per control period; the residual here replays the logs through the plant
itself.

The Jacobian is a forward difference, one batch per evaluation: one column per free θ_i
(all segments) and one column per state component, perturbing that component of every
segment at once (a segment's residuals depend on its own state only), so its cost does not
grow with the number of segments' states. The unperturbed residual is the optimizer's.

Identifiability, before the fit, at the initial values (states fitted): a θ_i whose column
is zero is not excited by the logs; then, with the sensor noise σ_n given, while the worst
predicted standard deviation σ_n √((JᵀJ)⁻¹ᵢᵢ) exceeds `Options.max_sigma` of its scale,
that parameter is not identifiable (near-zero sensitivity, or collinear with another); after
the fit, one whose 95 % interval is infinite or wider than `Options.max_interval` of its
scale is not identifiable either and the fit is repeated without it. A parameter that is not
identifiable keeps its initial value in the calibrated scenario and gets no fitted value.
"""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dtdc_twin.calibration import parameters as fit_parameters
from dtdc_twin.calibration.logs import MachineLog
from dtdc_twin.calibration.parameters import FitParameter
from dtdc_twin.calibration.replay import Machine, Prediction, Replay, Values, Vector
from dtdc_twin.config import ScenarioBase
from dtdc_twin.errors import ScenarioError

#: A parameter whose Jacobian column is below this fraction of the largest column is not
#: excited: its effect is the replay's numerical noise (the circuit's Newton tolerance is
#: 1e-10 of the pump flow).
NOT_EXCITED = 1e-8


@dataclass(frozen=True)
class Options:
    """Settings of a calibration.

    Attributes:
      noise: the measurement noise σ_n assumed when judging identifiability [output unit:
        mm, mrad].
      pressure_weight: weight of the pressure residual [output unit per bar]; 0: ignore
        logged pressures.
      max_iterations: of the optimizer.
      step: finite-difference step, in units of each unknown's scale.
      max_sigma: largest predicted σ of a parameter, relative to its scale, before the fit.
      max_interval: largest 95 % half-width, relative to its scale, after the fit.
    """

    noise: float = 0.05
    pressure_weight: float = 0.0
    max_iterations: int = 40
    step: float = 1e-5
    max_sigma: float = 0.1
    max_interval: float = 0.5


@dataclass(frozen=True)
class Estimate:
    """The result for one parameter.

    Attributes:
      parameter: what was fitted.
      fitted: the fitted value [unit], None if it is not identifiable.
      interval: the 95 % half-width [unit], None if it is not identifiable.
      sensitivity: RMS change of the residuals for a 1 % change of its scale, at the
        initial values [output unit].
      note: why it is not identifiable, ``at bound`` when the fit ends on a bound, or "".
    """

    parameter: FitParameter
    fitted: float | None
    interval: float | None
    sensitivity: float
    note: str = ""


@dataclass(frozen=True)
class Residuals:
    """RMS residuals of a set of logs before (initial values) and after (fitted): per log,
    output [output unit] and pressure [bar] (NaN where not logged), and over all the logs.
    Replays start from the first-guess initial states of the segments (measured), except
    the fitted logs after the fit, whose states were fitted with the parameters."""

    sources: list[str]
    before: list[float]
    after: list[float]
    pressure_before: list[float]
    pressure_after: list[float]
    total_before: float
    total_after: float


@dataclass(frozen=True)
class Trace:
    """One log with the twin's replay of it before and after: t [s] (N,), measured,
    before, after (N, ny) [SI]."""

    source: str
    t: Vector
    measured: Vector
    before: Vector
    after: Vector


@dataclass(frozen=True)
class Calibration:
    """Everything a calibration found.

    Attributes:
      machine: the plant kind; output_unit: the residuals' unit, output_factor: from the
        measurements' SI unit to it.
      estimates: per parameter, in --fit order.
      correlation: correlation matrix of the fitted parameters, (f, f), labels in
        `correlated`.
      fit, holdout: the residuals of the fitted logs and of the hold-out logs (None if
        none).
      channels: the measured channels' names.
      traces: the fitted logs' replays, then the hold-out ones'.
      fitted: the key values to write into the calibrated scenario (the identifiable
        parameters only).
      iterations: of the optimizer (all fits); wall_time [s].
    """

    machine: str
    output_unit: str
    output_factor: float
    channels: tuple[str, ...]
    estimates: list[Estimate]
    correlation: Vector
    correlated: list[str]
    fit: Residuals
    holdout: Residuals | None
    traces: list[Trace]
    fitted: Values
    iterations: int
    wall_time: float
    messages: list[str] = field(default_factory=list)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """sysid's warnings (absl logging) off during a fit: the table says what matters."""
    from absl import logging

    level = logging.get_verbosity()
    logging.set_verbosity(logging.ERROR)
    try:
        yield
    finally:
        logging.set_verbosity(level)


class Problem:
    """The least-squares problem of one `Replay`: θ (scaled) and the segments' states."""

    def __init__(self, replay: Replay, params: Sequence[FitParameter],
                 initial: dict[str, float | tuple[float, ...]], step: float) -> None:
        self.replay, self.params, self.initial, self.step = replay, list(params), initial, step
        self.scale = np.array([p.scale for p in params])
        self.state_scale = replay.machine.state_scale
        self.k = len(params)
        self.m = self.state_scale.size
        self.rows = replay.rows()

    def parameter_dict(self, theta: Vector, states: Vector, free: Sequence[bool],
                       states_free: bool) -> Any:
        """A `mujoco.sysid.ParameterDict`: θ scaled (frozen where not free), then one
        state per segment."""
        from mujoco import sysid

        pd = sysid.ParameterDict()
        for p, value, f in zip(self.params, theta, free, strict=True):
            pd.add(sysid.Parameter(p.label, value, p.low / p.scale, p.high / p.scale,
                                   frozen=not f))
        lo, hi = self.replay.state_low, self.replay.state_high
        for j in range(len(self.replay.segments)):
            pd.add(sysid.Parameter(f"segment {j}", states[j] / self.state_scale,
                                   lo[j] / self.state_scale, hi[j] / self.state_scale,
                                   frozen=not states_free))
        return pd

    def split(self, full: Vector) -> tuple[Vector, Vector]:
        """θ scaled (k,) and the states (n_segments, m) [SI] of a full vector."""
        return full[:self.k], full[self.k:].reshape(-1, self.m) * self.state_scale

    def evaluate(self, fulls: Sequence[Vector]) -> list[list[Prediction]]:
        """The predictions at each full vector, one batch."""
        values, payloads, states = [], [], []
        for full in fulls:
            theta, z = self.split(full)
            v = self.values(theta)
            values.append(v)
            payload = float(v.get("plant.payload_mass",
                                  self.initial.get("plant.payload_mass", 0.0)))  # type: ignore[arg-type]
            payloads.append(np.array([payload if log.payload is None else log.payload
                                      for log in self.replay.logs]))
            states.append(z)
        return self.replay.simulate(values, payloads, states)

    def values(self, theta: Vector) -> Values:
        return fit_parameters.values(self.params, theta * self.scale, self.initial)

    def functions(self, pd: Any, free: Sequence[bool], states_free: bool,
                  ) -> tuple[Callable[..., Any], Callable[[Vector, Vector], Vector]]:
        """The residual function (x, params) → ([r], predictions, None) for
        `sysid.optimize`, and the Jacobian (x, r) → J for its optimizer."""
        from mujoco import sysid

        assert isinstance(pd, sysid.ParameterDict)
        full_high = np.concatenate([p.max_value.ravel() for p in pd.values()])
        template = pd.copy()
        free_theta = [i for i in range(self.k) if free[i]]
        n_seg = len(self.replay.segments)

        def to_full(x: Vector) -> Vector:
            template.update_from_vector(x)
            return template.as_vector(include_frozen=True)

        def residual(x: Vector, params: Any) -> tuple[list[Vector], Any, None]:
            columns = np.asarray(x, dtype=float).reshape(np.shape(x)[0], -1)
            predictions = self.evaluate([to_full(columns[:, c])
                                         for c in range(columns.shape[1])])
            r = np.stack([self.replay.residuals(p) for p in predictions], axis=1)
            return [r if np.ndim(x) == 2 else r[:, 0]], predictions, None

        def jacobian(x: Vector, r: Vector) -> Vector:
            full = to_full(np.asarray(x, dtype=float).reshape(-1))
            points: list[Vector] = []
            steps: list[Any] = []
            for i in free_theta:
                h = self.step if full[i] + self.step <= full_high[i] else -self.step
                point = full.copy()
                point[i] += h
                points.append(point)
                steps.append(h)
            if states_free:
                for c in range(self.m):
                    idx = self.k + np.arange(n_seg) * self.m + c
                    hs = np.where(full[idx] + self.step <= full_high[idx], self.step,
                                  -self.step)
                    point = full.copy()
                    point[idx] += hs
                    points.append(point)
                    steps.append(hs)
            r0 = np.asarray(r, dtype=float).reshape(-1)
            perturbed = [self.replay.residuals(p) for p in self.evaluate(points)]
            n_free = len(free_theta) + (n_seg * self.m if states_free else 0)
            J = np.zeros((r0.size, n_free))
            for col in range(len(free_theta)):
                J[:, col] = (perturbed[col] - r0) / steps[col]
            if states_free:
                base = len(free_theta)
                for c in range(self.m):
                    dr, h = perturbed[base + c] - r0, steps[base + c]
                    for j, rows in enumerate(self.rows):
                        J[rows, base + j * self.m + c] = dr[rows] / h[j]
            return J

        return residual, jacobian

    def solve(self, theta: Vector, states: Vector, free: Sequence[bool], states_free: bool,
              max_iterations: int) -> tuple[Vector, Vector, Vector, Vector, list[Prediction],
                                            int]:
        """Minimise over the free unknowns from (θ, states). Returns θ (scaled), states,
        the residual and the Jacobian at the end (free columns), the predictions there and
        the iterations."""
        from mujoco import sysid

        pd = self.parameter_dict(theta, states, free, states_free)
        residual, jacobian = self.functions(pd, free, states_free)
        with _quiet():
            opt, result = sysid.optimize(pd, residual, optimizer="mujoco", verbose=False,
                                         jacobian=jacobian, max_iters=max_iterations, x_scale="jac",
                                         mu_factor=10.0, mu_min=1e-3, mu_max=1e4,
                                         output=io.StringIO())
        full = opt.as_vector(include_frozen=True)
        r, predictions, _ = residual(opt.as_vector(), opt)
        iterations = max(0, len(result.extras.get("objective", [])) - 1)
        theta_out, states_out = self.split(full)
        J = result.jac if result.jac is not None else jacobian(opt.as_vector()[:, None],
                                                                r[0][:, None])
        return theta_out, states_out, r[0], np.asarray(J), predictions[0], iterations

    def predict(self, thetas: Sequence[Vector], states: Vector) -> list[list[Prediction]]:
        """The predictions for each θ (scaled) from the same states (n_segments, m), one
        batch."""
        return self.evaluate([np.concatenate([t, (states / self.state_scale).reshape(-1)])
                              for t in thetas])


def inverse_diagonal(J: Vector) -> Vector:
    """diag((JᵀJ)⁻¹), infinite along the null directions of J (as `calculate_intervals`)."""
    H = J.T @ J
    lam, V = np.linalg.eigh(H)
    lam_max = max(float(lam.max()), 1e-300)
    out = np.zeros(H.shape[0])
    for j in range(H.shape[0]):
        v = V[j] / max(np.abs(V[j]).max(), 1e-300)
        for i, value in enumerate(lam):
            if abs(v[i]) < 1e-8:
                continue
            out[j] += np.inf if value / lam_max < 1e-15 else V[j, i] ** 2 / value
    return out


def screen(J: Vector, k_free: Sequence[int], labels: Sequence[str], noise: float,
           max_sigma: float, unit: str) -> dict[int, str]:
    """The parameters (indices into θ) that the logs cannot determine, with the reason:
    J's first len(k_free) columns are θ_i for i in k_free (scaled), the rest the states."""
    flagged: dict[int, str] = {}
    columns = list(range(len(k_free)))
    norms = np.linalg.norm(J, axis=0)
    scale = max(float(norms.max()), 1e-300)
    for col in list(columns):
        if norms[col] <= NOT_EXCITED * scale:
            flagged[k_free[col]] = (f"not excited: the residuals change by "
                                    f"{_rms(J[:, col]):.2g} {unit} RMS for +1 % of it "
                                    "(the replay's numerical noise)")
            columns.remove(col)
    states = list(range(len(k_free), J.shape[1]))
    while columns:
        sub = J[:, columns + states]
        sigma = noise * np.sqrt(inverse_diagonal(sub)[:len(columns)])
        worst = int(np.argmax(sigma))
        if sigma[worst] <= max_sigma:
            break
        col = columns[worst]
        partner = _most_correlated(sub, worst, [labels[k_free[c]] for c in columns])
        flagged[k_free[col]] = (f"not identifiable: predicted σ {_percent(sigma[worst])} of "
                                f"its scale at a noise of {noise:g} {unit}{partner}")
        columns.remove(col)
    return flagged


def _rms(column: Vector) -> float:
    return float(0.01 * np.sqrt(np.mean(column * column)))


def _percent(x: float) -> str:
    return "∞" if not np.isfinite(x) else f"{100 * x:.3g} %"


def _most_correlated(J: Vector, col: int, labels: Sequence[str]) -> str:
    """', correlated with X (ρ = …)' for the θ column most correlated with column col."""
    if len(labels) < 2:
        return ""
    cov = np.linalg.pinv(J.T @ J)
    d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    rho = cov[col, :len(labels)] / (d[col] * d[:len(labels)])
    rho[col] = 0.0
    other = int(np.argmax(np.abs(rho)))
    if abs(rho[other]) < 0.9:
        return ""
    return f", correlated with {labels[other]} (ρ = {rho[other]:+.3f})"


def _sensitivity(J: Vector) -> Vector:
    """RMS residual change per 1 % of each column's scale [output unit]."""
    return 0.01 * np.sqrt(np.mean(J * J, axis=0))


def _totals(replay: Replay, predictions: Sequence[Prediction]) -> float:
    factor = replay.machine.output_factor
    total, count = 0.0, 0
    for s, p in zip(replay.segments, predictions, strict=True):
        r = (p.y - replay.logs[s.log].y[s.start:s.stop]) * factor
        total += float(np.sum(r * r))
        count += r.size
    return float(np.sqrt(total / count))


def calibrate(machine: Machine, base: ScenarioBase, source: str, logs: Sequence[MachineLog],
              holdout: Sequence[MachineLog], keys: Sequence[str],
              options: Options = Options()) -> Calibration:
    """Fit the twin of `base` to `logs` on the parameters named by `keys`; validate on the
    `holdout` logs. See the module docstring."""
    from mujoco import sysid

    start = time.perf_counter()
    initial = machine.values(base, source)
    params = fit_parameters.parse(keys, machine.keys, initial, machine.kind)
    labels = [p.label for p in params]
    if "plant.payload_mass" in labels and all(log.payload is not None for log in logs):
        raise ScenarioError("--fit", "plant.payload_mass", "every log gives its payload "
                            "(column payload): there is none to fit")
    replay = Replay(machine, base, source, logs, options.pressure_weight)
    problem = Problem(replay, params, initial, options.step)
    theta0 = np.array([p.initial / p.scale for p in params])
    k = len(params)
    iterations = 0

    # What the logs can determine, at the initial values and the first-guess states.
    states0 = replay.state0
    before = problem.predict([theta0], states0)[0]
    _, jac_fn = problem.functions(problem.parameter_dict(theta0, states0, [True] * k, True),
                                  [True] * k, True)
    r0 = replay.residuals(before)
    full0 = np.concatenate([theta0, (states0 / problem.state_scale).reshape(-1)])
    J0 = jac_fn(full0[:, None], r0[:, None])
    sensitivity = _sensitivity(J0[:, :k])
    flagged = screen(J0, list(range(k)), labels, options.noise, options.max_sigma,
                     machine.output_unit)

    theta, predictions = theta0.copy(), before
    intervals = np.full(k, np.nan)
    correlation = np.zeros((0, 0))
    for _ in range(k):  # each pass that does not end it flags one more parameter
        free = [i not in flagged for i in range(k)]
        if not any(free):
            break
        theta, _states, r, J, predictions, n = problem.solve(
            theta0, states0, free, True, options.max_iterations)
        iterations += n
        sigma, half = sysid.calculate_intervals([r], J)
        free_idx = [i for i in range(k) if free[i]]
        wide = [i for col, i in enumerate(free_idx)
                if not np.isfinite(half[col]) or half[col] > options.max_interval]
        for col, i in enumerate(free_idx):
            intervals[i] = half[col]
        if not wide:
            d = np.sqrt(np.maximum(np.diag(sigma)[:len(free_idx)], 1e-300))
            correlation = sigma[:len(free_idx), :len(free_idx)] / np.outer(d, d)
            break
        for i in wide:
            flagged[i] = (f"not identifiable: 95 % interval ±{_percent(intervals[i])} of its "
                          "scale after the fit")
    free = [i not in flagged for i in range(k)]
    theta = np.where(free, theta, theta0)

    estimates = []
    for i, p in enumerate(params):
        if i in flagged:
            estimates.append(Estimate(p, None, None, float(sensitivity[i]), flagged[i]))
            continue
        value = float(theta[i] * p.scale)
        at_bound = min(value - p.low, p.high - value) <= 1e-6 * p.scale
        estimates.append(Estimate(p, value, float(intervals[i] * p.scale),
                                  float(sensitivity[i]), "at bound" if at_bound else ""))
    fitted = problem.values(theta)
    fitted = {key: v for key, v in fitted.items()
              if any(e.fitted is not None and e.parameter.key == key for e in estimates)}

    fit_residuals = _residuals(replay, before, predictions)
    traces = _traces(replay, before, predictions)
    holdout_residuals = None
    if holdout:
        h_replay = Replay(machine, base, source, holdout, options.pressure_weight)
        h_problem = Problem(h_replay, params, initial, options.step)
        h_before, h_after = h_problem.predict([theta0, theta], h_replay.state0)
        holdout_residuals = _residuals(h_replay, h_before, h_after)
        traces += _traces(h_replay, h_before, h_after)
    return Calibration(
        machine=machine.kind, output_unit=machine.output_unit,
        output_factor=machine.output_factor,
        channels=tuple(c.name for c in machine.schema(base).outputs), estimates=estimates,
        correlation=correlation, correlated=[labels[i] for i in range(k) if free[i]],
        fit=fit_residuals, holdout=holdout_residuals, traces=traces, fitted=fitted,
        iterations=iterations, wall_time=time.perf_counter() - start)


def _residuals(replay: Replay, before: Sequence[Prediction],
               after: Sequence[Prediction]) -> Residuals:
    b, pb = replay.rms(before)
    a, pa = replay.rms(after)
    return Residuals([log.source for log in replay.logs], b, a, pb, pa,
                     _totals(replay, before), _totals(replay, after))


def _traces(replay: Replay, before: Sequence[Prediction],
            after: Sequence[Prediction]) -> list[Trace]:
    return [Trace(log.source, log.t, log.y, b, a) for log, b, a in
            zip(replay.logs, replay.traces(before), replay.traces(after), strict=True)]
