"""`quadcap acai` through click's CliRunner: the JSON interface, the table, the error paths."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import quadcap
from click.testing import CliRunner
from quadcap.cli import main
from quadcap.schema import packaged_config


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_single_failures_json_matches_the_api():
    result = run("acai", str(packaged_config("hexa-ppnnpn.yaml")), "--failures", "single", "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["airframe"] == "hexa-ppnnpn"
    assert [c["failed"] for c in report["cases"]] == [[]] + [[i] for i in range(1, 7)]
    airframe = quadcap.airframe_preset("hexa-ppnnpn")
    for case in report["cases"]:
        eta = np.ones(6)
        eta[[i - 1 for i in case["failed"]]] = 0
        args = (airframe.B_f * eta, airframe.f_min, airframe.f_max, airframe.hover_point)
        assert case["acai"] == pytest.approx(quadcap.acai(*args), abs=1e-12)
        assert case["signed_distance"] == pytest.approx(quadcap.signed_distance(*args), abs=1e-12)
        assert case["controllable"] == (case["acai"] > 0)


def test_double_failures_and_give_up_yaw():
    result = run(
        "acai",
        str(packaged_config("hexa-pnpnpn.yaml")),
        "--failures",
        "double",
        "--give-up",
        "yaw",
        "--json",
    )
    assert result.exit_code == 0, result.output
    cases = json.loads(result.stdout)["cases"]
    assert len(cases) == 1 + 6 + math.comb(6, 2)
    airframe = quadcap.airframe_preset("hexa-pnpnpn")
    # Giving up yaw keeps thrust, roll, pitch: a single failure leaves the hexacopter hovering.
    b_f = airframe.B_f[:3] * [0, 1, 1, 1, 1, 1]
    assert cases[1]["acai"] == pytest.approx(
        quadcap.acai(b_f, airframe.f_min, airframe.f_max, airframe.hover_point[:3])
    )
    assert cases[1]["controllable"] and cases[1]["rank"] == 6


def test_default_is_the_paper_quadrotor_table():
    result = run("acai")
    assert result.exit_code == 0, result.output
    assert "paper-quadrotor" in result.stdout and "controllable" in result.stdout
    assert len(result.stdout.strip().splitlines()) == 2 + 5


BAD = {
    "unknown.yaml": "airframe:\n  preset: paper\n  colour: red\n",
    "mass.yaml": "airframe:\n  preset: paper\n  mass: 0\n",
    "nan.yaml": "airframe:\n  preset: paper\n  gravity: .nan\n",
    "bounds.yaml": "airframe:\n  preset: paper\n  rotor_defaults: {f_min: 3, f_max: 2}\n",
    "type.yaml": "airframe:\n  preset: paper\n  inertia: heavy\n",
    "few.yaml": "airframe:\n  mass: 1\n  inertia: [1, 1, 1]\n  rotors:\n"
    + "".join(
        f"    - {{angle: {a}, arm: 1, spin: 1, k_mu: 0.1, f_min: 0, f_max: 5}}\n"
        for a in (0, 120, 240)
    ),
    "broken.yaml": "airframe: [\n",
}


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("unknown.yaml", "airframe.colour: unknown key"),
        ("mass.yaml", "airframe.mass: expected a number > 0"),
        ("nan.yaml", "airframe.gravity: expected a finite number"),
        ("bounds.yaml", "f_max: expected a number >= f_min (3.0)"),
        ("type.yaml", "airframe.inertia: expected a list of 3 numbers"),
        ("few.yaml", "airframe.rotors: 3 rotors but the model controls 4 channels"),
        ("broken.yaml", "not valid YAML"),
        ("missing.yaml", "no such file, nor a packaged config"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, name, message):
    if name in BAD:
        (tmp_path / name).write_text(BAD[name])
    result = run("acai", str(tmp_path / name))
    assert result.exit_code == 2
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output


def test_bad_option_is_one_line_exit_2():
    result = run("acai", "--failures", "triple")
    assert result.exit_code == 2
    assert len(result.stderr.strip().splitlines()) == 1 and "--failures" in result.stderr


def test_give_up_height_judges_torques_only():
    result = run("acai", "--give-up", "height", "--failures", "none", "--json")
    assert result.exit_code == 0, result.output
    (case,) = json.loads(result.stdout)["cases"]
    airframe = quadcap.airframe_preset("paper")
    # Without the thrust row the hover point is zero torque; the states are phi, theta, psi
    # and their rates.
    expected = quadcap.acai(airframe.B_f[1:], airframe.f_min, airframe.f_max, np.zeros(3))
    assert case["acai"] == pytest.approx(expected) and case["rank"] == 6


def test_a_bug_is_not_disguised_as_bad_input(monkeypatch):
    """Only the project's error type (ConfigError) becomes the one-line exit-2 message; a
    ValueError from anywhere else (a NumPy or code bug) propagates with its traceback, exit 1."""
    from quadcap import controllability

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setattr(controllability, "assess", broken)
    result = run("acai", "paper")
    assert result.exit_code == 1
    assert isinstance(result.exception, ValueError)
    assert "quadcap: error" not in result.output
