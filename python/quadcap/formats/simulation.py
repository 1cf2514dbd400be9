"""The results file of `quadcap simulate` (kind `simulation`).

/time                      (steps,) s, dimension scale; row i holds the state at t_i and
                           the command applied from t_i. Every series is chunked along time:
                           a run streams to its file a stretch of steps at a time.
/state, /rotor, /channel   dimension scales: state names, rotor numbers 1..m, d channels
/truth/x  /estimate/x      (steps, 8) phi, theta, psi, h, p, q, r, v_h (rad, m, rad/s, m/s)
/truth/k  /estimate/k      (steps, m) rotor health (1 = healthy)
/estimate/d                (steps, 4) fault estimate d_T, d_L, d_M, d_N (N, N m)
<group>/state_units, <group>/channel_units   beside each x and d: the unit of each column
                           (named in the series' `coordinates` attribute, an xarray coordinate)
/command/f                 (steps, m) rotor thrust commands, N
/assessment/P              (steps,) capability (paper eq. 26)
/assessment/rho_hat_fit, rho_hat_exact, rho_true   (steps,) in the measure's units
root attributes            kind, config, quadcap_version, seed, created, summary (JSON),
                           crash_time / crash_reason when the run crashed
/assessment attributes     measure, epsilon, epsilon_source, controller, capability_from,
                           fit_family, fit_source (and fit coefficients or grid)
"""

from __future__ import annotations

import contextlib
import json
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from quadcap import interrupt
from quadcap.airframe import FAULT_CHANNELS, FAULT_UNITS, STATE_UNITS, STATES
from quadcap.formats import hdf5
from quadcap.schema import ConfigError, describe

KIND = "simulation"
TRUTH_X, TRUTH_K = "truth/x", "truth/k"
ESTIMATE_X, ESTIMATE_D, ESTIMATE_K = "estimate/x", "estimate/d", "estimate/k"
COMMAND_F = "command/f"
P, RHO_FIT, RHO_EXACT, RHO_TRUE = (
    "assessment/P",
    "assessment/rho_hat_fit",
    "assessment/rho_hat_exact",
    "assessment/rho_true",
)
HEALTH_UNITS = "1 (rotor health, 1 = healthy)"


# The per-column units beside the series whose columns have units of their own.
COLUMN_UNITS = {"state_units": STATE_UNITS, "channel_units": FAULT_UNITS}


def layout(name: str, rotors: int) -> tuple[tuple[int, ...], str | None]:
    """The columns of a series by its name, and the label scale of those columns."""
    columns = {
        "x": ((len(STATES),), "state"),
        "k": ((rotors,), "rotor"),
        "d": ((len(FAULT_CHANNELS),), "channel"),
        "f": ((rotors,), "rotor"),
        "k_std": ((rotors,), "rotor"),
        "innovation": ((len(STATES),), "state"),
        "x_error": ((len(STATES),), "state"),
        "innovation_variance": ((len(STATES),), "state"),
    }
    return columns.get(name, ((), None))  # P and the rho series: one value a row


class Series:
    """The time series a simulation and a replay share (`keys` by key name), growing as rows
    are appended: `rows` is the number expected (it sets the chunk size of a short run)."""

    def __init__(
        self, f: Any, keys: tuple[str, ...], rotors: int, rows: int, rho_units: str
    ) -> None:
        t = hdf5.time_axis(f, rows)
        scales = {
            "state": hdf5.labels(f, "state", STATES),
            "rotor": hdf5.labels(f, "rotor", list(range(1, rotors + 1))),
            "channel": hdf5.labels(f, "channel", FAULT_CHANNELS),
        }
        units = {
            "x": ", ".join(STATE_UNITS),
            "k": HEALTH_UNITS,
            "d": ", ".join(FAULT_UNITS),
            "f": "N",
            "P": "1",
            "k_std": "1 (standard deviation of rotor health)",
            "innovation": ", ".join(STATE_UNITS),
            "x_error": ", ".join(STATE_UNITS),
            "innovation_variance": ", ".join(f"({u})^2" for u in STATE_UNITS),
            "nav_state": "1 (PX4 vehicle_status.nav_state)",
            "arming_state": "1 (PX4 vehicle_status.arming_state)",
            "saturation": "1 (PX4 multirotor_motor_limits.saturation_status bits)",
        }
        self.time = t
        self.datasets: dict[str, Any] = {}
        for key in keys:
            group, name = key.split("/")
            columns, scale = layout(name, rotors)
            self.datasets[key] = hdf5.growing(
                f.require_group(group),
                name,
                columns,
                units.get(name, rho_units),
                rows,
                dims=(t, scales[scale] if scale else None),
            )
            if name in ("x", "d"):  # one unit a column: a coordinate of them beside the series
                assert scale is not None
                hdf5.column_units(self.datasets[key], scales[scale], COLUMN_UNITS[f"{scale}_units"])

    def append(self, time: np.ndarray, arrays: dict[str, np.ndarray]) -> None:
        hdf5.grow(self.time, time)
        for key, ds in self.datasets.items():
            hdf5.grow(ds, arrays[key])


RESULT_FIELDS = {  # key: the _core.ScenarioResult field
    TRUTH_X: "x",
    TRUTH_K: "k",
    ESTIMATE_X: "x_hat",
    ESTIMATE_D: "d_hat",
    ESTIMATE_K: "k_hat",
    COMMAND_F: "f_c",
    P: "capability",
    RHO_FIT: "rho_fit",
    RHO_EXACT: "rho_exact",
    RHO_TRUE: "rho_true",
}


class Writer:
    """A simulation file being written: `append` each stretch of steps of the run (a
    `_core.ScenarioResult`), then `finish` with the summary."""

    def __init__(self, f: Any, series: Series) -> None:
        self.file, self.series = f, series

    def append(self, result: Any) -> None:
        arrays = {key: getattr(result, name) for key, name in RESULT_FIELDS.items()}
        self.series.append(np.asarray(result.time), arrays)

    def finish(self, summary: dict[str, Any]) -> None:
        if summary.get("crash_time") is not None:
            self.file.attrs["crash_time"] = summary["crash_time"]
            self.file.attrs["crash_reason"] = summary["crash_reason"]
        self.file.attrs["summary"] = json.dumps(summary)


def file_bytes(steps: int, rotors: int) -> int:
    """The size of a file of `steps` rows: time and every series, 8 bytes a value."""
    values = 1 + sum(
        int(np.prod(layout(key.split("/")[1], rotors)[0], dtype=np.int64)) for key in RESULT_FIELDS
    )
    return 8 * steps * values


def check_space(path: str | Path, steps: int, rotors: int) -> None:
    """Refuses a run whose file would not fit on the disk of `path`, before any work."""
    folder = Path(path).parent
    need, free = file_bytes(steps, rotors), shutil.disk_usage(folder).free
    if need > free:
        raise ConfigError(
            f"sim.duration: {steps:,} steps need about {_size(need)} of results, "
            f"the folder {hdf5.shown(folder.absolute())} has {_size(free)} free"
        )


def _size(n: float) -> str:
    """Bytes in the unit that shows them (a full disk may have a few kB free)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


@contextlib.contextmanager
def create(
    path: str | Path,
    *,
    rotors: int,
    steps: int,
    assessment: dict[str, Any],
    rho_units: str,
    config_text: str,
    seed: int,
) -> Iterator[Writer]:
    """The layout above for a run of up to `steps` steps, written atomically: the file appears
    under `path` only when the block completes (after `Writer.finish`)."""
    with hdf5.create(path, KIND, config_text=config_text, seed=seed) as f:
        writer = Writer(f, Series(f, tuple(RESULT_FIELDS), rotors, steps, rho_units))
        f["assessment"].attrs.update(assessment)
        yield writer


@dataclass(frozen=True)
class Results:
    """A simulation (or replay) file read back: arrays by key name, the summary, the kind."""

    kind: str
    time: np.ndarray
    arrays: dict[str, np.ndarray]
    units: dict[str, str]
    summary: dict[str, Any]
    attrs: dict[str, Any]  # root attributes
    assessment: dict[str, Any]  # /assessment attributes


GROUPS = (
    "truth",
    "measured",
    "estimate",
    "smoothed",
    "command",
    "assessment",
    "setpoint",
    "status",
)
# (estimate, truth) pairs whose difference an envelope keeps too (a replay's truth: measured/x).
ERRORS = ((ESTIMATE_X, TRUTH_X), (ESTIMATE_K, TRUTH_K), (ESTIMATE_X, "measured/x"))
BLOCK_ROWS = 1 << 15  # rows read at a time for an envelope


def read(
    path: str | Path,
    option: str = "RESULTS",
    kinds: tuple[str, ...] = (KIND,),
    envelope: int | None = None,
) -> Results:
    """Reads a simulation file (or, with `kinds`, a format that shares its layout).

    With `envelope`, a file of more than 2 * envelope rows is read a block at a time (memory
    of one block) and reduced to its envelope: the rows where any column of any series, or of
    an estimate's error, takes its minimum or maximum (or first NaN) within each of `envelope`
    equal spans of rows, plus the first and last row. A figure of the envelope looks like one
    of every row: each pixel column still spans the extremes of every trace."""
    with hdf5.open_results(path, kinds, option) as f:
        required, summary_types = LAYOUTS.get(hdf5.text_attr(f, hdf5.KIND), SHARED_LAYOUT)
        datasets, units = _series(f, required)
        n = f[hdf5.TIME].shape[0]
        if envelope is None or n <= 2 * envelope:
            time = np.asarray(f[hdf5.TIME][()], dtype=float)
            arrays = {k: np.asarray(ds[()], dtype=float) for k, ds in datasets.items()}
        else:
            time, arrays = _read_envelope(f[hdf5.TIME], datasets, -(-n // envelope))
        bad = np.flatnonzero(~np.isfinite(time))
        if bad.size:  # the writers' clock is finite; a figure's axis cannot span a NaN
            raise hdf5.DamagedFile(f"{hdf5.TIME} is not finite at row {bad[0]}")
        summary = _summary(f, summary_types, SUMMARY_REQUIRED.get(hdf5.text_attr(f, hdf5.KIND), ()))
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        assessment = dict(f["assessment"].attrs)
        return Results(
            hdf5.text_attr(f, hdf5.KIND), time, arrays, units, summary, attrs, assessment
        )


NUMBER_OR_NULL = (int, float, type(None))
Check = tuple[type, ...] | Callable[[Any], bool]  # JSON types, or a test of the value
SHARED_LAYOUT: tuple[tuple[str, ...], dict[str, Check]] = (
    (ESTIMATE_X, ESTIMATE_K, P, RHO_EXACT),
    {},
)
# By kind of file: the summary keys a reader cannot do without (formats.replay adds its own).
SUMMARY_REQUIRED: dict[str, tuple[str, ...]] = {}
# By kind of file this reader serves (formats.replay adds its own): the series that must be
# there, and the summary's keys the readers use with the JSON types each may take.
LAYOUTS: dict[str, tuple[tuple[str, ...], dict[str, Check]]] = {
    KIND: (
        tuple(RESULT_FIELDS),
        {
            "airframe": (str,),
            "seed": NUMBER_OR_NULL,
            "fault_onset": NUMBER_OR_NULL,
            "p_zero_time": NUMBER_OR_NULL,
            "altitude_error_time": NUMBER_OR_NULL,
            "crash_time": NUMBER_OR_NULL,
        },
    )
}


# By kind of file (formats.replay adds its own): series that are there together or not at all
# (a reader that finds one of them uses the others).
TOGETHER: dict[str, tuple[tuple[str, ...], ...]] = {}


def _series(f: Any, required: tuple[str, ...]) -> tuple[dict[str, Any], dict[str, str]]:
    """The time series of a file by key, with their units, checked against the layout before
    anything is read: `required` present, each a numeric dataset with a row per `time` and the
    columns of its name (`layout`). DamagedFile otherwise."""
    time = f.get(hdf5.TIME, getlink=False)
    if not isinstance(time, h5py.Dataset) or time.ndim != 1 or time.dtype.kind not in "fiu":
        raise hdf5.DamagedFile(f"{hdf5.TIME} is not a 1-D dataset of numbers")
    n = time.shape[0]
    if n == 0:
        raise hdf5.DamagedFile(f"{hdf5.TIME} has no rows")
    rotors = f["rotor"].shape[0] if isinstance(f.get("rotor"), h5py.Dataset) else None
    datasets, units = {}, {}
    for group in GROUPS:
        if group not in f:
            continue
        if not isinstance(f[group], h5py.Group):
            raise hdf5.DamagedFile(f"{group} is a dataset, expected a group")
        for name, ds in f[group].items():
            key = f"{group}/{name}"
            if name in COLUMN_UNITS and isinstance(ds, h5py.Dataset) and ds.ndim == 1:
                continue  # a coordinate of the series beside it (hdf5.column_units)
            if not isinstance(ds, h5py.Dataset):
                raise hdf5.DamagedFile(f"{key} is a group, expected a dataset")
            columns, scale = layout(name, rotors or 0)
            known = scale is not None and (scale != "rotor" or rotors is not None)
            if (
                ds.dtype.kind not in "fiu"
                or ds.ndim < 1
                or ds.shape[0] != n
                or (known and ds.shape[1:] != columns)
            ):
                want = f"({n}, {', '.join(map(str, columns))})" if known else f"{n} rows"
                raise hdf5.DamagedFile(
                    f"{key} has shape {ds.shape} of {ds.dtype}, expected {want} of numbers"
                )
            datasets[key] = ds
            units[key] = hdf5.text_attr(ds, "units")
    missing = [key for key in required if key not in datasets]
    if missing:
        raise hdf5.DamagedFile(f"no dataset {missing[0]}")
    for together in TOGETHER.get(hdf5.text_attr(f, hdf5.KIND), ()):
        found = [key for key in together if key in datasets]
        if found and len(found) < len(together):
            absent = next(key for key in together if key not in datasets)
            raise hdf5.DamagedFile(f"no dataset {absent}, though {found[0]} is there")
    return datasets, units


def _summary(f: Any, types: dict[str, Check], required: tuple[str, ...] = ()) -> dict[str, Any]:
    """The `summary` attribute: a JSON object whose keys have the types the readers use, with
    each of `required`."""
    summary = hdf5.summary(f)
    missing = next((key for key in required if key not in summary), None)
    if missing is not None:
        raise hdf5.DamagedFile(f"the summary has no {missing}")
    for key, allowed in types.items():
        value = summary.get(key)
        if key not in summary:
            continue
        if callable(allowed):
            ok = allowed(value)
        else:
            ok = isinstance(value, allowed) and (bool in allowed or not isinstance(value, bool))
        if not ok:
            raise hdf5.DamagedFile(f"summary {key} is {describe(value)}")
    return summary


def envelope_rows(values: np.ndarray, spans: int) -> np.ndarray:
    """Sorted indices of the rows `read`'s envelope keeps of in-memory `values` (rows first):
    each column's extremes (or first NaN) within each of `spans` equal spans of rows, and the
    first and last row; every row when there are at most 2 * spans."""
    n = len(values)
    if n <= 2 * spans:
        return np.arange(n)
    return _extremes({"values": np.asarray(values)}, -(-n // spans), first=True, last=True)


def _read_envelope(
    time: Any, datasets: dict[str, Any], span: int
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """`read`'s envelope with spans of `span` rows, a whole number of spans per block."""
    n, step = time.shape[0], span * max(1, BLOCK_ROWS // span)
    kept_t: list[np.ndarray] = []
    kept: dict[str, list[np.ndarray]] = {k: [] for k in datasets}
    for a in range(0, n, step):
        interrupt.checkpoint()
        block = {k: np.asarray(ds[a : a + step], dtype=float) for k, ds in datasets.items()}
        rows = _extremes(block, span, first=a == 0, last=a + step >= n)
        kept_t.append(np.asarray(time[a : a + step][rows], dtype=float))
        for k, values in block.items():
            kept[k].append(values[rows])
    return np.concatenate(kept_t), {k: np.concatenate(v) for k, v in kept.items()}


def _extremes(block: dict[str, np.ndarray], span: int, first: bool, last: bool) -> np.ndarray:
    """Sorted row indices of the block's extremes per span of rows (see `read`)."""
    n = len(next(iter(block.values())))
    columns = [v.reshape(n, -1) for v in block.values()]
    columns += [block[e] - block[t] for e, t in ERRORS if e in block and t in block]
    data = np.concatenate(columns, axis=1)
    picks = [np.array([0] if first else [], dtype=np.intp)]
    if last:
        picks.append(np.array([n - 1]))
    full = n // span * span
    for start, stop in ((0, full), (full, n)):  # the whole spans, then a short last one
        if stop <= start:
            continue
        width = span if start == 0 else stop - start
        d = data[start:stop].reshape(-1, width, data.shape[1])
        base = start + np.arange(d.shape[0])[:, None] * width
        nan = np.isnan(d)
        if nan.any():  # a gap: keep its first row, and the extremes of the values around it
            picks.append((np.argmax(nan, axis=1) + base).ravel())
            picks.append((np.argmin(np.where(nan, np.inf, d), axis=1) + base).ravel())
            picks.append((np.argmax(np.where(nan, -np.inf, d), axis=1) + base).ravel())
        else:
            picks.append((np.argmin(d, axis=1) + base).ravel())
            picks.append((np.argmax(d, axis=1) + base).ravel())
    return np.unique(np.concatenate(picks))
