"""The code stays ruff- and mypy-clean, and CI runs exactly the README's test command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dtdc_twin.paths import REPO_ROOT

BIN = Path(sys.executable).parent


def test_ruff_is_clean() -> None:
    result = subprocess.run([BIN / "ruff", "check", "dtdc_twin", "tests", "benchmarks"],
                            cwd=REPO_ROOT, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout


def test_mypy_is_clean() -> None:
    result = subprocess.run([BIN / "mypy"], cwd=REPO_ROOT, capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0, result.stdout


def test_ci_runs_the_readme_test_command() -> None:
    ci = (REPO_ROOT / ".ci" / "run").read_text().splitlines()
    command = next(line for line in ci if line.startswith("python3 -m venv"))
    assert command in (REPO_ROOT / "README.md").read_text()
