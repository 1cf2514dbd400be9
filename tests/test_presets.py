"""Airframe presets as configs: named wherever a CONFIG is taken, listed, shown in
full, copied, drawn, and documented in docs/config.md with a current figure each."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from PIL import Image
from quadcap.cli import main
from quadcap.config import (
    PRESET_NOTES,
    PRESETS,
    airframe_preset,
    config_catalogue,
    default_steps,
    first_sentence,
    named_config,
    parse_config,
    preset_document,
    rotor_position,
    spin_name,
)
from quadcap.plotting import airframe_signature
from quadcap.schema import ConfigError, packaged_configs

DOCS = Path(__file__).resolve().parents[1] / "docs"
SHADOWED = sorted(set(PRESETS) & set(packaged_configs()))  # a packaged config of that name wins


def run(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_a_config_name(name):
    result = run("acai", name, "--json")
    assert result.exit_code == 0, result.output
    config = named_config(name)
    assert config.airframe == airframe_preset(name)
    if name not in SHADOWED:
        assert config.name == name and yaml.safe_load(config.text) == {"airframe": {"preset": name}}


def test_octo_by_name_and_a_file_of_that_name_wins(tmp_path, monkeypatch):
    assert "rotors, full model" in run("acai", "octo").output
    monkeypatch.chdir(tmp_path)
    (tmp_path / "octo").write_text("airframe: {preset: quad-x, name: mine}\n")
    assert run("acai", "octo").output.startswith("mine: 4 rotors")


def test_unknown_name_lists_configs_and_presets():
    result = run("acai", "octa")
    assert result.exit_code == 2
    line = result.output.strip()
    assert "\n" not in line and "nor a packaged config or airframe preset" in line
    assert "coaxial-y6" in line and "px4-quadx" in line


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_shown_preset_is_the_whole_airframe(name, tmp_path):
    """`config show` writes every key of the airframe, one rotor a line; read back it is the
    preset."""
    text = preset_document(name)
    path = tmp_path / "shown.yaml"
    path.write_text(text)
    data = yaml.safe_load(text)
    assert "preset" not in data["airframe"]
    keys = {"name", "mass", "gravity", "inertia", "rotor_defaults", "rotors"}
    assert set(data["airframe"]) == keys
    assert parse_config(data).airframe == airframe_preset(name)
    rotor_lines = [line for line in text.splitlines() if "# rotor " in line]
    for i, (rotor, line) in enumerate(
        zip(airframe_preset(name).rotors, rotor_lines, strict=True), start=1
    ):
        assert line.endswith(f"# rotor {i}, {rotor_position(rotor.angle)}, {spin_name(rotor.spin)}")
    if name not in SHADOWED:
        assert run("config", "show", name).output == text


def test_config_show_and_copy_of_a_preset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shown = run("config", "show", "quad-x")
    assert shown.exit_code == 0 and "# rotor 1, front right, CW" in shown.output
    copied = run("config", "copy", "quad-x")
    assert copied.exit_code == 0, copied.output
    assert (tmp_path / "quad-x.yaml").read_text() == shown.output
    assert run("acai", "quad-x.yaml", "--json").exit_code == 0


def test_config_copy_into_a_folder(tmp_path, monkeypatch):
    """`config copy paper subdir/` copies into the folder, and refuses an absent one instead of
    writing a file named like it."""
    monkeypatch.chdir(tmp_path)
    missing = run("config", "copy", "paper", "subdir/")
    assert missing.exit_code == 2 and "DEST: folder subdir/ does not exist" in missing.output
    assert not (tmp_path / "subdir").exists()
    (tmp_path / "subdir").mkdir()
    assert run("config", "copy", "paper", "subdir/").exit_code == 0
    assert run("config", "copy", "octo", "subdir").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "subdir").iterdir()) == ["octo.yaml", "paper.yaml"]


def test_config_list_shows_configs_and_presets_with_whole_sentences():
    result = run("config", "list")
    assert result.exit_code == 0
    out = result.output
    assert out.index("packaged configs:") < out.index("airframe presets:")
    catalogue = config_catalogue()
    assert {n for n, kind, _ in catalogue if kind == "preset"} == set(PRESETS)
    assert {n for n, kind, _ in catalogue if kind == "config"} == set(packaged_configs())
    flat = " ".join(out.split())
    for name, _, sentence in catalogue:
        assert sentence.endswith((".", "!", "?")), (name, sentence)
        assert f"{name} {sentence}" in flat  # whole, wrapped but never cut


def test_first_sentence_keeps_abbreviations_and_file_names():
    assert first_sentence("See docs/method.md §2 and 0..6 N. Then more.") == (
        "See docs/method.md §2 and 0..6 N."
    )
    assert first_sentence("one\n# two. three") == "one # two."


def test_every_preset_has_a_note():
    assert set(PRESET_NOTES) == set(PRESETS)


def test_docs_list_every_preset_with_its_numbering_and_px4_order():
    text = (DOCS / "config.md").read_text()
    for name in PRESETS:
        af = airframe_preset(name)
        row = next(line for line in text.splitlines() if line.startswith(f"| `{name}` |"))
        angles = ", ".join(f"{r.angle:g} {'CCW' if r.spin > 0 else 'CW'}" for r in af.rotors)
        assert angles in row and f"presets/{name}.png" in row
    assert "45, 135,\n225, 315" in text or "45, 135, 225, 315" in " ".join(text.split())
    assert "45, 225, 315, 135" in " ".join(text.split())


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_committed_preset_figures_are_current(name):
    """docs/presets/NAME.png shows the preset as it is: the figure stores what it drew.
    Regenerate with `quadcap config show NAME --figure docs/presets/NAME.png --force` (for a
    name a packaged config shadows, that config's airframe: the same)."""
    path = DOCS / "presets" / f"{name}.png"
    assert path.exists(), f"missing {path}"
    with Image.open(path) as image:
        stored = image.text.get("Description")
    assert stored == airframe_signature(airframe_preset(name)), f"{path} is out of date"


def test_config_show_figure_draws_the_airframe(tmp_path):
    out = tmp_path / "octo.png"
    result = run("config", "show", "octo", "--figure", str(out))
    assert result.exit_code == 0, result.output
    with Image.open(out) as image:
        assert image.text["Description"] == airframe_signature(airframe_preset("octo"))
        assert np.asarray(image).std() > 0
    again = run("config", "show", "octo", "--figure", str(out))
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    bad = run("config", "show", "octo", "--figure", str(tmp_path / "octo.h5"))
    assert bad.exit_code == 2 and "--figure: octo.h5 is not an image file name" in bad.output
    assert not (tmp_path / "octo.h5").exists()


def test_default_steps_by_rotor_count():
    assert [default_steps(m) for m in (4, 6, 7, 8, 9, 12, 13, 16)] == [8, 8, 4, 4, 3, 3, 2, 2]
    octo = parse_config({"airframe": {"preset": "octo"}})
    assert octo.assessment.steps == 4 and octo.assessment.trials.steps == 4
    given = parse_config({"airframe": {"preset": "octo"}, "assessment": {"N": 2}})
    assert given.assessment.steps == 2 and given.assessment.trials.steps == 4
    assert parse_config({"airframe": {"preset": "hexa-pnpnpn"}}).assessment.steps == 8


def test_preset_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"^no-such: no such file, nor a packaged config"):
        named_config("no-such")


def test_a_long_build_states_its_estimate_first(monkeypatch, tmp_path):
    """A facet table estimated beyond recovery.NOTICE_SECONDS is announced on stderr before it
    is built (here the threshold is lowered so that the octocopter's N = 5 table counts)."""
    from quadcap import recovery

    monkeypatch.setattr(recovery, "NOTICE_SECONDS", 0.0)
    seen = []
    original = recovery.FacetTable.recovery

    def build(*args, **kw):
        seen.append("built")
        return original(*args, **kw)

    monkeypatch.setattr(recovery, "FacetTable", type("T", (), {"recovery": staticmethod(build)}))
    recovery.facet_table.cache_clear()
    path = tmp_path / "o.yaml"
    fit = "rho_fit: {family: quadratic, coefficients: [0, 0, 1]}"  # no surrogate to build
    path.write_text(
        f"airframe: {{preset: octo}}\nassessment: {{N: 5, epsilon: 0.4, {fit}}}\n"
        "sim: {duration: 0.01}\n"
    )
    result = CliRunner().invoke(main, ["simulate", str(path), "-o", str(tmp_path / "o.h5")])
    assert result.exit_code == 0, result.output
    notice = next(line for line in result.stderr.splitlines() if "facet table" in line)
    assert notice.startswith("quadcap: rho_T's facet table with N = 5: about ")
    assert "extrapolated from N = 1" in notice and "What N costs" in notice
    assert seen == ["built"]
    quiet = CliRunner().invoke(
        main, ["simulate", str(path), "-o", str(tmp_path / "q.h5"), "--quiet"]
    )
    assert quiet.exit_code == 0 and "facet table" not in quiet.stderr
    recovery.facet_table.cache_clear()


def test_a_long_surrogate_build_states_its_estimate_first(monkeypatch, tmp_path):
    """The multilinear surrogate's grid of exact margins is timed on its first points and
    announced like a long table (the octocopter at N = 6 takes minutes there)."""
    from quadcap import recovery

    monkeypatch.setattr(recovery, "NOTICE_SECONDS", 0.0)
    path = tmp_path / "q.yaml"
    path.write_text(
        "airframe: {preset: quad-x}\nassessment: {epsilon: 0.4}\nsim: {duration: 0.01}\n"
    )
    result = CliRunner().invoke(main, ["simulate", str(path), "-o", str(tmp_path / "q.h5")])
    assert result.exit_code == 0, result.output
    notice = next(line for line in result.stderr.splitlines() if "surrogate" in line)
    assert notice.startswith("quadcap: rho_hat's multilinear surrogate (9^4 points) with N = 8:")
    assert "timed on 16 of 6,561 points" in notice


def test_clipped_margins_equal_the_clipped_full_margin():
    """The surrogate's values come from the pruned pieces: max(margin, 0) at every point."""
    from quadcap import recovery

    table = recovery.recovery_table(airframe_preset("hexa-pnpnpn"), 0.8, 4)
    k = np.random.default_rng(7).uniform(0.0, 1.0, (300, 6))
    k[:100] = 0.6 + 0.4 * k[:100]
    got = recovery.clipped_margins(table, k, 4, "test")
    np.testing.assert_allclose(got, np.maximum(table.margins(k), 0.0), rtol=0, atol=1e-12)
