from pathlib import Path

import pytest

from experiment.core.algorithms import NAMES, PARAMS
from experiment.study.protocol import load_parameter_file

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", NAMES)
def test_parameter_file_holds_the_defaults(name):
    assert load_parameter_file(ROOT / "protocols" / "parameters.yaml", name) == PARAMS[name]()


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    command = "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/python -m pytest"
    assert command in readme and command in ci
