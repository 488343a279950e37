"""The ``experiment`` command as its parts declare it: every command reaches a handler of its
part, and building the parser stays cheap (the handlers import their work when they run)."""

import argparse
import importlib
import subprocess
import sys

from experiment.cli import parser

PARTS = {"sim", "analysis", "replay", "bench", "lab", "study", "view"}


def commands(p: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """Each command's words and parser, down to the leaves (the ones that run)."""
    groups = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        yield path, p
    for g in groups:
        assert g.required, f"experiment {' '.join(path)}: a group needs its subcommand"
        for name, child in g.choices.items():
            yield from commands(child, (*path, name))


def test_every_command_has_a_handler_of_its_part_that_resolves():
    leaves = dict(commands(parser()))
    assert len(leaves) >= 30 and ("analyze", "store") in leaves and ("bench", "view") in leaves
    for path, p in leaves.items():
        func = p.get_default("func")
        assert callable(func), f"experiment {' '.join(path)}: no handler"
        package, _, module = func.__module__.removeprefix("experiment.").partition(".")
        assert package in PARTS and module == "commands", f"experiment {' '.join(path)}: {func.__module__}"
        assert getattr(importlib.import_module(func.__module__), func.__name__) is func


def test_building_the_parser_imports_no_bus_view_or_store_library():
    heavy = ("zenoh", "viser", "pandas", "matplotlib", "scipy", "experiment.wire.bus", "experiment.study.store")
    code = (
        "import sys; from experiment.cli import parser; parser(); "
        f"print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == []


def test_run_main_answers_as_the_process_and_leaves_signals_and_cwd_as_they_were(tmp_path, monkeypatch):
    import os
    import signal

    from tests.conftest import ROOT, run_main

    monkeypatch.chdir(tmp_path)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    helped = run_main("--help")
    assert helped.returncode == 0 and helped.stdout.startswith("usage: experiment") and helped.stderr == ""
    bad = run_main("bench", "loop", "--algorithm", "rbdm", "--ticks", "0", check=False)
    assert bad.returncode == 2 and bad.stdout == "" and "--ticks: '0' is not allowed" in bad.stderr
    unknown = run_main("no-such-command", check=False)
    assert unknown.returncode == 2 and "invalid choice" in unknown.stderr
    assert {s: signal.getsignal(s) for s in before} == before and os.getcwd() == str(tmp_path) != str(ROOT)
