"""The CLI contract: every command is registered and documented; errors are one line, no traceback."""
import importlib
import subprocess
import sys

import pytest

from rsm_graph import cli


@pytest.mark.parametrize("name,module", sorted(cli.COMMANDS.items()))
def test_every_command_module_exists_and_follows_the_contract(name, module):
    mod = importlib.import_module(f"rsm_graph.commands.{module}")
    assert isinstance(mod.HELP, str) and mod.HELP.strip()
    assert callable(mod.add_arguments) and callable(mod.main)


def test_help_lists_all_commands():
    out = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "--help"], capture_output=True, text=True,
                         check=True).stdout
    for name in cli.COMMANDS:
        assert name in out


def test_no_command_prints_help_and_fails(capsys):
    assert cli.main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_user_errors_are_one_line_without_traceback(tmp_path):
    missing = tmp_path / "nope.clf"
    proc = subprocess.run([sys.executable, "-m", "rsm_graph.cli", "info", str(missing)],
                          capture_output=True, text=True)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "nope.clf" in lines[0]
