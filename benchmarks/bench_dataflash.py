"""Reading and replaying ArduPilot DataFlash logs against pymavlink's own pass over the file.

For each of the SITL flights of ../shared/data/ardupilot-sitl-motor-failure (a quad and a
hexa, the largest of each): pymavlink's DFReader stepping through every message (the
baseline: what any reader of the file costs at least), `quadcap.dataflash.read_dataflash` (the
messages the assessment needs, as topics), the mixer check, and the whole replay without a
config (the vehicle identified from the log, epsilon measured, both passes), each the best of
three as a ratio against the baseline of the same file in the same run.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from pymavlink import DFReader
from quadcap import dataflash, mixer, replay
from timing import best_of, recorded

FOLDER = Path(__file__).resolve().parents[2] / "shared" / "data" / "ardupilot-sitl-motor-failure"


def every_message(path: Path) -> int:
    with contextlib.redirect_stderr(io.StringIO()):
        reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    count = 0
    while reader.recv_msg() is not None:
        count += 1
    return count


def main() -> None:
    if not FOLDER.is_dir():
        print(f"no SITL logs at {FOLDER}: nothing measured")
        return
    for prefix in ("quad-x", "hexa-x"):
        measure(max(FOLDER.glob(f"{prefix}-*.bin"), key=lambda p: p.stat().st_size))


def measure(path: Path) -> None:
    base, count = best_of(lambda: every_message(path), 3)
    read, raw = best_of(lambda: dataflash.read_dataflash(path), 3)
    check, _ = best_of(lambda: mixer.check_outputs(raw, tuple(range(1, 7))), 3)
    whole, run = best_of(lambda: replay.replay(path, None), 3)
    span = run.summary["window"][1] - run.summary["window"][0]
    print(
        f"{path.name}: {path.stat().st_size / 1e6:.2f} MB, {count} messages, {span:.0f} s of flight"
    )
    print(f"  pymavlink, every message (baseline)  {base:.3f} s")
    print(f"  read_dataflash                       {read / base:.2f} x baseline")
    print(f"  mixer check                          {check / base:.3f} x baseline")
    print(f"  replay without a config              {whole / base:.2f} x baseline")


if __name__ == "__main__":
    with recorded(__file__):
        main()
