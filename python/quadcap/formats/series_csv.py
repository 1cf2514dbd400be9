"""`quadcap export`: the time series of a simulation or replay file as CSV, for pandas and
PlotJuggler.

<stem>-series.csv   one row per time step: `time_s`, then each series present of SERIES, a
                    column per rotor (`estimate.k_1`, ...) or one (`assessment.P`), named by
                    the results key with "." for "/"; empty where the file holds NaN.
                    Precision: time 1e-6 s, health, its deviation and P 1e-4, rho 6
                    significant digits.
<stem>-events.csv   a replay's fault events (formats.replay.EVENT_COLUMNS)
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from quadcap.formats import hdf5
from quadcap.formats import replay as replay_format
from quadcap.formats import simulation as sim

SERIES = (
    (sim.TRUTH_K, "%.4f"),
    (sim.ESTIMATE_K, "%.4f"),
    (replay_format.ESTIMATE_K_STD, "%.4f"),
    (replay_format.SMOOTHED_K, "%.4f"),
    (replay_format.SMOOTHED_K_STD, "%.4f"),
    (sim.P, "%.4f"),
    (replay_format.SMOOTHED_P, "%.4f"),
    (sim.RHO_TRUE, "%.6g"),
    (sim.RHO_EXACT, "%.6g"),
    (sim.RHO_FIT, "%.6g"),
    (replay_format.SMOOTHED_RHO_EXACT, "%.6g"),
    (replay_format.SMOOTHED_RHO_FIT, "%.6g"),
)


def paths(results: str | Path, folder: str | Path, kind: str) -> list[Path]:
    """The files `export` writes into `folder` for a results file of `kind`."""
    stem, folder = Path(results).stem, Path(folder)
    out = [folder / f"{stem}-series.csv"]
    if kind == replay_format.KIND:
        out.append(folder / f"{stem}-events.csv")
    return out


def kind_of(results: str | Path, option: str = "RESULTS") -> str:
    with hdf5.open_results(results, (sim.KIND, replay_format.KIND), option) as f:
        return hdf5.text_attr(f, hdf5.KIND)


def export(results: str | Path, folder: str | Path) -> list[Path]:
    """Writes `paths(results, folder)` together (atomically); returns them."""
    kind = kind_of(results)
    r = replay_format.read(results) if kind == replay_format.KIND else sim.read(results)
    names, columns, formats = ["time_s"], [r.time[:, None]], ["%.6f"]
    for key, fmt in SERIES:
        if key not in r.arrays:
            continue
        values = r.arrays[key].reshape(len(r.time), -1)
        label = key.replace("/", ".")
        if values.shape[1] == 1:
            names.append(label)
        else:
            names += [f"{label}_{i + 1}" for i in range(values.shape[1])]
        columns.append(values)
        formats += [fmt] * values.shape[1]
    text = io.StringIO()
    np.savetxt(text, np.hstack(columns), fmt=formats, delimiter=",")
    body = text.getvalue().replace("nan", "")  # no other cell holds the letters "nan"
    out = paths(results, folder, kind)
    with hdf5.together():
        with hdf5.atomic_path(out[0]) as tmp:
            tmp.write_text(",".join(names) + "\n" + body)
        if kind == replay_format.KIND:
            row = {
                "log": str(r.summary.get("log", {}).get("file", Path(results).name)),
                "status": "ok",
                "output": str(results),
                "summary": r.summary,
            }
            replay_format.write_events(out[1], [row])
    return out
