from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from quadcap.config import parse_config
from quadcap.schema import packaged_config, read_yaml

# The shared data sets (real flight logs) beside the repository, ../shared/data.
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared/data"


@pytest.hookimpl(tryfirst=True)  # before `-m` selects by the markers
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Two markers that make tests `slow` (run by `-m slow`, which .ci/run runs too):

    - `@pytest.mark.shared_data("rflymad-hil-motor-failure", ...)`: the test reads those files or
      folders under SHARED_DATA, a real-data check; it is skipped with the reason when one of
      them is absent (a clone without ../shared).
    - `@pytest.mark.sampled(n)` on a parametrized sweep whose cases are each a process of its own:
      the default selection runs every n-th case (the first, the n+1-th, ...), `-m slow` the
      others, so that the default still sees each kind of case once in n.
    """
    seen: dict[tuple[str, str], int] = {}
    for item in items:
        sampled = item.get_closest_marker("sampled")
        if sampled is not None:
            key = (item.nodeid.split("::")[0], getattr(item, "originalname", item.name))
            index = seen[key] = seen.get(key, -1) + 1
            if index % sampled.args[0]:
                item.add_marker(pytest.mark.slow)
        names = [name for mark in item.iter_markers("shared_data") for name in mark.args]
        if not names:
            continue
        item.add_marker(pytest.mark.slow)
        missing = [name for name in names if not (SHARED_DATA / name).exists()]
        if missing:
            item.add_marker(pytest.mark.skip(reason=f"{SHARED_DATA / missing[0]} is absent"))


@pytest.fixture(scope="session")
def paper_data() -> dict:
    """The packaged paper scenario as a mapping (copy it before changing it)."""
    return read_yaml(packaged_config("paper.yaml"))


@pytest.fixture
def paper(paper_data):
    """A function that builds a validated config from the paper scenario plus overrides."""

    def make(**sections):
        data = copy.deepcopy(paper_data)
        for key, value in sections.items():
            if isinstance(value, dict) and isinstance(data.get(key), dict):
                data[key].update(value)
            else:
                data[key] = value
        return parse_config(data)

    return make


@pytest.fixture
def write_yaml(tmp_path: Path):
    import yaml

    def write(data: dict, name: str = "config.yaml") -> Path:
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    return write


def loopback_cluster(distributed: Any, workers: int = 1) -> Any:
    """A Dask LocalCluster (of the `distributed` module given) on 127.0.0.1: `workers`
    in-process workers of two threads, no dashboard, and the scheduler's HTTP server on a free
    port (by default it takes 8787 and warns when another process holds it; also for
    benchmarks/bench_epsilon.py)."""
    return distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=2,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    )


@pytest.fixture(scope="module")
def local_cluster():
    """A Dask LocalCluster on 127.0.0.1 (threads, one worker); skips without quadcap[dask]."""
    with loopback_cluster(pytest.importorskip("distributed")) as cluster:
        yield cluster
