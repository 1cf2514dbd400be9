"""Configs as a user meets them: defaults, the generated reference, packaged configs by name,
YAML errors, the `config` commands, start-up imports and results files in xarray."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from quadcap.cli import main
from quadcap.config import REFERENCE_INTRO, load_config, reference_document
from quadcap.schema import ConfigError, packaged_configs, read_yaml

DOCS = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def run(*args: str):
    return CliRunner().invoke(main, list(args))


def test_docs_config_md_is_the_generated_reference():
    """docs/config.md is `quadcap config reference`: regenerate it when the schema changes."""
    assert DOCS.read_text() == reference_document()
    assert run("config", "reference").output == reference_document()


def test_every_key_of_the_reference_is_read_by_the_parser(tmp_path):
    """Each documented key of a top-level section is accepted (no key documented but refused)."""
    doc = reference_document()
    for section in ("controller", "sim", "truth_noise", "estimator", "assessment"):
        block = doc.split(f"### `{section}`")[1].split("\n### ")[0].split("\n#### ")[0]
        keys = re.findall(r"^\| `(\w+)` \|", block, flags=re.M)
        assert keys, section
        for key in keys:
            data = {"airframe": {"preset": "paper"}, section: {key: None}}
            path = tmp_path / "c.yaml"
            path.write_text(yaml.safe_dump(data))
            load_config(path)  # None means "take the default"


def test_the_documented_minimal_scenario_runs_in_one_try(tmp_path):
    snippet = REFERENCE_INTRO.split("```yaml\n")[1].split("```")[0]
    data = yaml.safe_load(snippet)
    data["sim"] = {"duration": 2.0}  # shorter than the default 10 s, to keep the suite fast
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "mine.h5"
    result = run("simulate", str(path), "-o", str(out))
    assert result.exit_code == 0, result.output
    assert "fault onset             1.000 s" in result.output and out.exists()


def test_packaged_configs_are_named_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    names = run("config", "list").output
    for name in packaged_configs():
        assert name in names
    result = run("acai", "hexa-pnpnpn", "--failures", "none", "--json")
    assert result.exit_code == 0 and '"airframe": "hexa-pnpnpn"' in result.output
    assert run("acai", "hexa-pnpnpn.yaml", "--failures", "none").exit_code == 0
    shown = run("config", "show", "paper").output
    assert yaml.safe_load(shown)["airframe"]["name"] == "paper-quadrotor"


def test_config_copy_never_replaces_without_force(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run("config", "copy", "paper").exit_code == 0
    copied = tmp_path / "paper.yaml"
    assert copied.read_text() == run("config", "show", "paper").output
    copied.write_text("mine")
    result = run("config", "copy", "paper")
    assert result.exit_code == 2 and "exists; pass --force" in result.output
    assert copied.read_text() == "mine"
    assert run("config", "copy", "paper", "--force").exit_code == 0
    assert copied.read_text() != "mine"
    assert run("config", "copy", "paper", str(tmp_path / "x.yaml")).exit_code == 0
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_local_file_wins_over_a_packaged_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text(yaml.safe_dump({"airframe": {"preset": "octo"}}))
    result = run("acai", "paper", "--failures", "none", "--json")
    assert '"airframe": "octo"' in result.output


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("airframe:\n  mass: [1, 2\n", r"c\.yaml:3:1: not valid YAML"),
        ("a: &x [1]\nb: *x\n", r"c\.yaml:2: YAML aliases"),
        ("- 1\n- 2\n", r"expected a mapping at the top level"),
        ("airframe: {preset: paper}\nfaults: {rotor: 1}\n", r"faults: expected a list"),
        ("airframe: {preset: paper}\nsim: {duration: 1.0e+9}\n", r"sim\.duration: .* the limit is"),
        ("airframe: {preset: paper}\nsim: {duration: 1e9}\n", r"sim\.duration: .* the limit is"),
    ],
)
def test_yaml_errors_name_the_file_and_line(tmp_path, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("1:30", r"sim\.duration: expected a number, got '1:30' \(YAML 1\.1 reads 90; .* write 90"),
        ("0_2", r"got '0_2' \(YAML 1\.1 reads 2;"),
        ("0b11", r"got '0b11' \(YAML 1\.1 reads 3;"),
        ("yes", r"expected a number, got 'yes'$"),
        ("2026-01-01", r"expected a number, got '2026-01-01'$"),
    ],
)
def test_numbers_are_read_as_yaml_1_2_does(tmp_path, value, message):
    """YAML 1.1's base-60, underscore, binary, yes/no and date scalars are text (YAML 1.2's
    core schema), which a number key refuses naming the number YAML 1.1 would have read."""
    path = tmp_path / "c.yaml"
    path.write_text(f"airframe: {{preset: paper}}\nsim: {{duration: {value}}}\n")
    with pytest.raises(ConfigError, match=message):
        load_config(path)


@pytest.mark.parametrize(("value", "number"), [("0x10", 16), ("0o17", 15), ("010", 10), ("2e0", 2)])
def test_yaml_1_2_numbers(tmp_path, value, number):
    path = tmp_path / "c.yaml"
    path.write_text(f"airframe: {{preset: paper}}\nsim: {{duration: {value}}}\n")
    assert load_config(path).sim.duration == number


def test_binary_config_is_named(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_bytes(b"\xa5\x00\xff")
    with pytest.raises(ConfigError, match=r"b\.yaml: not a text file"):
        read_yaml(path)


def test_help_imports_neither_scipy_nor_h5py_nor_matplotlib():
    code = (
        "import sys\n"
        "from quadcap.cli import main\n"
        "try:\n    main(['acai', '--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('scipy', 'h5py', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_python_dash_m_and_version():
    out = subprocess.run(
        [sys.executable, "-m", "quadcap", "--version"], capture_output=True, text=True, check=True
    )
    assert re.search(r"version \d+\.\d+", out.stdout)


def test_results_open_in_xarray_with_a_time_coordinate(tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    out = tmp_path / "r.h5"
    data = read_yaml(Path(__file__).resolve().parents[1] / "configs" / "paper.yaml")
    data["sim"]["duration"] = 0.5
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert run("simulate", str(path), "-o", str(out)).exit_code == 0
    tree = xr.open_datatree(out, engine="h5netcdf")
    truth = tree["truth"].to_dataset()
    assert truth["x"].dims == ("time", "state")
    assert truth["time"].values[1] == pytest.approx(0.001)
    assert float(truth["x"].sel(state="h").isel(time=0)) == pytest.approx(10.0)
    assert tree["assessment"]["P"].dims == ("time",)
    assert list(tree["estimate"]["d"].coords["channel"].values) == ["d_T", "d_L", "d_M", "d_N"]
