"""quadcap: flight-control capability of multicopters with damaged rotors.

The compiled kernels are exposed as they are (their docstrings carry the contract): `acai`,
`acai_batch`, `signed_distance`, `kalman_rank`. `recovery_degree` (rho_T, docs/method.md
section 4.3) checks its arguments in Python first; `FacetTable` gives exact margins under rotor
damage (section 4.4). The real-time assessment: `simulate(load_config(path), seed)` runs a
scenario's 1 kHz loop in C++ and returns a `Run` (arrays and summary); `write_results` and
`plot_results` write its HDF5 file and the paper's figures 3 and 4. With `output=` the run
streams to that file a stretch at a time instead (memory then does not grow with duration).

Names are loaded on first use, so that `import quadcap` (and the CLI) start quickly.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "acai": "quadcap._core",
    "acai_batch": "quadcap._core",
    "kalman_rank": "quadcap._core",
    "signed_distance": "quadcap._core",
    "Airframe": "quadcap.airframe",
    "Rotor": "quadcap.airframe",
    "Config": "quadcap.config",
    "airframe_preset": "quadcap.config",
    "load_config": "quadcap.config",
    "parse_config": "quadcap.config",
    "ConfigError": "quadcap.schema",
    "FacetTable": "quadcap.recovery",
    "recovery_degree": "quadcap.recovery",
    "Run": "quadcap.scenario",
    "simulate": "quadcap.scenario",
    "write_results": "quadcap.scenario",
    "plot_results": "quadcap.plotting",
}
__all__ = ["__version__", *_HOMES]


def __getattr__(name: str) -> Any:
    if name == "__version__":  # from the installed metadata (importlib.metadata is slow to load)
        from quadcap.schema import package_version

        return package_version()
    if name not in _HOMES:  # a submodule (quadcap.scenario, ...) or nothing
        try:
            return importlib.import_module(f"quadcap.{name}")
        except ModuleNotFoundError:
            raise AttributeError(f"module 'quadcap' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
