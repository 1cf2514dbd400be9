"""The results file of `quadcap fit-rho` (kind `fit`), which a scenario can name as its rho_hat.

/sample                    (S,) sample numbers, dimension scale; /rotor: rotor numbers
/samples/k                 (S, m) rotor health;  /samples/tau (S,) prod k
/samples/margin            (S,) exact toolbox margin;  /samples/rho (S,) the fitted values
/fits/<family>             attrs formula, variable ("tau" or "k"), sse, r2, sse_heldout,
                           r2_heldout, converged, message; dataset coefficients (attr names;
                           NaN when the fit failed)
/fits/multilinear          coefficients: node values, shape (levels,) * m, axis i = rotor i;
                           grid: the node coordinates (levels,), shared by every axis
/settings attributes       measure, horizon_s, steps, k_low, k_high, samples, clip, folds,
                           grid_levels, table_rows, table_pieces,
                           table_subsets, units
root attributes            kind, config, quadcap_version, seed, created
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadcap.config import FIT_COEFFICIENTS, SURROGATE
from quadcap.formats import hdf5
from quadcap.schema import ConfigError

KIND = "fit"
SETTINGS = "settings"
SAMPLES = "samples"
FITS = "fits"
COEFFICIENTS = "coefficients"
GRID = "grid"


def write(
    path: str | Path,
    *,
    samples: dict[str, np.ndarray],
    fits: dict[str, dict[str, Any]],
    settings: dict[str, Any],
    config_text: str,
    seed: int,
) -> None:
    """`samples`: k, tau, margin, rho; `fits`: per family its attrs plus `coefficients` (and
    `grid` for the multilinear surrogate)."""
    units = str(settings.get("units", ""))
    with hdf5.create(path, KIND, config_text=config_text, seed=seed) as f:
        f.create_group(SETTINGS).attrs.update(settings)
        count, m = samples["k"].shape
        sample = hdf5.labels(f, "sample", np.arange(count))
        rotor = hdf5.labels(f, "rotor", np.arange(1, m + 1))
        s = f.create_group(SAMPLES)
        hdf5.series(s, "k", samples["k"], "1 (rotor health)", dims=(sample, rotor))
        hdf5.series(s, "tau", samples["tau"], "1 (prod k)", dims=(sample,))
        hdf5.series(s, "margin", samples["margin"], units, dims=(sample,))
        hdf5.series(s, "rho", samples["rho"], units, dims=(sample,))
        group = f.create_group(FITS)
        for name, fit in fits.items():
            h = group.create_group(name)
            h.attrs.update({k: v for k, v in fit.items() if k not in (COEFFICIENTS, GRID)})
            ds = hdf5.series(h, COEFFICIENTS, np.asarray(fit[COEFFICIENTS], float), units)
            if name in FIT_COEFFICIENTS:
                ds.attrs["names"] = np.array(FIT_COEFFICIENTS[name], dtype=hdf5.h5py_string())
            if fit.get(GRID) is not None:
                hdf5.series(h, GRID, fit[GRID], "1 (rotor health)")


@dataclass(frozen=True)
class StoredFit:
    family: str
    coefficients: np.ndarray  # multilinear: node values, row-major, rotor 1 slowest
    grid: np.ndarray | None
    settings: dict[str, Any]


def read_fit(path: str | Path, family: str, option: str, rotors: int) -> StoredFit:
    """One family's fit from a fit-rho file, checked against the airframe's rotor count."""
    with hdf5.open_results(path, (KIND,), option) as f:
        hdf5.require(f, SETTINGS)
        settings = _plain(f[SETTINGS].attrs)
        key = f"{FITS}/{family}/{COEFFICIENTS}"
        if key not in f:
            raise ConfigError(f"{option}: {path} has no {key}")
        coefficients = np.asarray(hdf5.numbers(f, key)[()], dtype=float)
        grid = None
        if family == SURROGATE:
            hdf5.require(f, f"{FITS}/{family}/{GRID}")
            grid = np.asarray(hdf5.numbers(f, f"{FITS}/{family}/{GRID}")[()], dtype=float).ravel()
    if grid is not None:
        if coefficients.shape != (len(grid),) * rotors:
            raise ConfigError(
                f"{option}: the multilinear surrogate in {path} has shape "
                f"{coefficients.shape}, the airframe has {rotors} rotors"
            )
        coefficients = coefficients.ravel()
    elif len(coefficients) != len(FIT_COEFFICIENTS[family]):
        raise ConfigError(f"{option}: the {family} fit in {path} has the wrong size")
    if not np.all(np.isfinite(coefficients)):
        raise ConfigError(f"{option}: the {family} fit in {path} failed (not finite)")
    return StoredFit(family, coefficients, grid, settings)


def read(
    path: str | Path, option: str = "RESULTS"
) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]], dict[str, Any]]:
    """(samples: k, tau, margin, rho; fits by family: their attrs with `coefficients` and
    `grid`; settings) of a fit file."""
    with hdf5.open_results(path, (KIND,), option) as f:
        hdf5.require(f, SAMPLES, FITS, SETTINGS)
        samples = {name: hdf5.numbers(f[SAMPLES], name)[()] for name in hdf5.group(f, SAMPLES)}
        fits = {}
        for name in hdf5.group(f, FITS):
            group = hdf5.group(f[FITS], name)
            fit = _plain(group.attrs)
            fit[COEFFICIENTS] = hdf5.numbers(group, COEFFICIENTS)[()]
            fit[GRID] = hdf5.numbers(group, GRID)[()].ravel() if GRID in group else None
            fits[name] = fit
        settings = _plain(hdf5.group(f, SETTINGS).attrs)
    return samples, fits, settings


def _plain(attrs: Any) -> dict[str, Any]:
    """HDF5 attributes with NumPy scalars as Python numbers."""
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in attrs.items()}
