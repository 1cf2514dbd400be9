"""SHA-256 digests of the result arrays of short runs of every command that drives the C++
core: a simulation of the packaged `paper` and `hexa-scenario` configs, the replay of a
synthetic PX4 log and of one RflyMAD log, and a small epsilon Monte Carlo. A refactor that
must keep the numbers bit-identical writes the digests before and checks them after:

    python benchmarks/digests.py --write before.json
    python benchmarks/digests.py --check before.json

Digests are of this machine's floating point (compiler, libm, BLAS); compare them on one
machine only (tests/test_specs.py checks the same invariants machine-independently).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from quadcap import epsilon, replay, scenario  # noqa: E402
from quadcap.config import parse_config  # noqa: E402
from quadcap.schema import packaged_config, read_yaml  # noqa: E402
from synthetic_log import LogPlan, write_log  # noqa: E402

RFLYMAD = Path(__file__).resolve().parents[2] / "shared/data/rflymad-hil-motor-failure"
# Summary entries that depend on the machine's load or the temporary folder
UNSTABLE = {"seconds", "workers", "log"}


def digest(value: Any) -> str:
    a = np.ascontiguousarray(np.asarray(value))
    h = hashlib.sha256(str((a.dtype.str, a.shape)).encode())
    h.update(a.tobytes())
    return h.hexdigest()


def summary_digest(summary: dict[str, Any]) -> str:
    kept = {k: v for k, v in summary.items() if k not in UNSTABLE}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=repr).encode()).hexdigest()


def config(name: str, **sections: dict[str, Any]) -> Any:
    data = read_yaml(packaged_config(name))
    for key, value in sections.items():
        data.setdefault(key, {})
        if isinstance(value, dict) and isinstance(data[key], dict):
            data[key].update(value)
        else:
            data[key] = value
    return parse_config(data)


SCENARIO_SERIES = (
    "time x k x_hat d_hat k_hat f_c capability rho_fit rho_exact rho_true process_noise "
    "measurement_noise"
).split()


def simulation(name: str, duration: float, seed: int, **sections: Any) -> dict[str, str]:
    run = scenario.simulate(config(name, sim={"duration": duration}, **sections), seed=seed)
    out = {f"{name}/{key}": digest(getattr(run.result, key)) for key in SCENARIO_SERIES}
    out[f"{name}/summary"] = summary_digest(run.summary)
    return out


def replayed(label: str, path: Path, cfg: Any) -> dict[str, str]:
    run = replay.replay(path, cfg)
    out = {f"{label}/{key}": digest(values) for key, values in run.arrays.items()}
    out[f"{label}/summary"] = summary_digest(run.summary)
    return out


def digests() -> dict[str, str]:
    out: dict[str, str] = {}
    faults = [{"rotor": 1, "step": {"at": 0.8, "to": 0.6}}]
    out.update(simulation("paper", 2.0, 11, faults=faults))
    out.update(simulation("hexa-scenario", 1.5, 12, faults=faults))
    step = [{"rotor": 2, "step": {"at": 4.0, "to": 0.7}}]
    quad = config("px4-quadx", sim={"duration": 8.0}, faults=step)
    run = scenario.simulate(quad, seed=5)
    with tempfile.TemporaryDirectory() as tmp:
        ulg, _ = write_log(run, LogPlan(seed=2), Path(tmp))
        out.update(replayed("synthetic", ulg, quad))
    out.update(replayed("rflymad", sorted(RFLYMAD.glob("*.ulg"))[0], config("rflymad-hil")))
    e = epsilon.measure_epsilon(config("paper"), 300, 7, workers=1)
    for name in ("initial_error", "final_error", "final_error_norm", "success", "crashed"):
        out[f"epsilon/{name}"] = digest(e.array(name))
    out["epsilon/summary"] = summary_digest(e.summary)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="store the digests in this JSON file")
    group.add_argument("--check", type=Path, help="compare with the digests in this JSON file")
    args = parser.parse_args()
    now = digests()
    if args.write is not None:
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} digests written to {args.write}")
        return
    before = json.loads(args.check.read_text())
    differ = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    print(f"{len(now)} digests, {len(now) - len(differ)} identical, {len(differ)} differ")
    for key in differ:
        print(f"  {key}: {before.get(key, '-')[:16]} -> {now.get(key, '-')[:16]}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
