"""Synthetic PX4 logs with known truth for the tests: a `quadcap.scenario.simulate` run written
as a ULog file by the product's writer (`quadcap.formats.ulog`, the same one `quadcap simulate
--ulog` uses; written from the format's specification, independently of pyulog, which has to
read it back) and, through pyulog's own `ulog2csv`, as a CSV folder.
"""

from __future__ import annotations

from pathlib import Path

from quadcap.formats.ulog import (
    BOOT_OFFSET,
    PWM_DISARMED,
    LogPlan,
    Topic,
    normalised_from_thrust,
    pwm_from_thrust,
    quaternion_from_euler,
    quaternion_product,
    topics_from_run,
    write_ulog,
)

__all__ = [
    "BOOT_OFFSET",
    "PWM_DISARMED",
    "LogPlan",
    "Topic",
    "normalised_from_thrust",
    "pwm_from_thrust",
    "quaternion_from_euler",
    "quaternion_product",
    "topics_from_run",
    "write_log",
    "write_ulog",
]


def write_log(run, plan: LogPlan, directory: Path, name: str = "synthetic") -> tuple[Path, Path]:
    """(the .ulg file, its ulog2csv folder) of a simulated run."""
    from pyulog.ulog2csv import convert_ulog2csv

    topics = topics_from_run(run, plan)
    parameters: dict[str, float | int] = {}
    if plan.parameters:
        parameters = {
            "PWM_MAIN_MIN": int(plan.pwm[0]),
            "PWM_MAIN_MAX": int(plan.pwm[1]),
            "THR_MDL_FAC": float(plan.fac),
        }
    info = {"sys_name": "PX4", "ver_sw": "0123456789abcdef", "ver_hw": "SITL"}
    directory.mkdir(parents=True, exist_ok=True)
    ulg = write_ulog(directory / f"{name}.ulg", topics, parameters, info)
    csv = directory / f"{name}_csv"
    csv.mkdir(exist_ok=True)
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        convert_ulog2csv(str(ulg), None, str(csv), ",", None, None)
    return ulg, csv
