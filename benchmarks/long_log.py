"""The long synthetic PX4 log the replay benchmarks time (bench_replay, bench_smoother): the
px4-quadx hover scenario with rotor 2 stepping to 0.7 at 60 s, simulated at 1 kHz (seed 1)
and written as a ULog (tests/synthetic_log.py: body rates at 250 Hz), and the options both
benchmarks take."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from quadcap.config import Config, parse_config  # noqa: E402
from quadcap.scenario import Plan, plan, simulate  # noqa: E402
from quadcap.schema import packaged_config, read_yaml  # noqa: E402
from synthetic_log import LogPlan, write_log  # noqa: E402


def arguments() -> Any:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=4.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline-steps", type=int, default=1500)
    return ap.parse_args()


def long_log(minutes: float, folder: Path) -> tuple[Config, Plan, Path]:
    """(config, plan, ULog path) of a `minutes`-long flight written into `folder`."""
    data = read_yaml(packaged_config("px4-quadx"))
    data["sim"]["duration"] = minutes * 60
    data["faults"] = [{"rotor": 2, "step": {"at": 60.0, "to": 0.7}}]
    config = parse_config(data)
    ulg, _ = write_log(simulate(config, seed=1), LogPlan(seed=1), folder)
    return config, plan(config), ulg
