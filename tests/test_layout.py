"""The layout is the architecture: the import contracts hold, and breaking one fails."""

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")
pytestmark = pytest.mark.skipif(not LINT.exists(), reason="import-linter is not installed")


def lint(tree: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run(
        [str(LINT), "--config", str(tree / "pyproject.toml"), "--no-cache"],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "experiment", tmp_path / "experiment", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_contracts_hold(tree: Path):
    p = lint(tree)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "0 broken" in p.stdout


@pytest.mark.parametrize(
    "module, line, contract",
    [
        ("core/scene.py", "from ..wire import messages", "Layers"),
        ("view/__init__.py", "from ..study import store", "cannot reach the store"),
        ("lab/runtime.py", "from ..study import store", "never touch the participant store"),
        ("study/plan.py", "import zenoh", "Zenoh is imported only by wire.bus"),
    ],
)
def test_a_forbidden_import_fails_and_is_named(tree: Path, module: str, line: str, contract: str):
    path = tree / "experiment" / module
    path.write_text(path.read_text() + f"\n{line}  # noqa\n")
    p = lint(tree)
    assert p.returncode != 0
    assert contract in p.stdout and "BROKEN" in p.stdout
    assert f"experiment.{module.removesuffix('.py').removesuffix('/__init__').replace('/', '.')}" in p.stdout


def test_top_level_holds_only_the_command_and_the_parts():
    top = {p.name for p in (ROOT / "experiment").iterdir() if p.name != "__pycache__"}
    parts = {"core", "wire", "lab", "study", "analysis", "replay", "sim", "view", "bench"}
    assert top == {"__init__.py", "__main__.py", "cli.py", *parts}


def _modules():
    return sorted((ROOT / "experiment").rglob("*.py"))


def test_no_module_is_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in _modules() if (n := len(p.read_text().splitlines())) > 400}
    assert not long, f"modules over 400 lines (split them by idea): {long}"


def test_no_function_is_over_80_lines():
    long = {}
    for p in _modules():
        for node in ast.walk(ast.parse(p.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            if (n := (node.end_lineno or node.lineno) - node.lineno + 1) > 80:
                long[f"{p.relative_to(ROOT)}:{node.lineno} {node.name}"] = n
    assert not long, f"functions over 80 lines (split them): {long}"
