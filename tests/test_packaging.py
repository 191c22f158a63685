"""The distribution: every package is listed, the wheel carries the models and scenarios as
package data, and the installed package runs the default scenario outside the checkout,
finding its data through importlib.resources.

The wheel is built once per session from a copy of the source files (a few seconds; pip
fetches the build backend from the registry). `.ci/install-check` goes further in CI: a
non-editable ``pip install`` with its dependencies into a fresh venv."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA_PACKAGES = {"dtdc_twin.models": "models", "dtdc_twin.scenarios": "scenarios"}
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "dtdc_twin", "models", "scenarios")
DEFAULT_SCENARIO = "excavator/levelling_dt_tdc_0kg.yaml"


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_pyproject_lists_every_package_and_maps_the_data_folders() -> None:
    code = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "dtdc_twin").rglob(
        "__init__.py")}
    config = _setuptools()
    assert sorted(config["packages"]) == sorted(code | set(DATA_PACKAGES))
    assert config["package-dir"] == DATA_PACKAGES
    for folder in DATA_PACKAGES.values():
        assert (ROOT / folder / "__init__.py").is_file()  # a regular package: files() is a Path


def _data_files() -> set[str]:
    """Every file of models/ and scenarios/, as the wheel must hold it."""
    return {f"dtdc_twin/{p.relative_to(ROOT)}" for folder in DATA_PACKAGES.values()
            for p in (ROOT / folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    source = tmp_path_factory.mktemp("source")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, source / name)
    dist = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                             str(dist), str(source)], capture_output=True, text=True,
                            check=False, timeout=600)
    assert result.returncode == 0, result.stderr
    (built,) = dist.glob("dtdc_twin-*.whl")
    return built


def test_wheel_holds_the_models_scenarios_and_license(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    assert _data_files() <= names
    assert "dtdc_twin/models/excavator/valve_characteristic.csv" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert not any(n.startswith(("models/", "scenarios/", "tests/")) for n in names)


def test_installed_wheel_runs_the_default_scenario_outside_the_checkout(
    wheel: Path, tmp_path: Path
) -> None:
    """The wheel unpacked into a site folder (what pip does with a pure-Python wheel), run from
    a folder outside the checkout: data from importlib.resources, not from the source tree."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "MUJOCO_GL": "disable"}
    where = subprocess.run(
        [sys.executable, "-c", "import dtdc_twin, dtdc_twin.paths as p; "
         "print(dtdc_twin.__file__, p.CHECKOUT, p.MODELS_DIR, p.SCENARIOS_DIR, sep='\\n')"],
        cwd=work, env=env, capture_output=True, text=True, check=True)
    package, checkout, models, scenarios = where.stdout.split("\n")[:4]
    assert checkout == "None"
    for path in (package, models, scenarios):
        assert Path(path).is_relative_to(site), path
    scenario = Path(scenarios) / DEFAULT_SCENARIO
    run = subprocess.run(
        [sys.executable, "-m", "dtdc_twin.cli", "run", str(scenario), "--out", "run.rrd"],
        cwd=work, env=env, capture_output=True, text=True, check=False, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "converged" in run.stdout
    assert (work / "run.rrd").stat().st_size > 10_000


def test_ci_checks_the_non_editable_install_before_the_suite() -> None:
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    check = ci.index("bash .ci/install-check")
    assert check < next(i for i, line in enumerate(ci) if line.startswith("python3 -m venv"))
    script = (ROOT / ".ci" / "install-check").read_text()
    assert '"$tmp/venv/bin/pip" install -q -c "$checkout/constraints.txt" "$checkout"' in script
    assert 'cd "$tmp"' in script and "levelling_dt_tdc_0kg.yaml" in script
