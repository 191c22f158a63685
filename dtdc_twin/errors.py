"""The package's exception hierarchy: every error a user can cause is a `DtdcError`.

The CLI turns a `DtdcError` into one line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import warnings

#: Longest source (a file name, an override) an error message spells out [characters].
MAX_SOURCE = 120


def quiet_numerics() -> None:
    """No numpy overflow or invalid-value warnings from this package's code: a run that
    goes non-finite is stopped and its status says so (`dtdc_twin.simulation.Stepper`)."""
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"dtdc_twin(\.|$)")


class DtdcError(Exception):
    """Base of every error dtdc_twin raises on purpose."""


class ScenarioError(DtdcError, ValueError):
    """A scenario file or override is invalid.

    Attributes:
      source: the file (or ``--set`` override) the value came from.
      key: dotted key path inside the scenario, e.g. ``controller.delay``.
      message: what is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        shown = source if len(source) <= MAX_SOURCE else source[: MAX_SOURCE - 1] + "…"
        where = f"{shown}: {key}" if key else shown
        super().__init__(f"{where}: {message}")


class ModelError(DtdcError, ValueError):
    """An MJCF model could not be built with the requested parameters."""


class ParameterError(ModelError):
    """A component refused one of its parameters.

    Attributes:
      parameter: the parameter's name as the component knows it (``period``,
        ``substeps``, ``q0``, …); the machine's builder maps it to the scenario key.
      message: what is wrong and what is allowed.
      simulation: the index of the simulation of a batch whose value it is, or None for a
        parameter shared by the batch.
    """

    def __init__(self, parameter: str, message: str, simulation: int | None = None) -> None:
        self.parameter = parameter
        self.message = message
        self.simulation = simulation
        super().__init__(f"{parameter}: {message}")


class OutputError(DtdcError, OSError):
    """An output file could not be written."""


class RecordingError(DtdcError, ValueError):
    """A recording to read is missing or not a readable Rerun `.rrd` of a run."""
