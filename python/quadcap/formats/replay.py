"""The results of `quadcap replay`: one HDF5 file per log (kind `replay`) and one CSV table of
the fault events of all logs.

HDF5, the simulation layout where it applies (quadcap.formats.simulation):

/time                      (N,) s of the log clock (PX4: since boot), dimension scale
/state, /rotor, /channel   dimension scales
/measured/x                (N, 8) the log's states on the clock (phi, theta, psi, h, p, q, r, v_h)
/estimate/x, /estimate/d, /estimate/k    the fault EKF's states, fault vector and k_hat
/estimate/k_std            (N, m) standard deviation of k_hat from the covariance of d (NaN:
                           held by the guard, or the first row)
/estimate/innovation       (N, 8) measured minus the filter's prior, state units (row 0 NaN)
/estimate/innovation_variance   (N, 8) the prior's variance plus R, squared state units
/smoothed/x, d, k, k_std   the fixed-interval (RTS) smoothed estimate and its k_hat, k_std
/smoothed/P, rho_hat_fit, rho_hat_exact, x_error   the assessment at the smoothed estimate
/command/f                 (N, m) rotor thrust commands from the logged ones, N
/command/logged            (N, m) the logged commands (PWM us or normalised), attribute `topic`
/setpoint/x                (N, 8) PX4's set-points in the state order, held (NaN: not logged)
/status/nav_state, /status/arming_state   vehicle_status, held (NaN: not logged)
/status/saturation         multirotor_motor_limits.saturation_status bits, held (NaN: not
                           logged)
/assessment/P, rho_hat_fit, rho_hat_exact
/assessment/x_error        (N, 8) x_hat - x_ref of P, yaw wrapped, state units: P's distance
                           is its norm (docs/method.md §9.6; files before it have none)
root attributes            kind, config, quadcap_version, seed (-1), created, summary (JSON),
                           the log's identity as log_file, log_format, log_sys_name,
                           log_ver_sw, log_ver_sw_release, log_start_time, log_truncated
/assessment attributes     as a simulation's

CSV (`events.csv`): one row per event; a log without events has one row with empty event
fields, a log that could not be assessed one row with its error. Columns: EVENT_COLUMNS; `kind`
is "fault" for a fault event (docs/method.md §9.5), "whole-flight loss" for a rotor whose
whole-flight health lies below 1 (§9.10).

CSV (`rotor-health.csv` beside `events.csv`, `<stem>-rotor-health.csv` beside
`<stem>-events.csv`): each rotor's whole-flight health over the steady flight, one row per
rotor and log (the summary's `rotor_health`); a log that could not be assessed one row with its
error. Columns: HEALTH_COLUMNS.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from quadcap.formats import hdf5, simulation

KIND = "replay"
MEASURED_X = "measured/x"
ESTIMATE_X, ESTIMATE_D, ESTIMATE_K = (
    simulation.ESTIMATE_X,
    simulation.ESTIMATE_D,
    simulation.ESTIMATE_K,
)
COMMAND_F, COMMAND_LOGGED = simulation.COMMAND_F, "command/logged"
P, RHO_FIT, RHO_EXACT = simulation.P, simulation.RHO_FIT, simulation.RHO_EXACT
ESTIMATE_K_STD = "estimate/k_std"
SETPOINT_X = "setpoint/x"
STATUS_NAV, STATUS_ARMING = "status/nav_state", "status/arming_state"
STATUS_SATURATION = "status/saturation"
ESTIMATE_INNOVATION = "estimate/innovation"
ESTIMATE_INNOVATION_VARIANCE = "estimate/innovation_variance"
SMOOTHED_X, SMOOTHED_D, SMOOTHED_K = "smoothed/x", "smoothed/d", "smoothed/k"
SMOOTHED_K_STD, SMOOTHED_P = "smoothed/k_std", "smoothed/P"
SMOOTHED_RHO_FIT, SMOOTHED_RHO_EXACT = "smoothed/rho_hat_fit", "smoothed/rho_hat_exact"
X_ERROR, SMOOTHED_X_ERROR = "assessment/x_error", "smoothed/x_error"
IDENTITY_PREFIX = "log_"
EVENT_COLUMNS = (
    "log",
    "status",
    "estimate",
    "kind",
    "rotor",
    "onset_s",
    "detected_s",
    "end_s",
    "ended",
    "health",
    "health_low",
    "health_high",
    "height_lost_m",
    "control_lost_s",
    "capability_min",
    "rho_hat_exact_min",
    "output",
    "error",
)


def write(
    path: str | Path,
    *,
    time: np.ndarray,
    arrays: dict[str, np.ndarray],
    command: np.ndarray,
    command_topic: str,
    identity: dict[str, Any],
    summary: dict[str, Any],
    assessment: dict[str, Any],
    rho_units: str,
    config_text: str,
) -> None:
    """Writes the layout above, atomically."""
    with hdf5.create(path, KIND, config_text=config_text, seed=None) as f:
        m = arrays[ESTIMATE_K].shape[1]
        simulation.Series(f, tuple(arrays), m, len(time), rho_units).append(time, arrays)
        units = "us (PWM)" if command_topic == "actuator_outputs" else "1 (normalised)"
        ds = hdf5.series(f["command"], "logged", command, units, dims=(f[hdf5.TIME], f["rotor"]))
        ds.attrs["topic"] = command_topic
        f["assessment"].attrs.update(assessment)
        for key, value in identity.items():
            f.attrs[IDENTITY_PREFIX + key] = "" if value is None else value
        f.attrs["summary"] = json.dumps(summary)


def _number(value: Any, null: bool = False) -> bool:
    return (value is None and null) or (
        isinstance(value, (int, float)) and not isinstance(value, bool)
    )


def _is_event(e: Any) -> bool:
    """A fault event of the summary as readers use it (rotor, onset, end, health)."""
    return (
        isinstance(e, dict)
        and isinstance(e.get("rotor"), int)
        and _number(e.get("onset"))
        and _number(e.get("end"), null=True)
        and isinstance(e.get("ended"), str)
        and _number(e.get("health"))
        and all(_number(e.get(k), null=True) for k in ("health_low", "health_high", "detected"))
    )


def _is_span(s: Any) -> bool:
    return isinstance(s, list) and len(s) == 2 and all(_number(v) for v in s)


# The smoothed estimate and its assessment (absent from a file of the causal estimate only).
simulation.TOGETHER[KIND] = (
    (SMOOTHED_X, SMOOTHED_D, SMOOTHED_K, SMOOTHED_K_STD, SMOOTHED_P, SMOOTHED_RHO_FIT,
     SMOOTHED_RHO_EXACT),
)  # fmt: skip
simulation.LAYOUTS[KIND] = (
    (MEASURED_X, ESTIMATE_X, ESTIMATE_K, ESTIMATE_K_STD, COMMAND_F, P, RHO_FIT, RHO_EXACT),
    {
        "airframe": (str,),
        "log": (dict,),
        "events": lambda v: isinstance(v, list) and all(_is_event(e) for e in v),
        "hover_infeasible": lambda v: isinstance(v, list) and all(_is_span(s) for s in v),
        "capability_min": simulation.NUMBER_OR_NULL,
        "rho_hat_exact_min": simulation.NUMBER_OR_NULL,
        "estimate": (str,),
        "control_lost": lambda v: v is None or (isinstance(v, dict) and _number(v.get("time"))),
    },
)
# The summary keys the events table (`event_rows`) reads: a file without them is damaged.
simulation.SUMMARY_REQUIRED[KIND] = (
    "estimate", "control_lost", "events", "capability_min", "rho_hat_exact_min",
)  # fmt: skip


def read(
    path: str | Path, option: str = "RESULTS", envelope: int | None = None
) -> simulation.Results:
    """A replay file read back (the simulation reader; `measured/x` instead of `truth/`)."""
    return simulation.read(path, option, kinds=(KIND,), envelope=envelope)


def event_rows(row: dict[str, Any]) -> list[dict[str, Any]]:
    """The table rows of one log's `replay.replay_one` result."""
    base = {"log": row["log"], "status": row["status"], "output": row.get("output") or ""}
    if row["status"] != "ok":
        return [{**base, "error": row["error"]}]
    s = row["summary"]
    lost = s["control_lost"]
    base.update(
        estimate=s["estimate"],
        control_lost_s=_rounded(lost and lost["time"]),
        capability_min=_rounded(s["capability_min"]),
        rho_hat_exact_min=_rounded(s["rho_hat_exact_min"]),
    )
    outputs = [
        {
            **base,
            "kind": "output",
            "rotor": e["rotor"],
            "onset_s": _rounded(e["onset"]),
            "end_s": _rounded(e["end"]),
            "ended": e["text"],
        }
        for e in s.get("output_events", [])
    ]
    if not s["events"] and not outputs:
        return [base]
    return outputs + [
        {
            **base,
            "kind": e.get("kind", "fault"),
            "rotor": e["rotor"],
            "onset_s": _rounded(e["onset"]),
            "detected_s": _rounded(e.get("detected")),
            "end_s": _rounded(e["end"]),
            "ended": e["ended"],
            **{key: _rounded(e[key]) for key in ("health", "health_low", "health_high")},
            "height_lost_m": _rounded(e.get("height_lost")),
        }
        for e in s["events"]
    ]


HEALTH_COLUMNS = (
    "log",
    "status",
    "estimate",
    "rotor",
    "health",
    "health_low",
    "health_high",
    "sigma",
    "cg_allowance_low",
    "cg_allowance_high",
    "cg_offset",
    "steady_s",
    "blocks",
    "relative_to",
    "whole_flight_loss",
    "output",
    "error",
)


def health_rows(row: dict[str, Any]) -> list[dict[str, Any]]:
    """The rotor-health table rows of one log's `replay.replay_one` result (none for a
    summary without `rotor_health`)."""
    base = {"log": row["log"], "status": row["status"], "output": row.get("output") or ""}
    if row["status"] != "ok":
        return [{**base, "error": row["error"]}]
    s = row["summary"]
    lost = {e["rotor"] for e in s["events"] if e.get("kind") == "whole-flight loss"}
    return [
        {
            **base,
            "estimate": s["estimate"],
            "rotor": h["rotor"],
            "health": _rounded(h["health"]),
            "health_low": _rounded(h["low"]),
            "health_high": _rounded(h["high"]),
            "sigma": _rounded(h["sigma"]),
            "cg_allowance_low": _rounded(h["allowance"][0]),
            "cg_allowance_high": _rounded(h["allowance"][1]),
            "cg_offset": h["cg_offset"],
            "steady_s": _rounded(h["steady_s"]),
            "blocks": h["blocks"],
            "relative_to": s.get("rotor_health_reference") or "",
            "whole_flight_loss": int(h["rotor"] in lost),
        }
        for h in s.get("rotor_health") or []
    ]


def write_rotor_health(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """The CSV table of every log's whole-flight rotor health, atomically."""
    _write_table(path, HEALTH_COLUMNS, [r for row in rows for r in health_rows(row)])


def _write_table(path: str | Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    """A CSV table of `rows` under `columns` (a missing cell is empty), atomically."""
    with hdf5.atomic_path(path) as tmp, open(tmp, "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)


def _rounded(value: float | None) -> float | str:
    """Times to the millisecond and health to 0.001 (the CSV is read by people); None: ""."""
    return "" if value is None else round(float(value), 3)


def write_events(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """The CSV table of every log's events, atomically."""
    _write_table(path, EVENT_COLUMNS, [r for row in rows for r in event_rows(row)])
