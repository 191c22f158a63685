"""Where the package finds its data: the MJCF models and the shipped scenarios.

Both are package data: the top-level folders ``models/`` (each model's MJCF, README, LICENSE,
CHANGELOG and preview; the excavator's identified valve characteristic) and ``scenarios/`` of
the source tree are the packages ``dtdc_twin.models`` and ``dtdc_twin.scenarios`` of an
installed distribution (``pyproject.toml`` maps them), found through ``importlib.resources``.
Run from a source checkout (this package beside ``pyproject.toml`` and ``models/``), the
checkout's own folders are used, whichever installation the interpreter has.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def _checkout() -> Path | None:
    """The source checkout holding this package, or None for an installed distribution."""
    markers = (_SOURCE_ROOT / "pyproject.toml", _SOURCE_ROOT / "models" / "__init__.py")
    return _SOURCE_ROOT if all(p.is_file() for p in markers) else None


def _data_dir(name: str) -> Path:
    """The folder of the data package ``dtdc_twin.<name>`` on the file system."""
    if CHECKOUT is not None:
        return CHECKOUT / name
    folder = resources.files(f"dtdc_twin.{name}")
    if not isinstance(folder, Path):  # e.g. a zipped distribution: MuJoCo needs real files
        raise RuntimeError(f"dtdc_twin.{name} is not a folder on the file system ({folder!r}): "
                           "install dtdc_twin unpacked (pip install does)")
    return folder


#: The source checkout this package runs from, or None when it is installed.
CHECKOUT = _checkout()
#: The models, one folder each (``two_link_arm``, ``excavator``).
MODELS_DIR = _data_dir("models")
#: The shipped scenarios, one folder per machine.
SCENARIOS_DIR = _data_dir("scenarios")
