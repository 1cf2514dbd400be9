"""Ctrl-C and SIGTERM during real runs: real signals sent to real `quadcap`
subprocesses while their C++ loops run. Each must stop within the bound (the loops check the
cancellation flag about every millisecond; 0.5 s is the promise, the test allows for a loaded
machine), print "quadcap: interrupted", exit 130 and leave no file or temporary file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

LATENCY_BOUND = 2.0  # s from the signal to the process's exit
PROGRESS_BOUND = 120.0  # s to wait for a sign of progress (idle: about a second)
LONG_SIM = "airframe: {preset: paper}\nsim: {duration: 2000}\nassessment: {epsilon: 0.4, N: 4}\n"
# Each runs far longer than the start-up delay: a 2e6-trial Monte Carlo (minutes), a 2e6-step
# simulation (about 3 s), rho_T up to N = 40 (hours), the hexacopter's facet table and its margins.
RUNS = {
    "epsilon": ["epsilon", "--trials", "2000000", "--allow-large", "--quiet"],
    "simulate": ["simulate", "long.yaml", "--quiet"],
    "rho-convergence": ["rho-convergence", "--max-steps", "40", "--allow-large", "--quiet"],
    "fit-rho": ["fit-rho", "hexa-pnpnpn", "--quiet", "-o", "fit.h5"],
}


def start(args: list[str], folder: Path) -> subprocess.Popen:
    (folder / "long.yaml").write_text(LONG_SIM)
    return subprocess.Popen(
        [sys.executable, "-m", "quadcap", *args],
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name != "long.yaml")


# Signs of progress of a quadcap process, read from /proc, so that a signal lands in the phase
# it is meant for however loaded the machine is (a fixed delay lands elsewhere when it is).


def wait_for(proc: subprocess.Popen, sign: Callable[[subprocess.Popen], bool], what: str) -> None:
    deadline = time.monotonic() + PROGRESS_BOUND
    while not sign(proc):
        assert proc.poll() is None, (what, proc.communicate())
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def handlers_in_place(proc: subprocess.Popen) -> bool:
    """quadcap.__main__ has taken the signals over (its first lines): SIGTERM is caught, which
    the interpreter alone never does."""
    try:
        status = Path(f"/proc/{proc.pid}/status").read_text()
    except FileNotFoundError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & 1 << (signal.SIGTERM - 1))


def in_the_run(proc: subprocess.Popen) -> bool:
    """The run's long C++ call has begun: interrupt.call's worker thread exists (start-up,
    imports and config are over; no thread is started before)."""
    try:
        return len(os.listdir(f"/proc/{proc.pid}/task")) > 1
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("name", list(RUNS))
def test_a_signal_stops_the_run_at_once(name, sig, tmp_path):
    proc = start(RUNS[name], tmp_path)
    wait_for(proc, in_the_run, "the run's C++ loop")  # start-up is over
    sent = time.perf_counter()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    latency = time.perf_counter() - sent
    print(f"{name} {sig.name}: stopped {latency * 1e3:.0f} ms after the signal")
    assert err.strip() == "quadcap: interrupted", err[-2000:]  # click adds a newline
    assert proc.returncode == 130
    assert out == ""
    assert files(tmp_path) == []
    assert latency < LATENCY_BOUND


@pytest.mark.slow  # ten runs of a 1000 s flight: about 30 s
def test_a_write_is_either_reported_or_undone(tmp_path):
    """Signals at a sweep of moments through a run and its HDF5 write: a run that reports
    "wrote" has its file in place, one that reports "interrupted" has none, and no temporary
    file is ever left (the rename is the commit point; a signal after it ends the command at
    once, saying that the file in place is complete)."""
    folder = tmp_path / "full"
    folder.mkdir()
    (folder / "long.yaml").write_text(LONG_SIM.replace("2000", "1000"))
    args = [sys.executable, "-m", "quadcap", "simulate", "long.yaml", "-o", "out.h5", "--quiet"]
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
    # The moments count from the start of the run's C++ loop, in fractions of the run (loop and
    # write) measured the same way: the start-up, which a loaded machine stretches most, is not
    # in them, and the first signal lands in the loop.
    proc = subprocess.Popen(args, cwd=folder, **pipes)
    wait_for(proc, in_the_run, "the run's C++ loop")
    begin = time.perf_counter()
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    whole = time.perf_counter() - begin
    outcomes = set()
    for i, fraction in enumerate((0.0, 0.3, 0.5, 0.65, 0.75, 0.85, 0.9, 0.95, 1.0)):
        run = tmp_path / f"run{i}"
        run.mkdir()
        (run / "long.yaml").write_text(LONG_SIM.replace("2000", "1000"))
        proc = subprocess.Popen(args, cwd=run, **pipes)
        wait_for(proc, in_the_run, "the run's C++ loop")
        time.sleep(whole * fraction)
        proc.send_signal(signal.SIGINT if i % 2 else signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        left = sorted(p.name for p in run.iterdir() if p.name != "long.yaml")
        if proc.returncode == 0:
            assert b"wrote" in out and left == ["out.h5"], (out, err, left)
            outcomes.add("written")
        elif b"complete" in err:  # after the rename, before the summary was printed
            assert proc.returncode == 130, err
            assert err.strip() == b"quadcap: interrupted after writing out.h5 (complete)", err
            assert left == ["out.h5"], left
            outcomes.add("committed")
        else:
            assert proc.returncode == 130, err
            assert err.strip() == b"quadcap: interrupted" and b"wrote" not in out, (out, err)
            assert left == [], left
            outcomes.add("interrupted")
    assert "interrupted" in outcomes  # the sweep did reach into the run (fraction 0 does)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_start_up_is_an_interruption_too(sig, tmp_path):
    """Signals at a sweep of moments through the start-up (the imports of the command line,
    then of the run): each run ends in "interrupted" and exit 130, or, when the signal came
    while the interpreter itself was still starting (before quadcap.__main__ runs), by the
    signal; never in a traceback through quadcap's command line, and never with a file left."""
    codes = []
    for i, delay in enumerate((0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.3, 0.45)):
        folder = tmp_path / f"run{i}"
        folder.mkdir()
        proc = start(["simulate", "paper", "-o", "out.h5", "--quiet"], folder)
        if delay >= 0.1:  # the later ones count from quadcap's taking the signals over, so
            # that they land in its start-up however loaded the machine is
            wait_for(proc, handlers_in_place, "quadcap's signal handlers")
            delay -= 0.1
        time.sleep(delay)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        codes.append(proc.returncode)
        if proc.returncode == 0:  # an idle machine finished the run first
            assert "wrote" in out and files(folder) == ["out.h5"], (out, err)
            continue
        if proc.returncode == 130:
            assert err.strip() == "quadcap: interrupted", err
        else:  # the interpreter's own start-up, before quadcap.__main__ ran
            assert "interrupted" not in err and "quadcap/__main__.py" not in err, err
        assert files(folder) == []
    assert codes.count(130) >= 3, codes  # the later delays land in quadcap's start-up


def test_outputs_written_together_appear_together_or_not_at_all(tmp_path):
    """formats.hdf5.together: the files of one command are renamed into place when the block
    completes; an interruption between them (fit-rho's figure after its file) leaves none."""
    from quadcap.formats.hdf5 import atomic_path, together

    a, b = tmp_path / "fit.h5", tmp_path / "fit.png"
    with pytest.raises(KeyboardInterrupt), together():
        with atomic_path(a) as tmp:
            tmp.write_text("complete")
        assert not a.exists()  # written, not yet in place
        raise KeyboardInterrupt  # while the figure is drawn
    assert list(tmp_path.iterdir()) == []
    with together():
        for path in (a, b):
            with atomic_path(path) as tmp:
                tmp.write_text(path.name)
        assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.h5", "fit.png"]
    assert b.read_text() == "fit.png"


def test_replay_of_many_logs_stops_and_leaves_nothing(tmp_path):
    """24 logs on two worker processes: SIGTERM to the command alone, or SIGINT to its whole
    process group (Ctrl-C), once the first log is done. The logs not started never start, and
    neither the files of the logs already done nor the events table are left (the command
    commits them together)."""
    import os
    import shutil

    import yaml
    from quadcap.config import parse_config
    from quadcap.scenario import simulate
    from quadcap.schema import packaged_config, read_yaml
    from synthetic_log import LogPlan, write_log

    data = read_yaml(packaged_config("px4-quadx"))
    data["faults"] = [{"rotor": 2, "step": {"at": 3.0, "to": 0.7}}]
    data["sim"]["duration"] = 6.0
    ulg, _ = write_log(simulate(parse_config(data), seed=5), LogPlan(seed=2), tmp_path)
    logs = tmp_path / "logs"
    logs.mkdir()
    for i in range(24):
        shutil.copy(ulg, logs / f"log{i:02d}.ulg")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    out.mkdir()
    args = [sys.executable, "-m", "quadcap", "replay", str(logs), "--config", "config.yaml",
            "-o", str(out), "--workers", "2"]  # fmt: skip
    begin = time.perf_counter()
    subprocess.run(args, cwd=tmp_path, check=True, capture_output=True)
    whole = time.perf_counter() - begin
    assert len(list(out.iterdir())) == 26  # 24 results, the events and rotor-health tables
    for sig, group in ((signal.SIGTERM, False), (signal.SIGINT, True)):
        shutil.rmtree(out)
        out.mkdir()
        pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
        proc = subprocess.Popen(args, cwd=tmp_path, start_new_session=True, **pipes)
        # Midway by progress, not by a fixed time (a loaded machine may be done by then): the
        # first log's results are staged, 22 or more are still to come.
        deadline = time.monotonic() + 20 * whole
        while not any(p.name.endswith(".staged") for p in out.iterdir()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.01)
        sent = time.perf_counter()
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        latency = time.perf_counter() - sent
        print(f"replay of 24 logs, {sig.name}: stopped {latency * 1e3:.0f} ms after the signal")
        assert proc.returncode == 130 and err.strip() == "quadcap: interrupted", err
        assert list(out.iterdir()) == [] and latency < LATENCY_BOUND


def _checkpoint_in_worker(send) -> None:
    from quadcap import interrupt

    interrupt.worker()
    try:
        interrupt.checkpoint()
        send.send("clear")
    except KeyboardInterrupt:
        send.send("raised")


def test_a_signal_the_command_held_while_forking_stays_the_commands():
    """A worker forked while the command holds a signal (inside `interrupt.deferred`) inherits
    the held state with the fork; `interrupt.worker` clears it, so the worker's own writer does
    not raise the command's interruption (a traceback from multiprocessing in a CI run)."""
    import multiprocessing

    from quadcap import interrupt

    saved = {sig: signal.getsignal(sig) for sig in interrupt.SIGNALS}
    interrupt.install()  # the command's handlers, as the CLI has them
    try:
        context = multiprocessing.get_context("fork")
        receive, send = context.Pipe(duplex=False)
        with pytest.raises(KeyboardInterrupt):  # the command's own interruption, once out
            with interrupt.deferred():
                signal.raise_signal(signal.SIGTERM)  # held: the command is forking
                proc = context.Process(target=_checkpoint_in_worker, args=(send,))
                proc.start()
        proc.join(30)
        assert receive.recv() == "clear"
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        # The signal this test raised is not a later test's: a library call under handlers an
        # earlier in-process CLI run left would act on it at its commit (interrupt.finishing).
        interrupt._held.update(depth=0, pending=False, received=False)


def test_the_early_handler_says_what_interrupt_says():
    """quadcap.__main__ ends a signal that comes while quadcap.interrupt is imported with the
    same line and exit code as interrupt itself (read from its source: importing it would
    install its handlers in this process)."""
    import importlib.util

    from quadcap import interrupt

    spec = importlib.util.find_spec("quadcap.__main__")
    assert spec is not None and spec.origin is not None
    source = Path(spec.origin).read_text()
    assert f'os.write(2, b"{interrupt.MESSAGE}\\n")' in source
    assert f"os._exit({interrupt.EXIT_CODE})" in source
