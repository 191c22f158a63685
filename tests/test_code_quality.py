"""The code stays ruff- and mypy-clean, and CI runs exactly the README's test command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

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


def test_no_import_cycles_between_modules() -> None:
    """The package's module-level imports form no cycle (imports inside functions, which the
    command line uses to start fast, do not count; a package's ``__init__`` importing its own
    modules does not either)."""
    import ast
    import graphlib

    package = REPO_ROOT / "dtdc_twin"
    modules = {".".join(p.relative_to(REPO_ROOT).with_suffix("").parts).removesuffix(
        ".__init__"): p for p in package.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        imported = set()
        for node in tree.body:  # module level only
            if isinstance(node, ast.ImportFrom) and node.module:
                for alias in node.names:  # `from package import module` needs the module
                    sub = f"{node.module}.{alias.name}"
                    imported.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
        graph[name] = {m for m in imported if m in modules and m != name}
    graphlib.TopologicalSorter(graph).prepare()  # raises CycleError naming the cycle
