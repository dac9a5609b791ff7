"""The CLI's shared contract: --help works, bad input is one line with exit status 2."""

import subprocess
import sys

import pytest

from kbgrasp.cli import main
from kbgrasp.cli.options import parse_yaws
from kbgrasp.knife.dims import PRESETS, KnifeDims, parse_knife
from kbgrasp.tasks import Task, parse_tasks


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "COMMAND" in capsys.readouterr().out


def test_python_dash_m_runs():
    out = subprocess.run([sys.executable, "-m", "kbgrasp", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.startswith("kbgrasp ")


def test_presets_match_tables():
    assert PRESETS["train-1"].as_cm == (29.6, 8.4, 2.8)
    assert PRESETS["train-6"].as_cm == (22.1, 2.4, 1.6)
    assert PRESETS["novel-3"].as_cm == (21.1, 3.4, 1.5)
    assert parse_knife("novel-2") == PRESETS["novel-2"]
    assert parse_knife(" 25, 3, 1.5 ") == KnifeDims(25.0, 3.0, 1.5)


@pytest.mark.parametrize(
    "text, words",
    [
        ("0,3,1", "length must be > 0"),
        ("nan,3,1", "length must be a finite"),
        ("inf,3,1", "length must be a finite"),
        ("10,12,1", "larger than its length"),
        ("25,3,4", "larger than its width"),
        ("120,5,2", "larger than a kitchen knife"),
        ("25,3", "neither a preset"),
        ("a,b,c", "not three numbers"),
        ("train-9", "neither a preset"),
    ],
)
def test_bad_knife_dims_name_the_problem(text, words):
    with pytest.raises(ValueError, match=words):
        parse_knife(text)


def test_tasks_and_yaws_parse():
    assert parse_tasks("tool-use,delivery") == [Task.TOOL_USE, Task.DELIVERY]
    assert parse_yaws("5,125,287") == [5.0, 125.0, 287.0]
    with pytest.raises(ValueError, match="unknown task 'cut'"):
        parse_tasks("cut")
    with pytest.raises(ValueError, match="not a number"):
        parse_yaws("5,north")
