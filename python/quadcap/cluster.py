"""Sweeps beyond one machine: the optional Dask path (`pip install 'quadcap[dask]'`).

With a `scheduler` address, the epsilon Monte Carlo sends its trial chunks (quadcap.epsilon)
and the rho fit its sample chunks (`ClusterMargins`) to a dask.distributed cluster. Both compute
functions of their inputs only (trial streams keyed by (seed, trial); exact margins of given
k), so the cluster returns the local run's numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadcap import recovery
from quadcap.airframe import Airframe
from quadcap.schema import ConfigError

CONNECT_TIMEOUT = 3.0  # s, to reach a scheduler


def check_local(workers: int | None, scheduler: str | None) -> None:
    """`workers` (local threads or processes) is for a local run: on a cluster (`scheduler`)
    the cluster's workers run."""
    if workers is not None and scheduler is not None:
        raise ConfigError("workers: is for a local run; with `scheduler` the cluster's workers run")


def connect(address: str, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A dask.distributed Client for `address`, or ConfigError within about `timeout` s."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError(
            "scheduler: needs Dask; install the optional extra: pip install 'quadcap[dask]'"
        ) from None
    from distributed.comm.addressing import get_address_host_port

    try:  # a malformed address is refused before a Client exists (its clean-up would stall)
        get_address_host_port(address)
    except Exception as exc:
        raise ConfigError(f"scheduler: not a scheduler address {address!r} ({exc})") from None
    try:
        _handshake(address, timeout)
        client = Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # OSError, TimeoutError, ValueError for a malformed address
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(
            f"scheduler: cannot reach a Dask scheduler at {address!r} within {timeout:g} s ({text})"
        ) from None
    try:  # a scheduler without workers would leave every task waiting
        client.wait_for_workers(1, timeout=timeout)
    except Exception:
        client.close()
        raise ConfigError(
            f"scheduler: the Dask scheduler at {address!r} has no workers (waited {timeout:g} s)"
        ) from None
    return client


def _handshake(address: str, timeout: float) -> None:
    """One Dask handshake with `address` within `timeout` s, else TimeoutError or OSError.
    distributed's connect bounds the TCP connection but then waits for the peer's handshake
    without a limit, so a server that accepts and stays silent (or answers HTTP) would hang
    the Client; this bounds the whole exchange."""
    import asyncio

    from distributed.comm import connect as comm_connect

    async def exchange() -> None:
        comm = await asyncio.wait_for(comm_connect(address, timeout=timeout), timeout)
        await comm.close()

    try:
        asyncio.run(exchange())
    except asyncio.TimeoutError:
        raise TimeoutError("no Dask handshake") from None


def cluster_threads(client: Any) -> int:
    """Worker threads of the cluster (at least 1)."""
    workers = client.scheduler_info()["workers"].values()
    return max(1, sum(w.get("nthreads", 1) for w in workers))


def table_margins(
    airframe: Airframe, measure: str, horizon: float, steps: int, k: np.ndarray
) -> np.ndarray:
    """Exact margins of rows k on a worker (its facet table is built once per process)."""
    table = recovery.facet_table(airframe, measure, horizon, steps)
    return np.asarray(table.margins(k), dtype=float)


class ClusterMargins:
    """margins(k) of a facet table, evaluated on a Dask cluster in row chunks (a drop-in for
    `FacetTable.margins` in quadcap.fitting.fit_rho)."""

    def __init__(
        self, client: Any, airframe: Airframe, measure: str, horizon: float, steps: int
    ) -> None:
        self.client = client
        self.args = (airframe, measure, float(horizon), int(steps))
        self.chunks = cluster_threads(client)

    def __call__(self, k: np.ndarray) -> np.ndarray:
        k = np.atleast_2d(np.asarray(k, dtype=float))
        parts = [p for p in np.array_split(k, min(self.chunks, len(k))) if len(p)]
        futures = [self.client.submit(table_margins, *self.args, p, pure=False) for p in parts]
        return np.concatenate(self.client.gather(futures))
