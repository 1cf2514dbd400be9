"""The library speaks in its own parameter names: no command-line option appears in any module
but cli.py, which maps the library's messages onto the options of the running command. Only
the project's error type is a one-line message: a reader's own error is not a damaged file."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from quadcap import cli
from quadcap.schema import ConfigError

PACKAGE = Path(cli.__file__).parent
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z-]+")


def test_no_option_name_outside_the_cli():
    found = [
        f"{path.relative_to(PACKAGE.parent)}:{number}: {line.strip()}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if path.name != "cli.py"
        for number, line in enumerate(path.read_text().splitlines(), start=1)
        if OPTION.search(line)
    ]
    assert not found, "option names outside cli.py:\n" + "\n".join(found)


@click.command()
@click.option("-o", "--output")
@click.option("--allow-large", is_flag=True)
@click.option("--start", type=float)
@click.argument("config", required=False)
def command(output: str | None, allow_large: bool, start: float | None, config: str | None):
    """A command whose options the messages below are mapped onto."""


@pytest.mark.parametrize(
    ("message", "line"),
    [
        ("output: x.h5 exists; pass `force`", "-o/--output: x.h5 exists; pass `force`"),
        ("start: 3 s; or pass `allow_large`", "--start: 3 s; or pass --allow-large"),
        ("allow_large: `start` and `output`", "--allow-large: --start and -o/--output"),
        # Config keys, values and arguments stay as they are.
        ("sim.seed: expected a number", "sim.seed: expected a number"),
        ("config: expected a mapping", "config: expected a mapping"),
        ("x.h5: start: no such file", "x.h5: start: no such file"),
        ("rho: see `quadcap config list`", "rho: see `quadcap config list`"),
    ],
)
def test_messages_name_the_options_of_the_command(message, line):
    assert cli.in_options(message, command) == line


def test_a_library_error_names_the_option_on_the_command_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.h5").write_text("keep")
    result = CliRunner().invoke(cli.main, ["simulate", "-o", "x.h5"])
    assert result.exit_code == 2
    assert result.stderr == "quadcap: error: -o/--output: x.h5 exists; pass --force to replace it\n"


def test_the_library_names_its_parameters(tmp_path):
    from quadcap.formats.hdf5 import check_output

    (tmp_path / "x.h5").write_text("keep")
    with pytest.raises(ConfigError, match=r"^output: .*x\.h5 exists; pass `force` to replace"):
        check_output(tmp_path / "x.h5", "output")


def test_only_a_damaged_file_is_a_damaged_file(tmp_path):
    from quadcap.formats import hdf5

    path = tmp_path / "r.h5"
    with hdf5.create(path, "simulation", config_text="", seed=1):
        pass
    damaged = r"^RESULTS: .*r\.h5 is damaged or incomplete \(no time\)$"
    with pytest.raises(ConfigError, match=damaged):
        with hdf5.open_results(path, ("simulation",), "RESULTS") as f:
            hdf5.require(f, "time")  # the reader checks the layout before it reads
    with pytest.raises(KeyError):  # a reader's bug shows its traceback
        with hdf5.open_results(path, ("simulation",), "RESULTS") as f:
            f["time"]
