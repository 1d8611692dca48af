import importlib
import subprocess
import sys

import pytest

from strawpick import cli


def test_usage_lists_every_command(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    for entry in cli.COMMANDS:
        assert " ".join(entry.path) in out


def test_unknown_command_is_refused(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert "unknown command 'frobnicate'" in capsys.readouterr().err


@pytest.mark.parametrize("entry", cli.COMMANDS, ids=lambda e: " ".join(e.path))
def test_every_table_entry_resolves_to_a_command(entry):
    module_name, attr = entry.target.split(":")
    module = importlib.import_module(module_name)
    assert isinstance(getattr(module, attr), cli.Command)


def test_console_script_runs():
    out = subprocess.run(
        [sys.executable, "-m", "strawpick.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.startswith("strawpick ")
