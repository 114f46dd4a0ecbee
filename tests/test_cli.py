"""The console script: installed, documented, and its simulated run reports containment."""

import subprocess
import sys

import pytest

from hilloc.cli import main


def test_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "simulate" in out


def test_simulate_prints_containment_and_sizes(capsys):
    assert main(["simulate", "--steps", "15", "--seed", "3", "--noise", "extreme"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["step", "lidar", "contained"]
    assert len(lines) == 1 + 15 + 1
    assert "contained at 15/15 steps, 0 empty-set events" in lines[-1]


def test_bad_argument_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--steps", "-3"])
    assert exit_info.value.code == 2
    assert "expected a positive whole number, got -3" in capsys.readouterr().err


def test_console_script_runs():
    result = subprocess.run(
        [sys.executable, "-m", "hilloc.cli", "simulate", "--steps", "3"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert "contained at 3/3 steps" in result.stdout
