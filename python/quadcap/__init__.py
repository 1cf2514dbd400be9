"""quadcap: flight-control capability of multicopters with damaged rotors.

The compiled kernels are exposed as they are (their docstrings carry the contract):
`acai`, `acai_batch`, `signed_distance`, `kalman_rank`. `recovery_degree` (rho_T, SPEC 4.3) checks
its arguments in Python first; `FacetTable` gives exact margins under rotor damage (SPEC 4.4).
The real-time assessment: `simulate(load_config(path), seed)` runs a scenario's 1 kHz loop in C++
and returns a `Run` (arrays and summary); `write_results` and `plot_results` write its HDF5 file
and the paper's figures 3 and 4.
"""

from quadcap._core import acai, acai_batch, kalman_rank, signed_distance
from quadcap.airframe import Airframe, Rotor
from quadcap.config import ConfigError, airframe_preset, load_config
from quadcap.plotting import plot_results
from quadcap.recovery import FacetTable, recovery_degree
from quadcap.scenario import Run, simulate, write_results

__version__ = "0.1.0"
__all__ = [
    "Airframe",
    "ConfigError",
    "FacetTable",
    "Rotor",
    "Run",
    "__version__",
    "acai",
    "acai_batch",
    "airframe_preset",
    "kalman_rank",
    "load_config",
    "plot_results",
    "recovery_degree",
    "signed_distance",
    "simulate",
    "write_results",
]
