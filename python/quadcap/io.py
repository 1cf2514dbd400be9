"""HDF5 results: one file per run, written atomically (a temporary file renamed into place)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

import quadcap


@contextlib.contextmanager
def results_file(path: str | Path, *, config_text: str, seed: int | None) -> Iterator[h5py.File]:
    """Opens a new HDF5 file for writing with quadcap's root attributes (validated config YAML,
    package version, seed, creation time). The file appears at `path` only if the block
    completes; on any error nothing is left behind."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would outlive the rename
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["config"] = config_text
            f.attrs["quadcap_version"] = quadcap.__version__
            f.attrs["seed"] = -1 if seed is None else seed
            f.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
            yield f
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_series(group: h5py.Group, name: str, data: np.ndarray, units: str) -> h5py.Dataset:
    """A compressed dataset with a units attribute."""
    kwargs = (
        {"compression": "gzip", "shuffle": True} if np.ndim(data) > 0 and np.size(data) > 1 else {}
    )
    ds = group.create_dataset(name, data=data, **kwargs)
    ds.attrs["units"] = units
    return ds
