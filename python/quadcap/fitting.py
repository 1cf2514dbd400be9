"""rho_hat: the paper's curve fits of the degree of controllability against rotor damage
(docs/method.md §6.1, the paper's table 2 and eqs. 24-25), and a better surrogate beside them.

Samples: rotor health k uniform in [lo, hi]^m (seeded), tau = prod k_i (eq. 24), and the exact
margin of each k from a facet table (docs/method.md §4.4): rho_T by default, or ACAI. The paper's
definition makes rho >= 0 (an infimum of norms), so negative toolbox margins (hover impossible)
are clipped to 0 before fitting unless clip=False; the raw margins are kept.

Families, each scored by SSE and R^2 on all samples (as in the paper's table 2) and on held-out
samples (k-fold cross-validation: every sample predicted by a fit that did not see it):
- quadratic           rho(tau) = a tau^2 + b tau + c                      coefficients a, b, c
- double_exponential  rho(tau) = a e^(b tau) + c e^(d tau)                 a, b, c, d
- fourier2            rho(tau) = a0 + a1 cos(w tau) + b1 sin(w tau)
                                 + a2 cos(2 w tau) + b2 sin(2 w tau)       a0, a1, b1, a2, b2, w
- multilinear         rho(k) by multilinear interpolation of exact (clipped) margins on the
                      regular grid levels^m over the sampling box (a function of every k_i, not
                      of tau; no sample is used to build it, so all of them are held out)

The results file of `quadcap fit-rho -o FILE` is quadcap.formats.fit.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
from scipy.interpolate import RegularGridInterpolator

from quadcap import interrupt, recovery
from quadcap.airframe import Airframe
from quadcap.config import (
    DEFAULT_FOLDS,
    DEFAULT_K_RANGE,
    FIT_COEFFICIENTS,
    MAX_HORIZON,
    MAX_ZOH_STEPS,
    SURROGATE,
    measure_units,
)
from quadcap.formats import fit as fit_format
from quadcap.schema import ConfigError, check_number, claim_work_space

PAPER_FAMILIES = tuple(FIT_COEFFICIENTS)
FORMULAS = {
    "quadratic": "a*tau**2 + b*tau + c",
    "double_exponential": "a*exp(b*tau) + c*exp(d*tau)",
    "fourier2": "a0 + a1*cos(w*tau) + b1*sin(w*tau) + a2*cos(2*w*tau) + b2*sin(2*w*tau)",
    "multilinear": "multilinear interpolation of coefficients on grid^m at k",
}
NAMES = FIT_COEFFICIENTS
# The paper's exponential fit (eq. 25), one of the starting points.
PAPER_EXPONENTIAL = (-1.304, -9.793, 1.161, 0.9444)
# OpenBLAS (NumPy's and SciPy's, one copy each) takes a 32 MB work buffer on its first LAPACK
# call and keeps it. Under an address-space limit that leaves no room for one it retries for
# minutes on the main thread, holding the GIL (no signal is acted on), or prints its own message
# and exits: the fits take both buffers before any other work, with room checked first.
BLAS_BUFFERS_BYTES = 2 * 33 * 2**20 + 16 * 2**20
# Seconds per sample of the three paper families with their cross-validation (SciPy, one
# thread): 0.3-1.4 ms at 4,000 to 40,000 samples of the packaged airframes (2-core machine),
# about the upper end taken. With the margins' cost, timed on the first MARGIN_PROBE samples, it
# gives a fit's time before it starts, refused beyond recovery.TIME_LIMIT unless allow_large.
FIT_SECONDS_PER_SAMPLE = 1.2e-3
MARGIN_PROBE = 64


# Grid levels per rotor: 9 (8 intervals over the box), fewer when 9^m nodes would exceed
# MAX_GRID_NODES (the simulation reads levels^m coefficients).
MAX_GRID_LEVELS = 9
MAX_GRID_NODES = 10_000
MAX_SAMPLES = 1_000_000  # damage cases of one fit (each curve fit and fold sees them all)
MIN_K_WIDTH = 1e-6  # of the health box: far finer than any estimate of k resolves


@dataclass(frozen=True)
class Fit:
    family: str
    coefficients: np.ndarray  # NaN when the fit failed
    sse: float  # on all samples (nan when failed)
    r2: float
    sse_heldout: float
    r2_heldout: float
    converged: bool = True
    message: str = ""
    grid: np.ndarray | None = None  # multilinear only

    @property
    def formula(self) -> str:
        return FORMULAS[self.family]

    @property
    def variable(self) -> str:
        return "k" if self.family == SURROGATE else "tau"

    def as_dict(self) -> dict[str, Any]:
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        out: dict[str, Any] = {
            "sse": num(self.sse),
            "r2": num(self.r2),
            "coefficients": [num(c) for c in np.ravel(self.coefficients)],
            "sse_heldout": num(self.sse_heldout),
            "r2_heldout": num(self.r2_heldout),
            "variable": self.variable,
        }
        if not self.converged:
            out["message"] = self.message
        if self.grid is not None:
            out["grid"] = [float(g) for g in self.grid]
            out["shape"] = list(np.shape(self.coefficients))
        return out


@dataclass
class FitResult:
    k: np.ndarray
    tau: np.ndarray
    margin: np.ndarray
    rho: np.ndarray
    fits: dict[str, Fit] = field(default_factory=dict)


# ---------------------------------------------------------------- the families


def quadratic(tau: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    return a * tau**2 + b * tau + c


def double_exponential(tau: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    return a * np.exp(b * tau) + c * np.exp(d * tau)


def fourier2(
    tau: np.ndarray, a0: float, a1: float, b1: float, a2: float, b2: float, w: float
) -> np.ndarray:
    return (
        a0
        + a1 * np.cos(w * tau)
        + b1 * np.sin(w * tau)
        + a2 * np.cos(2 * w * tau)
        + b2 * np.sin(2 * w * tau)
    )


MODELS: dict[str, Callable[..., np.ndarray]] = {
    "quadratic": quadratic,
    "double_exponential": double_exponential,
    "fourier2": fourier2,
}


def predict(fit: Fit, tau: np.ndarray, k: np.ndarray | None = None) -> np.ndarray:
    """rho_hat of a fit at tau (or, for the multilinear surrogate, at k: cases x m)."""
    if fit.family == SURROGATE:
        if k is None or fit.grid is None:
            raise ConfigError("multilinear: needs k (cases x m)")
        return multilinear_predict(fit.grid, fit.coefficients, k)
    return MODELS[fit.family](np.asarray(tau, float), *fit.coefficients)


def _sse(pred: np.ndarray, rho: np.ndarray) -> float:
    return float(np.sum((pred - rho) ** 2))


def _r2(sse: float, rho: np.ndarray) -> float:
    sst = float(np.sum((rho - rho.mean()) ** 2))
    return 1.0 - sse / sst if sst > 0 else (1.0 if sse == 0 else float("nan"))


def _curve_fit(model: Callable[..., np.ndarray], tau, rho, start) -> np.ndarray | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            p, _ = scipy.optimize.curve_fit(model, tau, rho, p0=start, maxfev=20000)
        except (RuntimeError, ValueError, scipy.optimize.OptimizeWarning, FloatingPointError):
            return None
    if not np.all(np.isfinite(p)) or not np.all(np.isfinite(model(tau, *p))):
        return None
    return np.asarray(p, float)


def _best(model, tau, rho, starts) -> np.ndarray | None:
    best, best_sse = None, math.inf
    for start in starts:
        p = _curve_fit(model, tau, rho, start)
        if p is not None:
            s = _sse(model(tau, *p), rho)
            if s < best_sse:
                best, best_sse = p, s
    return best


def fit_family(family: str, tau: np.ndarray, rho: np.ndarray) -> np.ndarray | None:
    """Least-squares coefficients of one family, or None when no start converged."""
    tau, rho = np.asarray(tau, float), np.asarray(rho, float)
    if family == "quadratic":
        if len(tau) < 3:
            return None
        return np.polyfit(tau, rho, 2)
    if family == "double_exponential":
        top = float(np.max(np.abs(rho))) or 1.0
        starts = [
            PAPER_EXPONENTIAL,
            (-top, -10.0, top, 0.5),
            (-top, -3.0, top, 0.1),
            (top, 1.0, -top, -5.0),
            (float(np.mean(rho)), 0.1, 0.0, 0.0),
        ]
        return _best(double_exponential, tau, rho, starts)
    if family == "fourier2":
        # Linear in everything but w: scan w, solve the linear least squares, then refine.
        span = max(float(np.ptp(tau)), 1e-6)
        scanned: list[tuple[float, tuple[float, ...]]] = []
        for w in np.linspace(0.2, 4.0 * math.pi, 40) / span:
            basis = np.column_stack(
                [np.ones_like(tau)] + [f(j * w * tau) for j in (1, 2) for f in (np.cos, np.sin)]
            )
            coef, *_ = np.linalg.lstsq(basis, rho, rcond=None)
            scanned.append((_sse(basis @ coef, rho), (*(float(c) for c in coef), float(w))))
        scanned.sort(key=lambda s: s[0])
        return _best(fourier2, tau, rho, [s for _, s in scanned[:4]])
    raise ConfigError(f"family: expected one of {', '.join(MODELS)}, got {family!r}")


def _folds(count: int, folds: int, rng: np.random.Generator) -> list[np.ndarray]:
    order = rng.permutation(count)
    return [order[i::folds] for i in range(folds)]


def score_family(family: str, tau: np.ndarray, rho: np.ndarray, folds: list[np.ndarray]) -> Fit:
    """Fit on all samples (SSE, R^2 as in the paper) and cross-validate on `folds`."""
    coef = fit_family(family, tau, rho)
    nan = np.full(len(NAMES[family]), np.nan)
    if coef is None:
        return Fit(family, nan, math.nan, math.nan, math.nan, math.nan, False, "did not converge")
    sse = _sse(MODELS[family](tau, *coef), rho)
    held = np.empty_like(rho)
    ok = True
    for fold in folds:
        train = np.setdiff1d(np.arange(len(rho)), fold)
        c = fit_family(family, tau[train], rho[train])
        if c is None:
            ok = False
            break
        held[fold] = MODELS[family](tau[fold], *c)
    sse_ho = _sse(held, rho) if ok else math.nan
    return Fit(
        family,
        coef,
        sse,
        _r2(sse, rho),
        sse_ho,
        _r2(sse_ho, rho) if ok else math.nan,
        True,
        "" if ok else "a cross-validation fold did not converge",
    )


# ---------------------------------------------------------------- the multilinear surrogate


def multilinear_grid(lo: float, hi: float, levels: int) -> np.ndarray:
    return np.linspace(lo, hi, levels)


def multilinear_predict(grid: np.ndarray, values: np.ndarray, k: np.ndarray) -> np.ndarray:
    m = np.ndim(values)
    interp = RegularGridInterpolator(
        (grid,) * m, values, method="linear", bounds_error=False, fill_value=None
    )
    return np.asarray(interp(np.atleast_2d(k)), float)


def multilinear_surrogate(
    margin: Callable[[np.ndarray], np.ndarray],
    rotors: int,
    k_range: tuple[float, float],
    levels: int,
    clip: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """(grid, node values of shape (levels,) * rotors) from exact margins at the grid nodes."""
    grid = multilinear_grid(k_range[0], k_range[1], levels)
    nodes = np.array(np.meshgrid(*([grid] * rotors), indexing="ij")).reshape(rotors, -1).T
    values = margin(nodes)
    if clip:
        values = np.maximum(values, 0.0)
    return grid, values.reshape((levels,) * rotors)


# ---------------------------------------------------------------- the whole run


def default_grid_levels(rotors: int) -> int:
    return max(2, min(MAX_GRID_LEVELS, int(math.floor(MAX_GRID_NODES ** (1.0 / rotors) + 1e-9))))


def resolve_grid_levels(rotors: int, grid_levels: int | None) -> int:
    """The grid levels per rotor (the default when None), or ConfigError: at most
    100 MAX_GRID_NODES grid points, levels^rotors."""
    if grid_levels is None:
        return default_grid_levels(rotors)
    levels = int(check_number(grid_levels, "grid_levels", integer=True))
    most = max(2, int(math.floor((100 * MAX_GRID_NODES) ** (1 / rotors) + 1e-9)))
    if not 2 <= levels <= most:
        raise ConfigError(
            f"grid_levels: expected 2 to {most} for {rotors} rotors (at most "
            f"{100 * MAX_GRID_NODES:,} grid points), got {levels} ({levels}^{rotors} points)"
        )
    return levels


def check_k_range(k_range: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(x) for x in k_range)
    for end, x in (("LO", lo), ("HI", hi)):
        if not (0.0 <= x <= 1.0):
            raise ConfigError(f"k_range: {end} must be in [0, 1], got {x}")
    if not lo < hi:
        raise ConfigError(f"k_range: expected LO < HI, got {lo} {hi}")
    if hi - lo < MIN_K_WIDTH:  # narrower: grid nodes coincide, tau^2 underflows in the fits
        raise ConfigError(f"k_range: HI - LO must be at least {MIN_K_WIDTH:g}, got {hi - lo:.3g}")
    return lo, hi


def sample_health(
    rng: np.random.Generator, samples: int, rotors: int, k_range: tuple[float, float]
) -> np.ndarray:
    lo, hi = check_k_range(k_range)
    return rng.uniform(lo, hi, size=(samples, rotors))


def check_sampling(samples: int, folds: int) -> int:
    """The sample count (10 to MAX_SAMPLES) and the folds (2 to the samples) of a fit, checked;
    the sample count."""
    samples = int(check_number(samples, "samples", integer=True, minimum=10, maximum=MAX_SAMPLES))
    if not 2 <= folds <= samples:
        raise ConfigError(f"folds: expected 2 to {samples}, got {folds}")
    return samples


def claim_blas_buffers() -> None:
    """NumPy's and SciPy's OpenBLAS work buffers (BLAS_BUFFERS_BYTES), taken now."""

    def take() -> None:
        np.linalg.solve(np.eye(2), np.ones(2))
        scipy.linalg.lapack.dtrtri(np.eye(2))

    claim_work_space("the fits' BLAS (NumPy's and SciPy's)", BLAS_BUFFERS_BYTES, take)


def check_fit_time(
    margin_seconds: float, samples: int, nodes: int, probe: int, allow_large: bool
) -> float:
    """Estimated seconds of a fit of `samples` (the margins of the samples and the surrogate's
    `nodes`, from `margin_seconds` for the first `probe` samples, and the curve fits); a
    ConfigError naming `samples` beyond recovery.TIME_LIMIT unless allow_large."""
    per_margin = margin_seconds / max(probe, 1)
    seconds = per_margin * (samples - probe + nodes) + FIT_SECONDS_PER_SAMPLE * samples
    if seconds > recovery.TIME_LIMIT and not allow_large:
        limit = recovery.duration_text(recovery.TIME_LIMIT)
        raise ConfigError(
            f"samples: {samples:,} samples take about {recovery.duration_text(seconds)} "
            f"(margins {per_margin * 1e3:.2g} ms each, timed on {probe}; curve fits about "
            f"{FIT_SECONDS_PER_SAMPLE * 1e3:g} ms each; limit {limit}); use fewer samples "
            f"(about {_samples_within(per_margin, nodes):,} fit in {limit}), or pass "
            "`allow_large` to run it anyway"
        )
    return seconds


def _samples_within(per_margin: float, nodes: int) -> int:
    budget = recovery.TIME_LIMIT - per_margin * nodes
    return max(0, int(budget / (per_margin + FIT_SECONDS_PER_SAMPLE)) // 1000 * 1000)


def fit_rho(
    margin: Callable[[np.ndarray], np.ndarray],
    rotors: int,
    *,
    samples: int,
    seed: int,
    k_range: tuple[float, float] = DEFAULT_K_RANGE,
    clip: bool = True,
    folds: int = DEFAULT_FOLDS,
    grid_levels: int | None = None,
    allow_large: bool = False,
    progress: Callable[[int], None] | None = None,
) -> FitResult:
    """Samples, exact margins (margin(k) for k: cases x m), the three paper families and the
    multilinear surrogate. progress(count) is called as samples are evaluated. The run's time
    is estimated once the first MARGIN_PROBE margins are in (check_fit_time) and refused
    beyond recovery.TIME_LIMIT unless allow_large."""
    samples = check_sampling(samples, folds)
    levels = resolve_grid_levels(rotors, grid_levels)
    claim_blas_buffers()
    rng = np.random.default_rng(seed)
    k = sample_health(rng, samples, rotors, k_range)
    probe = min(samples, MARGIN_PROBE)
    start = time.perf_counter()
    parts = [np.asarray(margin(k[:probe]), float)]
    check_fit_time(time.perf_counter() - start, samples, levels**rotors, probe, allow_large)
    if progress is not None:
        progress(probe)
    for chunk in np.array_split(np.arange(probe, samples), max(1, min(samples - probe, 20))):
        if not len(chunk):
            continue
        parts.append(np.asarray(margin(k[chunk]), float))
        if progress is not None:
            progress(len(chunk))
    raw = np.concatenate(parts)
    rho = np.maximum(raw, 0.0) if clip else raw.copy()
    tau = np.prod(k, axis=1)
    result = FitResult(k=k, tau=tau, margin=raw, rho=rho)
    split = _folds(samples, folds, rng)
    for family in PAPER_FAMILIES:
        result.fits[family] = score_family(family, tau, rho, split)
    grid, values = multilinear_surrogate(margin, rotors, k_range, levels, clip)
    pred = multilinear_predict(grid, values, k)
    sse = _sse(pred, rho)
    r2 = _r2(sse, rho)
    result.fits[SURROGATE] = Fit(SURROGATE, values, sse, r2, sse, r2, grid=grid)
    return result


@dataclass
class FitRun:
    """One `quadcap fit-rho`: the samples and fits, the settings as the results file stores
    them, and the facet table's size."""

    result: FitResult
    settings: dict[str, Any]
    what: str  # the measure in words


def check_options(
    airframe: Airframe,
    samples: int,
    horizon: float,
    steps: int,
    k_range: tuple[float, float],
    folds: int,
    grid_levels: int | None,
) -> tuple[float, int, tuple[float, float], int, int]:
    """(horizon, steps, k_range, samples, grid levels) checked: the command checks its input
    with this before its output files and any work."""
    horizon = float(check_number(horizon, "horizon", positive=True, maximum=MAX_HORIZON))
    steps = int(check_number(steps, "steps", integer=True, minimum=1, maximum=MAX_ZOH_STEPS))
    k_range = check_k_range(k_range)
    samples = check_sampling(samples, folds)
    levels = resolve_grid_levels(airframe.rotor_count, grid_levels)
    return horizon, steps, k_range, samples, levels


def fit_airframe(
    airframe: Airframe,
    *,
    samples: int,
    seed: int,
    measure: str,
    horizon: float,
    steps: int,
    k_range: tuple[float, float] = DEFAULT_K_RANGE,
    clip: bool = True,
    folds: int = DEFAULT_FOLDS,
    grid_levels: int | None = None,
    allow_large: bool = False,
    margins: Callable[[np.ndarray], np.ndarray] | None = None,
    progress: Callable[[int], None] | None = None,
) -> FitRun:
    """Exact margins of random damage cases of the airframe and the fits (docs/method.md 6.1).
    `margins` replaces the local facet table's (a Dask cluster's, same numbers)."""
    horizon, steps, k_range, samples, levels = check_options(
        airframe, samples, horizon, steps, k_range, folds, grid_levels
    )
    claim_blas_buffers()  # before the table takes the memory
    if measure == "recovery":
        table = recovery.recovery_table(
            airframe, horizon, steps, allow_large=allow_large, name="steps"
        )
        what = f"rho_T (T = {horizon:g} s, N = {steps})"
    else:
        table = recovery.acai_table(airframe)
        what = "ACAI"
    units = measure_units(measure)
    result = fit_rho(
        (lambda k: interrupt.call(table.margins, k)) if margins is None else margins,
        airframe.rotor_count,
        samples=samples,
        seed=seed,
        k_range=k_range,
        clip=clip,
        folds=folds,
        grid_levels=levels,
        allow_large=allow_large,
        progress=progress,
    )
    settings = {
        "measure": measure,
        "horizon_s": horizon,
        "steps": steps,
        "k_low": k_range[0],
        "k_high": k_range[1],
        "samples": samples,
        "seed": seed,
        "clip": clip,
        "folds": folds,
        "grid_levels": levels,
        "table_rows": table.size,
        "table_pieces": table.pieces,
        "table_subsets": table.subsets,
        "units": units,
    }
    return FitRun(result, settings, what)


def _cell(x: float, width: int) -> str:
    """A table cell: 4 decimals, or scientific notation when that would not fit."""
    text = f"{x:.4f}"
    return f"{text:>{width}}" if len(text) < width else f"{x:>{width}.2e}"


def format_table(fr: FitRun, airframe: Airframe) -> str:
    """The paper's table 2 as `quadcap fit-rho` prints it, with the facet table's size."""
    st, result = fr.settings, fr.result
    lines = [
        f"{airframe.name}: {fr.what}, {st['samples']} samples of k in [{st['k_low']:g}, "
        f"{st['k_high']:g}]^{airframe.rotor_count}, seed {st['seed']}",
        f"facet table: {st['table_rows']:,} rows (hyperplanes) of {int(st['table_subsets']):,} "
        f"subsets ({st['table_pieces']:,} pieces after pruning); "
        f"{np.mean(result.margin <= 0):.0%} of the cases have margin <= 0"
        f"{' (clipped to 0)' if st['clip'] else ''}",
        f"{'family':<20}{'SSE':>10}{'R^2':>9}{'held-out SSE':>14}{'held-out R^2':>14}  "
        "coefficients",
    ]
    for name, fit in result.fits.items():
        if name == SURROGATE:
            coef = f"{len(fit.grid)}^{airframe.rotor_count} grid of exact margins, on k"  # type: ignore[arg-type]
        elif not fit.converged:
            coef = fit.message
        else:
            coef = " ".join(
                f"{n}={c:.4g}" for n, c in zip(NAMES[name], fit.coefficients, strict=True)
            )
        lines.append(
            f"{name:<20}{_cell(fit.sse, 10)}{_cell(fit.r2, 9)}{_cell(fit.sse_heldout, 14)}"
            f"{_cell(fit.r2_heldout, 14)}  {coef}"
        )
    return "\n".join(lines)


def write_fit_results(
    path: str, result: FitResult, settings: dict[str, Any], config_text: str, seed: int
) -> None:
    """The fit-rho results file (quadcap.formats.fit), written atomically."""
    fits = {}
    for name, fit in result.fits.items():
        fits[name] = {
            "formula": fit.formula,
            "variable": fit.variable,
            "sse": fit.sse,
            "r2": fit.r2,
            "sse_heldout": fit.sse_heldout,
            "r2_heldout": fit.r2_heldout,
            "converged": fit.converged,
            "message": fit.message,
            fit_format.COEFFICIENTS: fit.coefficients,
            fit_format.GRID: fit.grid,
        }
    fit_format.write(
        path,
        samples={"k": result.k, "tau": result.tau, "margin": result.margin, "rho": result.rho},
        fits=fits,
        settings=settings,
        config_text=config_text,
        seed=seed,
    )
