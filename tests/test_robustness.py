"""Bad input, runaway sizes and unreachable clusters, as a user meets them: the real `quadcap`
console script (a subprocess) must refuse each case with exit code 2, exactly one line on
stderr naming the key or option, no traceback, no file (results or temporary) left behind, and
within a time bound.

The cases run concurrently (one subprocess each, two at a time) when the module starts, so the
module stays well under a minute; each test then checks its own case's outcome.
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import http.server
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from log_metrics import RFLYMAD
from quadcap.schema import packaged_config
from realistic_log import REAL_LOG

PAPER = yaml.safe_load(packaged_config("paper.yaml").read_text())
TIME_BOUND = 15.0  # s per case: generous for a loaded 2-core machine (a refusal takes < 1 s idle)
DASK_BOUND = 3.0 + 5.0  # the stated 3 s connection timeout plus start-up (Dask's import is slow)
MAX_LINE = 300  # characters: an error message is a line, not a dump of the value


# ---------------------------------------------------------------- case builders


def merged(base: Any, over: Any) -> Any:
    """`base` with the mapping `over` merged into it recursively (other values replace)."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = copy.deepcopy(base)
        for k, v in over.items():
            out[k] = merged(out.get(k), v)
        return out
    return copy.deepcopy(over)


def dump(data: Any) -> str:
    """Compact YAML (flow style), so that a 200,000-item list stays under the 1 MiB limit. With
    libyaml's emitter where PyYAML has it (the same text; the cases are built as the module is
    collected, and the pure-Python emitter took 9 of collection's 18 CPU seconds)."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    return yaml.dump(data, Dumper=dumper, sort_keys=False, default_flow_style=True, width=120)


def paper_yaml(**sections: Any) -> str:
    """The packaged paper scenario with `sections` merged into it, as YAML text."""
    return dump(merged(PAPER, sections))


def hexa_yaml(**sections: Any) -> str:
    """The paper scenario flown by the PNPNPN hexacopter (no faults), `sections` merged in."""
    base = {k: v for k, v in PAPER.items() if k not in ("airframe", "faults")}
    return dump(merged({**base, "airframe": {"preset": "hexa-pnpnpn"}}, sections))


def airframe_yaml(**keys: Any) -> str:
    return dump({"airframe": merged(PAPER["airframe"], keys)})


Setup = Callable[[Path], None]


@dataclass(frozen=True)
class Case:
    id: str
    args: tuple[str, ...]
    expect: str  # the line must contain this (the key, option or file it names)
    files: dict[str, str | bytes] = field(default_factory=dict)
    setup: Setup | None = None
    bound: float = TIME_BOUND
    skip: str = ""


def config_case(id: str, text: str | bytes, expect: str, command: str = "simulate", *extra: str):
    return Case(id, (command, "c.yaml", *extra), expect, files={"c.yaml": text})


def sim_case(id: str, expect: str, **sections: Any) -> Case:
    return config_case(id, paper_yaml(**sections), expect)


def airframe_case(id: str, expect: str, command: str = "acai", **keys: Any) -> Case:
    return config_case(id, airframe_yaml(**keys), expect, command)


def write_hdf5(name: str, kind: str | None, truncate: bool = False) -> Setup:
    def make(folder: Path) -> None:
        path = folder / name
        with h5py.File(path, "w") as f:
            if kind is not None:
                f.attrs["kind"] = kind
            f.create_dataset("time", data=np.arange(100_000, dtype=float))
        if truncate:
            size = path.stat().st_size
            with open(path, "r+b") as fh:
                fh.truncate(size // 2)

    return make


def make_dirs(*names: str) -> Setup:
    def make(folder: Path) -> None:
        for n in names:
            (folder / n).mkdir()

    return make


# The "billion laughs": nine levels of nine aliases each expand to 9^9 items.
LAUGHS = "".join(
    f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n" if i else "l0: &l0 [lol]\n" for i in range(9)
)
BILLION_LAUGHS = LAUGHS + "airframe: {preset: paper, mass: *l8}\n"
# Replaced by the addresses of the servers below.
SILENT, HTTP, STALLED = "{silent}", "{http}", "{stalled}"
ROOT = os.geteuid() == 0


def cases() -> list[Case]:
    c: list[Case] = []
    add = c.append
    # ---- sim.duration and dt: steps are counted (64-bit) and capped before any allocation
    for value in (4294972.296, 1e9, 5e6, 1e4, 5001.0, 1e300):
        add(sim_case(f"duration-{value:g}", "sim.duration", sim={"duration": value}))
    for value in (0, -1, ".nan", ".inf", "ten", [10], True):
        add(
            config_case(
                f"duration-{value}",
                paper_yaml().replace("duration: 10.0", f"duration: {value}"),
                "sim.duration",
            )
        )
    add(sim_case("dt-tiny", "sim.duration", sim={"dt": 1e-9}))
    add(sim_case("dt-zero", "sim.dt", sim={"dt": 0}))
    add(sim_case("dt-large", "sim.dt", sim={"dt": 1.0}))
    add(sim_case("dt-exceeds-duration", "sim.duration", sim={"dt": 0.1, "duration": 0.01}))
    add(sim_case("seed-negative", "sim.seed", sim={"seed": -1}))
    add(sim_case("seed-huge", "sim.seed", sim={"seed": 2**70}))
    add(
        sim_case(
            "attitude-limit", "sim.crash.attitude_limit", sim={"crash": {"attitude_limit": 91}}
        )
    )
    add(sim_case("unknown-sim-key", "sim.speed", sim={"speed": 1}))
    add(sim_case("initial-state-str", "sim.initial_state.phi", sim={"initial_state": {"phi": "x"}}))
    # ---- YAML: aliases, nesting, size, encoding, syntax
    add(config_case("billion-laughs-mass", BILLION_LAUGHS, "alias", "acai"))
    add(
        config_case(
            "billion-laughs-unused", LAUGHS + "airframe: {preset: paper}\n", "alias", "acai"
        )
    )
    add(config_case("alias-simple", "a: &x 1\nairframe: {preset: paper, mass: *x}\n", "alias"))
    add(config_case("merge-key", "b: &x {mass: 2}\nairframe: {<<: *x, preset: paper}\n", "alias"))
    add(config_case("nested-lists", "airframe: " + "[" * 100_000 + "]" * 100_000, "c.yaml", "acai"))
    add(config_case("nested-maps", "airframe: " + "{a: " * 50_000 + "1" + "}" * 50_000, "c.yaml"))
    add(config_case("huge-int", airframe_yaml().replace("1.535", "1" + "0" * 400), "airframe.mass"))
    add(config_case("huge-float", airframe_yaml().replace("1.535", "1e400"), "airframe.mass"))
    add(config_case("binary", bytes(range(256)) * 8, "c.yaml"))
    add(config_case("utf16", airframe_yaml().encode("utf-16"), "c.yaml"))
    add(config_case("empty", "", "c.yaml", "acai"))
    add(config_case("only-comment", "# nothing\n", "c.yaml", "acai"))
    add(config_case("top-list", "- 1\n- 2\n", "c.yaml", "acai"))
    add(config_case("top-scalar", "42\n", "c.yaml", "acai"))
    add(config_case("syntax", "airframe: {mass: [1, 2\n", "c.yaml", "acai"))
    add(config_case("tab-indent", "airframe:\n\tmass: 1\n", "c.yaml", "acai"))
    add(config_case("python-tag", "airframe: !!python/object:os.system {}\n", "c.yaml", "acai"))
    add(config_case("oversized", "# " + "x" * (2 << 20) + "\n", "c.yaml", "acai"))
    add(config_case("unhashable-key", "airframe:\n  ? [a, b]\n  : 1\n", "c.yaml", "acai"))
    add(config_case("unknown-section", paper_yaml(extra={"a": 1}), "extra"))
    # ---- YAML duplicate keys (PyYAML keeps the last) and keys no message should quote whole
    add(
        config_case(
            "duplicate-section",
            "sim: {duration: 0.3}\nairframe: {preset: paper}\nsim: {seed: 3}\n",
            "key sim given twice",
        )
    )
    add(config_case("duplicate-key", "airframe: {preset: paper, preset: octo}\n", "preset", "acai"))
    add(config_case("key-newline", 'airframe: {preset: paper}\n"a\\nb": 1\n', "'a\\nb'", "acai"))
    add(
        config_case(
            "key-200k",
            "airframe:\n  preset: paper\n  ? " + "k" * 200_000 + "\n  : 1\n",
            "airframe.'kkk",
            "acai",
        )
    )
    add(Case("out-name-300", ("simulate", "-o", "x" * 300 + ".h5"), "-o/--output"))
    # An empty name selected the default silently (-o "" wrote <config>.h5, CONFIG "" the paper).
    for id, args, expect in [
        ("simulate-o", ("simulate", "-o", ""), "-o/--output: got an empty value"),
        ("simulate-ulog", ("simulate", "--ulog", ""), "--ulog: got an empty value"),
        ("simulate-config", ("simulate", ""), "CONFIG: got an empty value"),
        ("epsilon-o", ("epsilon", "-o", ""), "-o/--output: got an empty value"),
        ("fit-rho-o", ("fit-rho", "-o", ""), "-o/--output: got an empty value"),
        ("fit-rho-plot", ("fit-rho", "--plot", ""), "--plot: got an empty value"),
        ("plot-o", ("plot", "r.h5", "-o", ""), "-o/--output: got an empty value"),
        ("report-results", ("report", ""), "RESULTS: got an empty value"),
        ("replay-config", ("replay", "x.ulg", "--config", ""), "--config: got an empty value"),
        ("export-csv", ("export", "r.h5", "--csv", ""), "--csv: got an empty value"),
        ("copy-dest", ("config", "copy", "paper", ""), "DEST: got an empty value"),
    ]:
        add(Case(f"empty-{id}", args, expect))
    # "-" made a file named "-"; a newline in a name made a file and a message of two lines.
    for id, args, expect in [
        ("simulate-o-dash", ("simulate", "-o", "-"), "-o/--output: got '-' (standard input"),
        ("epsilon-o-dash", ("epsilon", "-o", "-"), "-o/--output: got '-'"),
        ("config-dash", ("acai", "-"), "CONFIG: got '-'"),
        ("simulate-o-newline", ("simulate", "-o", "a\nb.h5"), "'a\\nb.h5', which holds a control"),
        ("fit-rho-o-escape", ("fit-rho", "-o", "\x1b[31m.h5"), "-o/--output: got '\\x1b[31m.h5'"),
        ("replay-config-tab", ("replay", "x.ulg", "--config", "a\tb"), "--config: got 'a\\tb'"),
    ]:
        add(Case(f"odd-name-{id}", args, expect))
    # A trailing / names a folder: plot and report took Path(-o), which drops it, and wrote a
    # file named after the folder; an existing folder is refused as every one-file output is.
    sim = write_hdf5("r.h5", "simulation")
    for command in ("plot", "report"):
        add(Case(f"{command}-o-new-folder", (command, "r.h5", "-o", "new/"), "new/ ends in /",
                 setup=sim))  # fmt: skip
        add(Case(f"{command}-o-folder", (command, "r.h5", "-o", "figs/"), "figs is a directory",
                 setup=lambda f, sim=sim: (sim(f), make_dirs("figs")(f))))  # fmt: skip
    add(config_case("no-airframe", "sim: {dt: 0.001}\n", "airframe", "acai"))
    add(Case("config-missing", ("acai", "nope.yaml"), "nope.yaml"))
    add(Case("config-directory", ("acai", "d.yaml"), "d.yaml", setup=make_dirs("d.yaml")))
    add(Case("config-packaged-unknown", ("acai", "nonsuch"), "nonsuch"))
    # ---- long and deep values: messages stay short, lists are measured before their items
    add(airframe_case("inertia-200k", "airframe.inertia", inertia=[0] * 200_000))
    add(airframe_case("rotors-200k", "airframe.rotors", rotors=[0] * 200_000))
    add(
        airframe_case(
            "rotors-40", "airframe.rotors", rotors=[{"angle": 9 * i, "spin": 1} for i in range(40)]
        )
    )
    add(airframe_case("rotors-empty", "airframe.rotors", rotors=[]))
    add(  # 16 rotors are allowed, the default multilinear surrogate takes 12 (C++ threw)
        airframe_case(
            "surrogate-16-rotors",
            "assessment.rho_fit",
            "simulate",
            rotors=[{"angle": 22.5 * i, "spin": 1 - 2 * (i % 2)} for i in range(16)],
        )
    )
    add(airframe_case("rotors-mapping", "airframe.rotors", rotors={"a": 1}))
    add(airframe_case("name-long", "airframe.name", name=["x" * 100_000]))
    add(airframe_case("mass-long-string", "airframe.mass", mass="9" * 100_000))
    # Finite values that overflow the model: m g, 1/m, 1/J (a C++ "G: must be finite" traceback)
    add(airframe_case("mass-1e308", "airframe.mass: 1e+308 overflows", mass=1e308))
    add(airframe_case("mass-1e-320", "airframe.mass: 1e-320 overflows", mass=1e-320))
    add(airframe_case("inertia-1e-320", "airframe.inertia: [1e-320", inertia=[1e-320, 1, 1]))
    add(airframe_case("mass-negative", "airframe.mass", mass=-1.0))
    add(airframe_case("mass-list", "airframe.mass", mass=[0] * 20_000))
    add(airframe_case("gravity-zero", "airframe.gravity", gravity=0))
    add(airframe_case("inertia-short", "airframe.inertia", inertia=[1, 2]))
    add(airframe_case("inertia-nested", "airframe.inertia[0]", inertia=[[1], 2, 3]))
    add(
        airframe_case(
            "spin-2",
            "airframe.rotors[1].spin",
            rotors=[{"angle": 0, "spin": 1}, {"angle": 1, "spin": 2}],
        )
    )
    add(
        airframe_case(
            "f-max-below-min",
            "airframe.rotors[0].f_max",
            rotors=[{"angle": 0, "spin": 1, "f_min": 2, "f_max": 1}],
        )
    )
    add(
        airframe_case(
            "efficiency-1.5",
            "airframe.rotors[0].efficiency",
            rotors=[{"angle": 0, "spin": 1, "efficiency": 1.5}],
        )
    )
    add(
        airframe_case(
            "rotor-unknown-key",
            "airframe.rotors[0].colour",
            rotors=[{"angle": 0, "spin": 1, "colour": 1}],
        )
    )
    add(airframe_case("preset-unknown", "airframe.preset", preset="x" * 5000))
    add(
        config_case(
            "scenario-3-rotors",
            airframe_yaml(
                rotors=[{"angle": a, "spin": s} for a, s in ((0, 1), (120, -1), (240, 1))]
            ),
            "airframe.rotors",
        )
    )
    # ---- assessment: sizes of the rho_T enumeration, meaningless ranges
    # The hexacopter: the paper quadrotor's hover model prunes to ~10 s even at N = 40.
    add(config_case("N-40-scenario", hexa_yaml(assessment={"N": 40}), "assessment.N"))
    add(config_case("N-20-scenario", hexa_yaml(assessment={"N": 20}), "assessment.N"))
    add(sim_case("N-0", "assessment.N", assessment={"N": 0}))
    add(sim_case("N-fraction", "assessment.N", assessment={"N": 8.5}))
    add(sim_case("T-zero", "assessment.T", assessment={"T": 0}))
    add(sim_case("T-huge", "assessment.T", assessment={"T": 1e9}))
    add(sim_case("epsilon-zero", "assessment.epsilon", assessment={"epsilon": 0}))
    add(sim_case("epsilon-two", "assessment.epsilon", assessment={"epsilon": 2}))
    add(
        sim_case(
            "tolerance-one",
            "assessment.epsilon_trials.tolerance",
            assessment={"epsilon_trials": {"tolerance": 1}},
        )
    )
    add(
        sim_case(
            "trials-1e12",
            "assessment.epsilon_trials.trials",
            assessment={"epsilon": None, "epsilon_trials": {"trials": 10**12}},
        )
    )
    add(
        sim_case(
            "trial-rho-1e300",
            "assessment.epsilon_trials.rho",
            assessment={"epsilon_trials": {"rho": 1e300}},
        )
    )
    add(
        sim_case(
            "trial-rho-word",
            "assessment.epsilon_trials.rho",
            assessment={"epsilon_trials": {"rho": "big"}},
        )
    )
    add(
        config_case(
            "trial-steps-40",
            hexa_yaml(assessment={"epsilon": None, "epsilon_trials": {"steps": 40}}),
            "assessment.epsilon_trials.steps",
        )
    )
    add(
        sim_case(
            "coefficients-20k",
            "assessment.rho_fit.coefficients",
            assessment={"rho_fit": {"coefficients": [0] * 20_000}},
        )
    )
    add(
        sim_case(
            "family-unknown",
            "assessment.rho_fit.family",
            assessment={"rho_fit": {"family": "spline"}},
        )
    )
    add(
        sim_case(
            "fit-file-missing",
            "assessment.rho_fit.file",
            assessment={
                "rho_fit": {"family": "quadratic", "coefficients": None, "file": "nofit.h5"}
            },
        )
    )
    add(
        Case(
            "fit-file-text",
            ("simulate", "c.yaml"),
            "assessment.rho_fit.file",
            files={
                "c.yaml": paper_yaml(
                    assessment={
                        "rho_fit": {"family": "quadratic", "coefficients": None, "file": "fit.h5"}
                    }
                ),
                "fit.h5": "not hdf5\n",
            },
        )
    )
    add(
        Case(
            "epsilon-file-empty",
            ("simulate", "c.yaml"),
            "assessment.epsilon_file",
            files={
                "c.yaml": paper_yaml(assessment={"epsilon": None, "epsilon_file": "e.h5"}),
                "e.h5": "",
            },
        )
    )
    add(
        Case(
            "epsilon-file-truncated",
            ("simulate", "c.yaml"),
            "assessment.epsilon_file",
            files={"c.yaml": paper_yaml(assessment={"epsilon": None, "epsilon_file": "e.h5"})},
            setup=write_hdf5("e.h5", "epsilon", truncate=True),
        )
    )
    add(
        Case(
            "epsilon-file-wrong-kind",
            ("simulate", "c.yaml"),
            "assessment.epsilon_file",
            files={"c.yaml": paper_yaml(assessment={"epsilon": None, "epsilon_file": "e.h5"})},
            setup=write_hdf5("e.h5", "fit"),
        )
    )
    add(
        Case(
            "epsilon-file-no-datasets",
            ("simulate", "c.yaml"),
            "assessment.epsilon_file",
            files={"c.yaml": paper_yaml(assessment={"epsilon": None, "epsilon_file": "e.h5"})},
            setup=write_hdf5("e.h5", "epsilon"),
        )
    )
    # ---- faults
    add(
        sim_case(
            "fault-rotor-9", "faults[0].rotor", faults=[{"rotor": 9, "step": {"at": 1, "to": 0.5}}]
        )
    )
    add(
        sim_case(
            "fault-two-schedules",
            "faults[0]",
            faults=[{"rotor": 1, "step": {"at": 1, "to": 0.5}, "ramp": {"start": 1, "rate": 1}}],
        )
    )
    add(
        sim_case(
            "fault-k-1.5", "faults[0].points[0][1]", faults=[{"rotor": 1, "points": [[0, 1.5]]}]
        )
    )
    add(
        sim_case(
            "fault-times-decrease",
            "faults[0].points[1][0]",
            faults=[{"rotor": 1, "points": [[2, 1], [1, 0.5]]}],
        )
    )
    add(
        sim_case(
            "fault-points-20k", "faults[0].points", faults=[{"rotor": 1, "points": [0] * 20_000}]
        )
    )
    add(sim_case("faults-200k", "faults", faults=[1] * 200_000))
    add(
        sim_case(
            "fault-ramp-rate-0",
            "faults[0].ramp.rate",
            faults=[{"rotor": 1, "ramp": {"start": 1, "rate": 0}}],
        )
    )
    # ---- controller, noise, estimator
    add(sim_case("controller-type", "controller.type", controller={"type": "pid"}))
    add(sim_case("gains-short", "controller.gains.roll", controller={"gains": {"roll": [1]}}))
    add(sim_case("lqr-Q-length", "controller.lqr.Q", controller={"lqr": {"Q": [1, 2, 3]}}))
    add(
        sim_case(
            "noise-negative", "truth_noise.process_density", truth_noise={"process_density": -1}
        )
    )
    add(sim_case("estimator-R-zero", "estimator.R", estimator={"R": 0}))
    add(sim_case("estimator-P0-20k", "estimator.P0", estimator={"P0": [0] * 20_000}))
    # ---- options of epsilon
    eps = ("epsilon", "--quiet")
    for value in ("1e12", "1000000000000", "1" + "0" * 30, "0", "-5", "many"):
        add(Case(f"eps-trials-{value[:14]}", (*eps, "--trials", value), "--trials"))
    for value in ("2", "1", "0", "-0.1", "nan", "inf"):
        add(Case(f"tolerance-{value}", (*eps, "--tolerance", value), "--tolerance"))
    for value in ("1e300", "0", "-1", "nan", "inf"):
        add(Case(f"rho-{value}", (*eps, "--rho", value), "--rho"))
    for value in ("-1", str(2**70), "abc"):
        add(Case(f"eps-seed-{value[:8]}", (*eps, "--seed", value), "--seed"))
    add(Case("workers-0", (*eps, "--workers", "0"), "--workers"))
    add(Case("workers-1e6", (*eps, "--workers", "1000000"), "--workers"))
    add(Case("chunk-0", (*eps, "--chunk", "0"), "--chunk"))
    add(
        Case(
            "workers-and-scheduler",
            (*eps, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"),
            "--workers",
        )
    )
    add(Case("controller-unknown", (*eps, "--controller", "pid"), "--controller"))
    add(Case("eps-out-missing-dir", (*eps, "-o", "missing/dir/out.h5"), "-o/--output"))
    add(Case("eps-out-directory", (*eps, "-o", "d"), "-o/--output", setup=make_dirs("d")))
    add(Case("eps-out-exists", (*eps, "-o", "x.h5"), "--force", files={"x.h5": "keep"}))
    add(Case("eps-out-sys", (*eps, "-o", "/sys/out.h5"), "-o/--output"))
    add(Case("eps-out-proc", (*eps, "-o", "/proc/out.h5"), "-o/--output"))
    add(
        Case(
            "eps-scheduler-closed",
            (*eps, "--scheduler", "tcp://127.0.0.1:1"),
            "--scheduler",
            bound=DASK_BOUND,
        )
    )
    add(
        Case("eps-scheduler-silent", (*eps, "--scheduler", SILENT), "--scheduler", bound=DASK_BOUND)
    )
    add(Case("eps-scheduler-http", (*eps, "--scheduler", HTTP), "--scheduler", bound=DASK_BOUND))
    add(
        Case(
            "eps-scheduler-stalled",
            (*eps, "--scheduler", STALLED),
            "--scheduler",
            bound=DASK_BOUND,
        )
    )
    add(
        Case(
            "eps-scheduler-garbage",
            (*eps, "--scheduler", "not an address"),
            "--scheduler",
            bound=DASK_BOUND,
        )
    )
    add(
        Case(
            "eps-scheduler-port",
            (*eps, "--scheduler", "tcp://127.0.0.1:99999"),
            "--scheduler",
            bound=DASK_BOUND,
        )
    )
    # ---- options of fit-rho
    fit = ("fit-rho", "--quiet")
    for value in ("1e12", "1000000000000", "5", "-1"):
        add(Case(f"samples-{value[:14]}", (*fit, "--samples", value), "--samples"))
    add(Case("fit-seed-huge", (*fit, "--seed", str(2**70)), "--seed"))
    for value in ("0", "-2", "65"):
        add(Case(f"fit-steps-{value}", (*fit, "--steps", value), "--steps"))
    add(Case("fit-steps-hexa-20", (*fit, "hexa-pnpnpn", "--steps", "20"), "--steps"))
    for value in ("0", "-1", "nan", "inf", "1e9"):
        add(Case(f"fit-horizon-{value}", (*fit, "--horizon", value), "--horizon"))
    for lo, hi in (("1", "0"), ("-1", "2"), ("0.5", "0.5"), ("nan", "1"), ("0", "5e-324"),
                   ("0.3", "0.3000000000000001")):  # fmt: skip
        add(Case(f"k-range-{lo}-{hi}", (*fit, "--k-range", lo, hi), "--k-range"))
    add(Case("folds-1", (*fit, "--folds", "1"), "--folds"))
    add(Case("folds-1000", (*fit, "--folds", "1000"), "--folds"))
    add(Case("grid-levels-1", (*fit, "--grid-levels", "1"), "--grid-levels"))
    add(Case("grid-levels-100", (*fit, "--grid-levels", "100"), "--grid-levels"))
    add(Case("fit-out-missing-dir", (*fit, "-o", "missing/out.h5"), "-o/--output"))
    add(Case("fit-plot-missing-dir", (*fit, "--plot", "missing/fit.png"), "--plot"))
    add(Case("fit-out-sys", (*fit, "-o", "/sys/out.h5"), "-o/--output"))
    add(
        Case("fit-scheduler-silent", (*fit, "--scheduler", SILENT), "--scheduler", bound=DASK_BOUND)
    )
    add(Case("fit-scheduler-http", (*fit, "--scheduler", HTTP), "--scheduler", bound=DASK_BOUND))
    # ---- options of rho-convergence
    conv = ("rho-convergence", "--quiet")
    for value in ("40", "0", "-3", "1000000"):  # the hexacopter: the quadrotor's N = 40 runs
        add(Case(f"max-steps-{value}", (*conv, "hexa-pnpnpn", "--max-steps", value), "--max-steps"))
    for value in ("0", "nan", "inf", "1e300"):
        add(Case(f"conv-horizon-{value}", (*conv, "--horizon", value), "--horizon"))
    # ---- simulate and plot outputs, plot inputs
    add(Case("sim-out-missing-dir", ("simulate", "-o", "missing/dir/out.h5"), "-o/--output"))
    add(Case("sim-out-directory", ("simulate", "-o", "d"), "-o/--output", setup=make_dirs("d")))
    add(Case("sim-out-exists", ("simulate", "-o", "x.h5"), "--force", files={"x.h5": "keep"}))
    add(Case("sim-out-default-exists", ("simulate",), "--force", files={"paper.h5": "keep"}))
    add(Case("sim-out-sys", ("simulate", "-o", "/sys/out.h5"), "-o/--output"))
    add(Case("sim-seed-negative", ("simulate", "--seed", "-1"), "--seed"))
    add(Case("sim-seed-huge", ("simulate", "--seed", str(2**70)), "--seed"))
    add(Case("plot-text", ("plot", "r.h5"), "r.h5", files={"r.h5": "hello\n"}))
    add(Case("plot-empty", ("plot", "r.h5"), "r.h5", files={"r.h5": ""}))
    add(
        Case(
            "plot-truncated",
            ("plot", "r.h5"),
            "r.h5",
            setup=write_hdf5("r.h5", "simulation", truncate=True),
        )
    )
    add(Case("plot-wrong-kind", ("plot", "r.h5"), "r.h5", setup=write_hdf5("r.h5", "epsilon")))
    add(Case("plot-no-kind", ("plot", "r.h5"), "r.h5", setup=write_hdf5("r.h5", None)))
    add(
        Case(
            "plot-missing-datasets",
            ("plot", "r.h5"),
            "r.h5",
            setup=write_hdf5("r.h5", "simulation"),
        )
    )
    add(Case("plot-missing", ("plot", "none.h5"), "none.h5"))
    add(Case("plot-directory", ("plot", "d"), "d", setup=make_dirs("d")))
    add(
        Case(
            "plot-out-missing-dir",
            ("plot", "r.h5", "-o", "missing/r.png"),
            "-o/--output",
            setup=write_hdf5("r.h5", "simulation"),  # a results file: input is checked first
        )
    )
    add(Case("plot-dpi", ("plot", "r.h5", "--dpi", "5"), "--dpi", files={"r.h5": ""}))
    # ---- other commands
    add(Case("acai-failures", ("acai", "--failures", "triple"), "--failures"))
    add(Case("acai-give-up", ("acai", "--give-up", "roll"), "--give-up"))
    add(Case("config-copy-unknown", ("config", "copy", "nonsuch"), "nonsuch"))
    add(Case("config-copy-missing-dir", ("config", "copy", "paper", "missing/p.yaml"), "DEST"))
    add(
        Case(
            "config-copy-exists",
            ("config", "copy", "paper"),
            "--force",
            files={"paper.yaml": "keep"},
        )
    )
    add(Case("unknown-command", ("fly",), "fly"))
    return c


CASES = cases()


# ---------------------------------------------------------------- servers that are not Dask


def _serve_silently(sock: socket.socket, held: list[socket.socket]) -> None:
    while True:
        try:
            conn, _ = sock.accept()
        except OSError:
            return
        held.append(conn)  # accept, then say nothing


def _serve_stalled(ready: threading.Event, address: list[str]) -> None:
    """A Dask comm that completes the handshake, then never answers (a stalled scheduler)."""
    from distributed.comm import listen

    async def handler(comm) -> None:
        await asyncio.sleep(3600)

    async def serve() -> None:
        listener = listen("tcp://127.0.0.1:0", handler)
        await listener.start()
        address.append(listener.contact_address)
        ready.set()
        await asyncio.sleep(3600)

    asyncio.run(serve())


@pytest.fixture(scope="module")
def servers():
    silent = socket.socket()
    silent.bind(("127.0.0.1", 0))
    silent.listen(16)
    held: list[socket.socket] = []
    threading.Thread(target=_serve_silently, args=(silent, held), daemon=True).start()
    web = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    ready, stalled = threading.Event(), []
    threading.Thread(target=_serve_stalled, args=(ready, stalled), daemon=True).start()
    assert ready.wait(30)
    yield {
        SILENT: f"tcp://127.0.0.1:{silent.getsockname()[1]}",
        HTTP: f"tcp://127.0.0.1:{web.server_address[1]}",
        STALLED: stalled[0],
    }
    web.shutdown()
    silent.close()
    for conn in held:
        conn.close()


# ---------------------------------------------------------------- running the cases


@dataclass(frozen=True)
class Outcome:
    code: int
    stdout: str
    stderr: str
    seconds: float
    before: frozenset[str]
    after: frozenset[str]


def tree(folder: Path) -> frozenset[str]:
    return frozenset(str(p.relative_to(folder)) for p in folder.rglob("*"))


def run_case(case: Case, folder: Path, servers: dict[str, str]) -> Outcome:
    folder.mkdir(parents=True)
    for name, content in case.files.items():
        path = folder / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    if case.setup is not None:
        case.setup(folder)
    before = tree(folder)
    args = [servers.get(a, a) for a in case.args]
    env = {**os.environ, "COLUMNS": "200"}  # warnings visible: one on stderr fails the case
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "quadcap", *args],
            cwd=folder,
            capture_output=True,
            text=True,
            errors="replace",
            env=env,
            stdin=subprocess.DEVNULL,
            timeout=case.bound + 30,
        )
        code, out, err = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        code, out, err = -9, str(exc.stdout or ""), str(exc.stderr or "") + "\n(killed: timeout)"
    return Outcome(code, out, err, time.perf_counter() - start, before, tree(folder))


@pytest.fixture(scope="module")
def outcomes(request, servers, tmp_path_factory) -> dict[str, Future[Outcome]]:
    """Every selected case started at once on a two-process pool (the machine has 2 cores)."""
    selected = {
        item.callspec.params["case"].id
        for item in request.session.items
        if item.module is request.module
        and hasattr(item, "callspec")
        and "case" in item.callspec.params
    }
    root = tmp_path_factory.mktemp("robustness")
    pool = ThreadPoolExecutor(max_workers=2)
    futures = {
        case.id: pool.submit(run_case, case, root / case.id, servers)
        for case in CASES
        if case.id in selected and not case.skip
    }
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def _param(case: Case) -> Any:
    """The Dask cases are slow: their wall-clock bound (a 3 s timeout plus Dask's import) is one
    a loaded machine exceeds."""
    return pytest.param(
        case, id=case.id, marks=pytest.mark.slow if case.bound == DASK_BOUND else ()
    )


@pytest.mark.sampled(4)
@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_refused_cleanly(case: Case, outcomes: dict[str, Future[Outcome]]) -> None:
    if case.skip:
        pytest.skip(case.skip)
    o = outcomes[case.id].result()
    lines = o.stderr.splitlines()
    assert "Traceback" not in o.stderr, o.stderr[-2000:]
    assert o.code == 2, (o.code, o.stderr[-2000:])
    assert len(lines) == 1, o.stderr[-2000:]
    assert lines[0].startswith("quadcap: error: "), lines[0]
    assert case.expect in lines[0], lines[0]
    assert len(re.sub(r"popen-gw\d+/", "", lines[0])) <= MAX_LINE, lines[0][:MAX_LINE]
    assert o.stdout == "", o.stdout[-500:]
    assert o.after == o.before, sorted(o.after ^ o.before)
    assert o.seconds < case.bound, o.seconds


def test_the_module_has_enough_cases():
    assert len(CASES) >= 100
    assert len({c.id for c in CASES}) == len(CASES)


# ---------------------------------------------------------------- the Python API


def test_numpy_scalars_are_numbers_everywhere(paper_data):
    """np.int64 / np.float32 / np.uint64 wherever a Python number is taken give the results of
    the same values as Python numbers (N and T included)."""
    from quadcap import epsilon, fitting, recovery, scenario
    from quadcap.config import airframe_preset, parse_config

    af = airframe_preset("paper")
    system = recovery.recovery_system(af)
    t32 = np.float32(0.8)
    assert recovery.recovery_degree(*system, t32, np.int64(8)) == recovery.recovery_degree(
        *system, float(t32), 8
    )
    assert recovery.airframe_recovery_degree(af, t32, np.int32(5)) == (
        recovery.airframe_recovery_degree(af, float(t32), 5)
    )
    assert len(recovery.convergence(af, (t32,), np.int64(3))) == 3

    data = copy.deepcopy(paper_data)
    data["sim"]["duration"] = 0.05
    with_numpy = copy.deepcopy(data)
    with_numpy["sim"]["duration"] = np.float64(0.05)
    with_numpy["sim"]["seed"] = np.uint64(2014)
    with_numpy["assessment"]["N"] = np.int64(8)
    with_numpy["airframe"]["inertia"] = np.array(data["airframe"]["inertia"])
    a, b = parse_config(data), parse_config(with_numpy)
    assert a.text == b.text  # the stored YAML: NumPy values became plain numbers
    assert (a.sim.steps, a.sim.seed, a.assessment.steps) == (b.sim.steps, b.sim.seed, 8)

    run_a, run_b = scenario.simulate(a, 5), scenario.simulate(b, np.int64(5))
    np.testing.assert_array_equal(run_a.result.x_hat, run_b.result.x_hat)

    kw = {"workers": 1, "chunk": 10, "rho": 0.5, "tolerance": 0.125}
    plain_run = epsilon.measure_epsilon(a, 40, 3, **kw)
    numpy_run = epsilon.measure_epsilon(
        a,
        np.int64(40),
        np.uint64(3),
        workers=np.int64(1),
        chunk=np.int32(10),
        rho=np.float32(0.5),
        tolerance=np.float32(0.125),
    )
    np.testing.assert_array_equal(plain_run.array("final_error"), numpy_run.array("final_error"))

    fit_kw = {"measure": "recovery", "k_range": (0.6, 1.0), "folds": 2}
    f1 = fitting.fit_airframe(af, samples=20, seed=1, horizon=0.5, steps=4, grid_levels=3, **fit_kw)
    f2 = fitting.fit_airframe(
        af,
        samples=np.int64(20),
        seed=np.int64(1),
        horizon=np.float64(0.5),
        steps=np.int64(4),
        grid_levels=np.int64(3),
        **fit_kw,
    )
    np.testing.assert_array_equal(f1.result.margin, f2.result.margin)


def test_a_cyclic_or_huge_mapping_from_python_is_refused(paper_data):
    from quadcap.config import parse_config
    from quadcap.schema import ConfigError

    cyclic = copy.deepcopy(paper_data)
    cyclic["sim"]["self"] = cyclic["sim"]
    with pytest.raises(ConfigError, match="nested deeper than 32 levels") as err:
        parse_config(cyclic)
    assert len(str(err.value)) < 120
    shared = [[0.0] * 1000] * 1000  # a million values through shared references
    wide = copy.deepcopy(paper_data)
    wide["faults"] = [{"rotor": 1, "points": shared}]
    with pytest.raises(ConfigError, match="values in all"):
        parse_config(wide)


def test_size_messages_name_the_option_and_the_right_override():
    from click.testing import CliRunner
    from quadcap import recovery
    from quadcap.cli import main
    from quadcap.config import airframe_preset
    from quadcap.schema import ConfigError

    args = ["rho-convergence", "hexa-pnpnpn", "--max-steps", "20", "--quiet"]
    text = CliRunner().invoke(main, args).stderr
    assert text.startswith("quadcap: error: --max-steps: 20 steps give a facet table of about")
    assert "--allow-large" in text and "allow_large" not in text
    with pytest.raises(ConfigError) as err:  # the library names its own parameters
        recovery.convergence(airframe_preset("hexa-pnpnpn"), (0.8,), 20)
    text = str(err.value)
    assert text.startswith("max_steps: 20 steps give a facet table of about")
    assert "pass `allow_large`" in text
    with pytest.raises(ConfigError) as err:
        recovery.recovery_table(airframe_preset("hexa-pnpnpn"), 0.8, 20, name="assessment.N")
    assert "allow" not in str(err.value)  # a config key has no override


@pytest.mark.parametrize(
    "args, config, expect",
    [
        (["fit-rho", "--samples", "999999"], None, "--samples: 999,999 samples take about"),
        (["epsilon", "--trials", "9999999", "-o", "e.h5"], None, "--trials: 9,999,999 trials"),
        (["simulate", "c.yaml", "-o", "s.h5"], {"trials": 9_999_999},
         "assessment.epsilon_trials.trials: 9,999,999 trials take about"),
    ],
    ids=["fit-rho-samples", "epsilon-trials", "config-trials"],
)  # fmt: skip
def test_runaway_samples_and_trials_are_refused_with_their_estimate(args, config, expect, tmp_path):
    """A fit of 999,999 samples (about 40 min) or 9,999,999 epsilon trials (7-20 min) is timed
    on its first samples or trials and refused with the estimate and the limit, before the
    rest; the option's override is named, a config key's way round it too."""
    if config is not None:
        text = dump({"airframe": {"preset": "paper"}, "assessment": {"epsilon_trials": config}})
        (tmp_path / "c.yaml").write_text(text)
    start = time.monotonic()
    proc = quadcap([*args, "--quiet"], tmp_path)
    line = one_line(proc, 2, expect)
    assert time.monotonic() - start < 30, "the estimate must come before the work"
    assert "limit 5 min" in line
    assert ("pass --allow-large" in line) == (config is None), line
    assert "`quadcap epsilon` and give assessment.epsilon_file" in line or config is None, line
    assert sorted(p.name for p in tmp_path.iterdir()) == (["c.yaml"] if config else [])


# ---------------------------------------------------------------- hostile environments
# Real limits (resource.setrlimit in the child), real concurrent processes and real signals;
# every wait is on a sign of progress (a file appearing, a process ending), never a fixed sleep.

QUADCAP = [sys.executable, "-m", "quadcap"]
LIMIT_BOUND = 120.0  # s for a run under a limit on a loaded machine (idle: a few seconds)


def limited(**limits: int) -> Callable[[], None]:
    """A preexec_fn that sets resource limits (RLIMIT_<name>: soft = hard) in the child."""

    def apply() -> None:
        for name, value in limits.items():
            resource.setrlimit(getattr(resource, f"RLIMIT_{name.upper()}"), (value, value))

    return apply


def quadcap(args: list[str], folder: Path, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*QUADCAP, *args],
        cwd=folder,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=LIMIT_BOUND,
        env={**os.environ, "COLUMNS": "200"},
        **kw,
    )


def one_line(proc: subprocess.CompletedProcess, code: int, expect: str) -> str:
    """The run ended with `code` (not a signal) and one error line containing `expect`."""
    lines = proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr
    assert proc.returncode == code, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("quadcap: error: "), proc.stderr[-2000:]
    # pytest-xdist's worker folder (popen-gwN/) in a temporary path is not the message's length
    assert expect in lines[0] and len(re.sub(r"popen-gw\d+/", "", lines[0])) <= MAX_LINE, lines[0]
    return lines[0]


def wait_for(condition: Callable[[], bool], what: str, bound: float = LIMIT_BOUND) -> None:
    deadline = time.monotonic() + bound
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory) -> tuple[Path, Path]:
    """(a synthetic .ulg log, its ulog2csv folder) and the replay config beside them."""
    sys.path.insert(0, str(Path(__file__).parent))
    from quadcap.config import parse_config
    from quadcap.scenario import simulate
    from quadcap.schema import read_yaml
    from synthetic_log import LogPlan, write_log

    folder = tmp_path_factory.mktemp("log")
    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = [{"rotor": 2, "step": {"at": 3.0, "to": 0.7}}]
    data["sim"]["duration"] = 6.0
    (folder / "px.yaml").write_text(yaml.safe_dump(data))
    return write_log(simulate(parse_config(data), seed=5), LogPlan(seed=2), folder)


def copies(ulg: Path, count: int, folder: Path) -> tuple[Path, Path]:
    """(a folder of `count` copies of the log, an empty output folder) in `folder`."""
    logs, out = folder / "logs", folder / "out"
    logs.mkdir()
    out.mkdir()
    for i in range(count):
        shutil.copy(ulg, logs / f"l{i:02d}.ulg")
    return logs, out


# ---- concurrent runs writing one output


def test_a_concurrent_run_never_replaces_the_file_without_force(tmp_path):
    """Run A passes its up-front check and starts writing (its temporary appears), is frozen,
    run B writes the same -o; A, resumed, must keep B's file and say so in one line."""
    # 30 s of flight stream for a second or more: A, seen writing, is stopped before its commit
    # (with 2 s a loaded machine let A finish between the look and the SIGSTOP)
    (tmp_path / "s.yaml").write_text("airframe: {preset: paper}\nsim: {duration: 30}\n")
    args = ["simulate", "s.yaml", "-o", "same.h5", "--quiet"]
    a = subprocess.Popen(
        [*QUADCAP, *args, "--seed", "1"], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        wait_for(lambda: temporaries(tmp_path) != [], "run A's temporary")
        a.send_signal(signal.SIGSTOP)
        assert not (tmp_path / "same.h5").exists(), "A finished before it was stopped"
        b = quadcap([*args, "--seed", "2"], tmp_path)
        assert b.returncode == 0 and "wrote same.h5" in b.stdout, b.stderr
    finally:
        a.send_signal(signal.SIGCONT)
    out, err = a.communicate(timeout=LIMIT_BOUND)
    one_line(subprocess.CompletedProcess(a.args, a.returncode, out, err), 2, "-o/--output")
    assert "same.h5" in err and "--force" in err and "wrote" not in out
    with h5py.File(tmp_path / "same.h5") as f:
        assert f.attrs["seed"] == 2  # B's result survives
    assert temporaries(tmp_path) == []
    forced = quadcap([*args, "--seed", "3", "--force"], tmp_path)  # --force still replaces
    assert forced.returncode == 0, forced.stderr
    with h5py.File(tmp_path / "same.h5") as f:
        assert f.attrs["seed"] == 3


# ---- file-size limit (a full disk): one line naming the file, nothing left, no crash

FSIZE = 8_000  # bytes: every results file of these runs is larger


@pytest.mark.sampled(2)
@pytest.mark.parametrize(
    "args, output",
    [
        (["simulate", "paper", "-o", "out.h5", "--quiet"], "out.h5"),
        (["epsilon", "--trials", "3000", "--rho", "0.5", "-o", "out.h5", "--quiet"], "out.h5"),
        (["fit-rho", "--samples", "20", "--steps", "4", "-o", "out.h5", "--quiet"], "out.h5"),
        (["fit-rho", "--samples", "20", "--steps", "4", "--plot", "f.png", "--quiet"], "f.png"),
    ],
    ids=["simulate", "epsilon", "fit-rho", "fit-rho-plot"],
)
def test_a_file_size_limit_is_one_line(args, output, tmp_path):
    proc = quadcap(args, tmp_path, preexec_fn=limited(fsize=FSIZE))
    one_line(proc, 1, output)
    assert "File too large" in proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.sampled(2)
@pytest.mark.parametrize("workers", [None, "1", "2"], ids=["one-log", "3-logs-1", "3-logs-2"])
def test_a_file_size_limit_in_replay(workers, flight_log, tmp_path):
    ulg, _ = flight_log
    config = str(ulg.parent / "px.yaml")
    if workers is None:
        proc = quadcap(["replay", str(ulg), "--config", config, "-o", "r.h5"], tmp_path,
                       preexec_fn=limited(fsize=FSIZE))  # fmt: skip
        one_line(proc, 1, "r.h5: File too large")
        assert list(tmp_path.iterdir()) == []
        return
    logs, out = copies(ulg, 3, tmp_path)
    args = ["replay", str(logs), "--config", config, "-o", str(out), "--workers", workers]
    proc = quadcap(args, tmp_path, preexec_fn=limited(fsize=FSIZE))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    errors = proc.stderr.splitlines()
    assert len(errors) == 3 and all("File too large" in e for e in errors), errors
    assert sorted(p.name for p in out.iterdir()) == ["events.csv", "rotor-health.csv"]  # errors


@pytest.mark.parametrize(
    "log",
    [
        "synthetic-ulg",
        pytest.param("px4-export", marks=pytest.mark.shared_data("px4-quadx-rotor-faults")),
    ],
)
def test_no_byte_can_be_written_in_replay(log, flight_log, tmp_path):
    """A file-size limit of one byte: not even HDF5's superblock reaches the file, and HDF5
    reads back space it allocated for the string labels. It was handed the reader's stale
    buffer, and freed the garbage in it (SIGSEGV in the real ulog2csv export's replay)."""
    if log == "synthetic-ulg":
        args = [str(flight_log[0]), "--config", str(flight_log[0].parent / "px.yaml")]
    else:
        args = [str(REAL_LOG), "--config", "px4-quadx"]
    proc = quadcap(["replay", *args, "-o", "r.h5"], tmp_path, preexec_fn=limited(fsize=1))
    one_line(proc, 1, "r.h5: File too large")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (root only, where mounting is allowed): a full disk, ENOSPC."""
    if not ROOT or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    folder = tmp_path / "disk"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)],
                             capture_output=True)  # fmt: skip
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.decode(errors='replace')}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


@pytest.mark.parametrize(
    "args, output",
    [
        (["epsilon", "--trials", "20000", "--rho", "0.5", "-o", "out.h5", "--quiet"], "out.h5"),
        (["fit-rho", "--samples", "20", "--steps", "4", "--plot", "f.png", "--quiet"], "f.png"),
    ],
    ids=["epsilon", "fit-rho-plot"],
)
def test_a_full_disk_is_one_line(args, output, small_disk):
    filler = small_disk / "filler"  # leaves 64 KiB
    filler.write_bytes(bytes((1 << 20) - (64 << 10)))
    proc = quadcap(args, small_disk)
    one_line(proc, 1, f"{output}: No space left on device")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]


# ---- memory limit: std::bad_alloc and MemoryError are one line

MEMORY = 1_500_000_000  # bytes of address space (the interpreter and libraries take ~0.7 GB)


@pytest.mark.parametrize(
    "args, code, expect",
    [
        pytest.param(  # the octocopter's table fills 1.5 GB first: 10-20 s
            ["fit-rho", "octo-scenario", "--steps", "8", "--allow-large", "--quiet"],
            1,
            "memory",
            marks=pytest.mark.slow,
        ),
        (["epsilon", "--trials", "10000000", "--rho", "0.5", "--quiet"], 2, "--trials"),
    ],
    ids=["fit-rho-bad-alloc", "epsilon-trials"],
)
def test_a_memory_limit_is_one_line(args, code, expect, tmp_path):
    """std::bad_alloc on the core's threads is "out of memory"; the epsilon trials' storage is
    estimated against the limit and refused before the run."""
    proc = quadcap(args, tmp_path, preexec_fn=limited(**{"as": MEMORY}))
    one_line(proc, code, expect)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.sampled(4)  # 250 MB by default
@pytest.mark.parametrize("megabytes", [250, 300, 400, 500])
def test_blas_under_a_memory_limit_completes_or_is_one_line(megabytes, tmp_path):
    """The hexacopter's fit under a few hundred MB of address space: OpenBLAS's thread pool
    used to retry its allocations for minutes on the main thread (holding the GIL, so SIGTERM
    was ignored); with one thread, its work buffer still could not be had at 300-400 MB, where
    it printed its own message and exited, or retried for minutes (fitting.claim_blas_buffers);
    at 250 MB the facet table's threads could not start (std::system_error)."""
    proc = quadcap(["fit-rho", "hexa-scenario", "--samples", "30", "--quiet"], tmp_path,
                   preexec_fn=limited(**{"as": megabytes * 1_000_000}))  # fmt: skip
    if proc.returncode != 0:
        one_line(proc, 1, "out of memory")
    assert "OpenBLAS" not in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    "args, megabytes",
    [
        (["acai", "octo", "--failures", "double"], 120),  # OpenBLAS's message at NumPy's load
        (["simulate", "-o", "s.h5", "--quiet"], 200),  # SciPy's OpenBLAS spun as it loaded
        (["plot", "sim.h5", "-o", "p.png"], 310),  # NumPy's first LAPACK call (matplotlib)
        (["report", "sim.h5", "-o", "r.html"], 260),  # SIGSEGV in HDF5's H5AC_create
    ],
    ids=["acai-120MB", "simulate-200MB", "plot-310MB", "report-260MB"],
)
def test_every_command_under_a_tight_memory_limit_is_one_line(args, megabytes, results_files,
                                                              tmp_path):  # fmt: skip
    shutil.copy(results_files["simulation"], tmp_path / "sim.h5")
    proc = quadcap(args, tmp_path, preexec_fn=limited(**{"as": megabytes * 1_000_000}))
    assert "OpenBLAS" not in proc.stderr and proc.returncode >= 0, proc.stderr
    if proc.returncode != 0:
        one_line(proc, 1, "out of memory")
        assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.h5"]


def test_the_enumeration_guard_sees_the_memory_limit(tmp_path):
    proc = quadcap(["fit-rho", "octo-scenario", "--steps", "8", "--quiet"], tmp_path,
                   preexec_fn=limited(**{"as": MEMORY}))  # fmt: skip
    one_line(proc, 2, "--steps")


LIMITED_START = """
import os, resource, sys
size = int(open("/proc/self/statm").read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
resource.setrlimit(resource.RLIMIT_AS, (size + int(sys.argv[1]),) * 2)
sys.argv = ["quadcap", *sys.argv[2:]]
from quadcap.__main__ import run
run()
"""


@pytest.mark.parametrize("margin", [2_000_000, 15_000_000], ids=["2MB", "15MB"])
def test_memory_for_the_libraries_themselves_is_one_line(margin, tmp_path):
    """The address space of the starting interpreter plus a few MB: the command line's own
    imports (a MemoryError) or a compiled library the loader cannot map (NumPy's or h5py's
    ImportError, "failed to map segment") ended in a traceback."""
    proc = subprocess.run(
        [sys.executable, "-c", LIMITED_START, str(margin), "fit-rho", "hexa-ppnnpn", "--samples",
         "30", "--steps", "3", "-o", "f.h5", "--quiet"],
        cwd=tmp_path, capture_output=True, text=True, timeout=LIMIT_BOUND,
    )  # fmt: skip
    one_line(proc, 1, "out of memory")
    assert list(tmp_path.iterdir()) == []


# ---- signals after the commit point, and hang-ups


def test_a_signal_ends_a_run_blocked_on_a_full_stdout(tmp_path):
    """simulate --json with stdout a pipe nobody reads, already full: once its file is in
    place it blocks printing; SIGTERM must still end it at once, saying the file is complete."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    with contextlib.suppress(BlockingIOError):
        while True:
            os.write(write_end, b"x" * 65536)
    os.set_blocking(write_end, True)
    proc = subprocess.Popen(
        [*QUADCAP, "simulate", "paper", "--json", "-o", "out.h5", "--seed", "1"],
        cwd=tmp_path, stdout=write_end, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    os.close(write_end)
    try:
        wait_for(lambda: (tmp_path / "out.h5").exists(), "the results file")
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
        assert time.monotonic() - sent < 5.0
    finally:
        os.close(read_end)
    assert proc.returncode == 130, err
    assert err.strip() == "quadcap: interrupted after writing out.h5 (complete)", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


SWALLOWED = """
import os, signal, weakref
from quadcap import interrupt
interrupt.install()
class Held: pass
held = Held()
# importlib's module-lock clean-up is such a callback: a signal landing in it was printed as
# "Exception ignored" and forgotten, and epsilon then ran to the end and exited 0
ref = weakref.ref(held, lambda _: os.kill(os.getpid(), signal.SIGINT))
del held
print(interrupt.swallowed())
"""


def test_a_signal_python_cannot_raise_is_kept_quietly(tmp_path):
    proc = subprocess.run([sys.executable, "-c", SWALLOWED], capture_output=True, text=True,
                          timeout=LIMIT_BOUND, cwd=tmp_path)  # fmt: skip
    assert proc.stdout.strip() == "True" and proc.stderr == "", proc.stderr


def test_sighup_is_an_interruption(tmp_path):
    (tmp_path / "long.yaml").write_text(
        "airframe: {preset: paper}\nsim: {duration: 2000}\nassessment: {epsilon: 0.4, N: 4}\n"
    )
    proc = subprocess.Popen([*QUADCAP, "simulate", "long.yaml", "--quiet", "-o", "out.h5"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    wait_for(lambda: temporaries(tmp_path) != [], "the temporary results file")
    proc.send_signal(signal.SIGHUP)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err.strip() == "quadcap: interrupted", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.yaml"]


def children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(c) for c in text.split()]


def gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state == "Z"


def test_sighup_during_a_replay_of_many_logs_leaves_nothing(flight_log, tmp_path):
    ulg, _ = flight_log
    logs, out = copies(ulg, 12, tmp_path)
    args = ["replay", str(logs), "--config", str(ulg.parent / "px.yaml"), "-o", str(out),
            "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen([*QUADCAP, *args], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    wait_for(lambda: any(p.name.endswith(".staged") for p in out.iterdir()), "a staged file")
    workers = children(proc.pid)
    proc.send_signal(signal.SIGHUP)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and err.strip() == "quadcap: interrupted", err
    assert list(out.iterdir()) == []
    wait_for(lambda: all(gone(w) for w in workers), "the workers to end", bound=10)


# ---- replay inputs


def damaged_csv(source: Path, folder: Path, how: str) -> Path:
    """A copy of a ulog2csv folder with one kind of damage."""
    log = folder / how
    shutil.copytree(source, log)
    for path in log.glob("*.csv"):
        lines = path.read_text().splitlines()
        head, rows = lines[0], [r.split(",") for r in lines[1:]]
        names = head.split(",")
        if how == "jump":  # every topic's clock jumps by 1e15 us halfway
            for r in rows[len(rows) // 2 :]:
                for j, n in enumerate(names):
                    if n in ("timestamp", "timestamp_sample"):
                        r[j] = str(int(r[j]) + 10**15)
        elif how == "burst" and "angular_velocity" in path.name:  # rates in 1 us bursts of 10
            for i, r in enumerate(rows):
                r[0] = r[1] = str(20_000_000 + (i // 10) * 4000 + i % 10)
        elif how == "nan-z" and "local_position" in path.name:
            for r in rows:
                r[names.index("z")] = "nan"
        elif how in ("inf-z-sparse", "nan-z-sparse") and "local_position" in path.name:
            for r in rows[::7]:  # every 7th sample
                r[names.index("z")] = how[:3]
        elif how == "inf-pwm" and "actuator_outputs" in path.name:  # one sample
            rows[len(rows) // 2][names.index("output[1]")] = "inf"
        elif how == "header-only" and "land_detected" in path.name:
            rows = []
        elif how == "rate-1e30" and "angular_velocity" in path.name:  # one flipped sample
            rows[len(rows) // 2][names.index("xyz[0]")] = "1e30"
        elif how == "nan-rates" and "angular_velocity" in path.name:  # a block of NaN
            for r in rows[len(rows) // 3 : len(rows) // 2]:
                r[names.index("xyz[0]")] = "nan"
        path.write_text("\n".join([head, *(",".join(r) for r in rows)]) + "\n")
    return log


@pytest.mark.sampled(2)
@pytest.mark.parametrize(
    "how, expect",
    [
        ("jump", "rows"),
        ("burst", "median step"),
        ("nan-z", "vehicle_local_position"),
        ("inf-z-sparse", "vehicle_local_position field z is infinite at"),
        ("inf-pwm", "actuator_outputs field output[1] is not finite at"),
        ("header-only", "vehicle_land_detected"),
        ("nan-rates", "vehicle_angular_velocity field xyz[0] is not finite at"),
        ("rate-1e30", "vehicle_angular_velocity field xyz[0] is 1e+30 rad/s at"),
    ],
)
def test_a_damaged_log_is_one_line(how, expect, flight_log, tmp_path):
    _, csv = flight_log
    log = damaged_csv(csv, tmp_path, how)
    proc = quadcap(["replay", str(log), "--config", str(csv.parent / "px.yaml"), "-o", "r.h5"],
                   tmp_path)  # fmt: skip
    assert how in one_line(proc, 2, expect)
    assert not (tmp_path / "r.h5").exists() and temporaries(tmp_path) == []


@pytest.mark.parametrize(
    "how, expect",
    [
        ("char", "parameter 'COM_CPU_M' holds '\\x00\\x00B', not a number"),
        ("bytes", "parameter 'CPU_MX' holds b'\\x00\\x00\\xb4B', not a number"),
        ("header", "not a readable ULog file"),
    ],
)
@pytest.mark.shared_data("rflymad-hil-motor-failure/TestCase_1_2000000000.ulg")
def test_a_damaged_ulog_is_one_line_and_no_warning(how, expect, tmp_path, monkeypatch):
    """A parameter whose type field is damaged (a float read as text or bytes: a traceback from
    float()), and a file pyulog cannot parse (it left its handle open: a ResourceWarning with
    warnings shown). The key keeps its length, so the file's layout holds."""
    data = RFLYMAD_LOG.read_bytes()
    key = {"char": b"char[4] COM_CPU_M", "bytes": b"uint8_t[4] CPU_MX"}.get(how)
    damaged = data.replace(b"float COM_CPU_MAX", key, 1) if key else data[:5]
    (tmp_path / "d.ulg").write_bytes(damaged)
    monkeypatch.setenv("PYTHONWARNINGS", "default")
    proc = quadcap(["replay", "d.ulg", "--config", "rflymad-hil", "-o", "r.h5"], tmp_path)
    assert "Warning" not in proc.stderr, proc.stderr
    one_line(proc, 2, expect)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.ulg"]


def test_a_diverging_filter_is_a_crash_without_warnings(tmp_path):
    """A measurement variance of 1e-320 drives the filter's estimate beyond floating point: the
    run is a crash at its time, as a diverging simulation is reported, and the summary's
    diagnosis of the huge d before it said nothing on stderr (a NumPy overflow warning in the
    spread of d_hat, diagnosis.faulty_rotors)."""
    text = "airframe: {preset: paper}\nsim: {duration: 0.3}\nestimator: {R: 1.0e-320}\n"
    (tmp_path / "c.yaml").write_text(text)
    proc = quadcap(["simulate", "c.yaml", "--quiet", "-o", "s.h5"], tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "(non-finite estimate)" in proc.stdout, proc.stdout


def test_sparse_nan_in_z_is_skipped(flight_log, tmp_path):
    """NaN is PX4's mark of an invalid estimate: those samples are skipped, the clock
    interpolates between the valid ones, and the replay completes (infinite ones are refused,
    test_a_damaged_log_is_one_line)."""
    _, csv = flight_log
    log = damaged_csv(csv, tmp_path, "nan-z-sparse")
    proc = quadcap(["replay", str(log), "--config", str(csv.parent / "px.yaml"), "-o", "r.h5",
                    "--quiet"], tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert (tmp_path / "r.h5").exists() and temporaries(tmp_path) == []


def test_a_trailing_slash_is_a_folder_for_one_log_too(flight_log, tmp_path):
    """replay LOG -o x/: a folder, as for several logs (written into when it exists, refused
    when it does not), never a file named x."""
    ulg = flight_log[0]
    config = str(ulg.parent / "px.yaml")
    proc = quadcap(["replay", str(ulg), "--config", config, "-o", "x/", "--quiet"], tmp_path)
    one_line(proc, 2, "-o/--output: folder x/ does not exist")
    assert list(tmp_path.iterdir()) == []


def test_acai_of_16_rotors_needs_no_surrogate(tmp_path):
    """The multilinear surrogate's 12-rotor limit is the runs' (simulate, replay): acai of the
    same 16-rotor config, assessment section and all, still reports."""
    rotors = "".join(f"    - {{angle: {22.5 * i}, spin: {1 - 2 * (i % 2)}}}\n" for i in range(16))
    (tmp_path / "c.yaml").write_text(
        "airframe:\n  mass: 3\n  inertia: [0.1, 0.1, 0.2]\n  rotor_defaults: {arm: 0.5, k_mu: "
        f"0.02, f_min: 0, f_max: 5}}\n  rotors:\n{rotors}assessment: {{epsilon: 0.4, N: 2}}\n"
    )
    proc = quadcap(["acai", "c.yaml"], tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


RFLYMAD_LOG = RFLYMAD / "TestCase_1_2000000000.ulg"


@pytest.mark.shared_data("rflymad-hil-motor-failure/TestCase_1_2000000000.ulg")
def test_a_log_start_beyond_any_date_is_no_date(tmp_path):
    """A ULog header whose start timestamp is 2^64 - 1 us: the UTC start (GPS time less the
    boot time since the start) lies beyond datetime's years, a ValueError traceback."""
    data = bytearray(RFLYMAD_LOG.read_bytes())  # with GPS: vehicle_gps_position.time_utc_usec
    data[8:16] = (2**64 - 1).to_bytes(8, "little")  # the header's timestamp field
    (tmp_path / "l.ulg").write_bytes(bytes(data))
    proc = quadcap(["replay", "l.ulg", "--config", "rflymad-hil", "-o", "r.h5", "--quiet"],
                   tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "l.ulg", "r-events.csv", "r-rotor-health.csv", "r.h5"
    ]  # fmt: skip


@pytest.mark.parametrize("workers", ["1", "2"])
def test_one_bad_log_is_its_row_and_the_others_are_written(workers, flight_log, tmp_path):
    ulg, csv = flight_log
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(ulg, logs / "a.ulg")
    shutil.copy(ulg, logs / "c.ulg")
    (logs / "b.ulg").write_bytes(b"ULog" + bytes(300))  # not a readable log
    bad = damaged_csv(csv, tmp_path, "jump")
    out = tmp_path / "out"
    out.mkdir()
    args = ["replay", *sorted(map(str, logs.iterdir())), str(bad), "--config",
            str(csv.parent / "px.yaml"), "-o", str(out), "--workers", workers]  # fmt: skip
    proc = quadcap(args, tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.splitlines()) == 2, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "a.h5",
        "c.h5",
        "events.csv",
        "rotor-health.csv",
    ]
    table = (out / "events.csv").read_text()
    assert "b.ulg" in table and "jump" in table


def test_a_killed_worker_is_its_logs_row(flight_log, tmp_path):
    from quadcap import replay as rp

    def killed(*args: Any) -> dict:
        os.kill(os.getpid(), signal.SIGKILL)
        return {}

    original = rp.replay_one
    try:
        rp.replay_one = killed  # type: ignore[assignment]
        rows = rp._in_processes([("a.ulg",), ("b.ulg",)], 2, None)
    finally:
        rp.replay_one = original
    assert [r["status"] for r in rows] == ["error", "error"]
    assert all("killed (SIGKILL)" in r["error"] for r in rows), rows


# ---- plot on damaged results files


@pytest.fixture(scope="module")
def results_files(tmp_path_factory, flight_log) -> dict[str, Path]:
    from quadcap import replay as rp
    from quadcap import scenario
    from quadcap.config import load_config, parse_config

    folder = tmp_path_factory.mktemp("results")
    data = copy.deepcopy(PAPER)
    data["sim"]["duration"] = 0.3
    scenario.simulate(parse_config(data), 1, output=folder / "sim.h5")
    ulg, _ = flight_log
    run = rp.replay(ulg, load_config(ulg.parent / "px.yaml"))
    rp.write_results(run, folder / "replay.h5")
    return {"simulation": folder / "sim.h5", "replay": folder / "replay.h5"}


def _drop(key: str) -> Callable[[h5py.File], None]:
    return lambda f: f.__delitem__(key)


def _replace(key: str, value: Any) -> Callable[[h5py.File], None]:
    def edit(f: h5py.File) -> None:
        del f[key]
        if isinstance(value, str) and value == "group":
            f.create_group(key)
        else:
            f[key] = value

    return edit


def _summary(text: str) -> Callable[[h5py.File], None]:
    return lambda f: f.attrs.__setitem__("summary", text)


DAMAGE = {
    "no-truth-x": ("simulation", _drop("truth/x")),
    "no-rho-true": ("simulation", _drop("assessment/rho_true")),
    "replay-no-command-f": ("replay", _drop("command/f")),
    "wrong-rows": ("simulation", _replace("estimate/k", np.zeros((5, 4)))),
    "wrong-columns": ("simulation", _replace("estimate/x", np.zeros((301, 3)))),
    "text-dataset": ("simulation", _replace("assessment/P", "text")),
    "group-as-dataset": ("simulation", _replace("truth", np.zeros(3))),
    "dataset-as-group": ("simulation", _replace("assessment/P", "group")),
    "time-as-group": ("simulation", _replace("time", "group")),
    "summary-not-json": ("simulation", _summary("{not json")),
    "summary-a-list": ("simulation", _summary("[1, 2]")),
    "summary-crash-text": ("simulation", _summary(json.dumps({"crash_time": "soon"}))),
    "replay-summary-events": ("replay", _summary(json.dumps({"events": [1]}))),
    "replay-summary-spans": ("replay", _summary(json.dumps({"hover_infeasible": [[1]]}))),
    "replay-smoothed-incomplete": ("replay", _drop("smoothed/rho_hat_fit")),
}


@pytest.mark.sampled(3)
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_plot_refuses_a_damaged_results_file(damage, results_files, tmp_path):
    kind, edit = DAMAGE[damage]
    path = tmp_path / f"{damage}.h5"
    shutil.copy(results_files[kind], path)
    with h5py.File(path, "r+") as f:
        edit(f)
    # report of a replay file read a smoothed series the reader had not checked (a KeyError)
    for command in ("plot", "report") if kind == "replay" else ("plot",):
        proc = quadcap([command, path.name], tmp_path)
        one_line(proc, 2, f"{damage}.h5")
        assert "damaged" in proc.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


OUT_OF_MEMORY_CASES = """
import errno
from quadcap.__main__ import _out_of_memory  # in a process of its own: it takes the signals
cases = [
    ImportError("FT2Font: PyType_Ready failed: MemoryError: <EMPTY MESSAGE>"),
    ImportError("libfoo.so: failed to map segment from shared object"),
    ImportError("No module named 'matplotlib'"),
    OSError(errno.ENOMEM, "Cannot allocate memory"),
    OSError(errno.ENOSPC, "No space left on device"),
]
for exc in cases:
    try:
        raise RuntimeError("while importing") from exc
    except RuntimeError as wrapped:
        print(int(_out_of_memory(exc)), int(_out_of_memory(wrapped)))
"""


def test_an_import_that_ran_out_of_memory_is_the_one_line():
    """How the entry point tells a library that could not load for want of memory from any
    other import failure, directly and as the cause of another error. CI under a 310 MB
    limit: matplotlib's ft2font module ran out in its initialisation, which CPython reports as
    an ImportError naming MemoryError only in its text, and the plot command ended in a
    traceback (test_every_command_under_a_tight_memory_limit_is_one_line[plot-310MB])."""
    proc = subprocess.run(
        [sys.executable, "-c", OUT_OF_MEMORY_CASES], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:-1] == ["1 1", "1 1", "0 0", "1 1", "0 0"]
