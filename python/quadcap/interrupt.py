"""Ctrl-C and SIGTERM during a long C++ call: every run stops within 0.5 s.

Python runs signal handlers only in the main thread and only between bytecodes, so a C++ call
that holds the main thread for a minute defers Ctrl-C by a minute. `call` therefore runs the
call in a worker thread (the C++ side releases the GIL) while the main thread waits in short
slices, so that the handler runs at once; on KeyboardInterrupt (the CLI turns SIGTERM into one)
it sets the C++ cancellation flag (cpp/include/quadcap/cancel.hpp), which every long loop checks
about every millisecond, joins the worker and re-raises. The same flag's progress count
(trials, steps finished) feeds the progress bars.

Every run module calls its long C++ functions through `call`.

Under the command line (`install`), writing a result file is `deferred`: a signal during the
write is held (raised inside h5py it could be swallowed by a callback, "Exception ignored") and
acted on at the writer's next `checkpoint` (between datasets, or at once while a run that
streams to the file computes its next stretch in `call`) or when it returns, before the rename:
the temporary file is removed and the command reports "interrupted". During the commit
(`finishing` to `committed`: the renames) signals are held; after it a signal ends the command
at once, saying that the files in place are complete, even while it is blocked writing to a
full pipe. So a completed write is never reported as interrupted, an interrupted one never as
written, and a signal is never ignored. SIGHUP (a closed terminal or ssh session) is handled
like SIGTERM.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from typing import Any, NoReturn, TypeVar

T = TypeVar("T")
POLL = 0.05  # s between looks at the worker and the progress count
EXIT_CODE = 130  # an interrupted command: 128 + SIGINT, as shells report Ctrl-C
MESSAGE = "quadcap: interrupted"  # on stderr
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_finishing = False
_committed: list[str] | None = None  # the files in place once the commit is over
# depth: `deferred` blocks open; pending: a signal held; received: a signal came at all.
_held = {"depth": 0, "pending": False, "received": False}


def _leave_committed() -> NoReturn:
    """A signal after the commit: ends the command at once (no flush: stdout may be a full
    pipe), saying that its files are in place."""
    files = ", ".join(_committed or [])
    os.write(2, f"{MESSAGE} after writing {files} (complete)\n".encode(errors="replace"))
    os._exit(EXIT_CODE)


def _on_signal(signum: int, frame: Any) -> None:
    if _committed is not None:
        _leave_committed()
    _held["received"] = True
    if _finishing:  # renaming the outputs into place: acted on when that is done
        _held["pending"] = True
        return
    if _held["depth"]:
        _held["pending"] = True
        return
    raise KeyboardInterrupt


def checkpoint() -> None:
    """Inside `deferred`: acts on a held signal now (the writer calls this between datasets,
    where raising is safe)."""
    if _held["pending"]:
        _held["pending"] = False
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Signals inside the block are held and raised as KeyboardInterrupt when it ends."""
    _held["depth"] += 1
    try:
        yield
    finally:
        _held["depth"] -= 1
    if not _held["depth"] and _held["pending"]:
        _held["pending"] = False
        raise KeyboardInterrupt


def install() -> None:
    """Ctrl-C, SIGTERM and SIGHUP raise KeyboardInterrupt until `finishing` (the CLI calls
    this)."""
    global _finishing, _committed
    _finishing, _committed = False, None
    _held.update(depth=0, pending=False, received=False)
    for sig in SIGNALS:
        signal.signal(sig, _on_signal)
    sys.unraisablehook = _unraisable
    # matplotlib's warning when a signal broke its import of Axes3D (`swallowed`): the
    # interruption is reported instead (quadcap draws nothing in 3-D).
    warnings.filterwarnings("ignore", message="Unable to import Axes3D", category=UserWarning)


def _unraisable(info: Any) -> None:
    """Our KeyboardInterrupt raised where Python cannot propagate it (a weakref callback, such
    as importlib's module-lock clean-up while a signal lands in an import) is not printed as
    "Exception ignored": it is `received`, and acted on at the commit or the command's end.
    Anything else is reported as Python reports it."""
    if isinstance(info.exc_value, KeyboardInterrupt):
        _held["received"] = True
        return
    sys.__unraisablehook__(info)


def by_signal(exc: BaseException) -> bool:
    """Whether `exc` is an interruption, or came from one: a signal during the import of a
    compiled module (SciPy's, pybind11's) surfaces as ImportError "initialization failed"
    raised from the KeyboardInterrupt."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def worker() -> None:
    """A worker process of a command (run first in it): Ctrl-C and a hang-up, which reach the
    whole process group, are ignored, SIGTERM kills, and so does the death of the command (Linux
    PR_SET_PDEATHSIG), so no worker outlives it. The command stops its workers itself when
    interrupted (terminates them) and removes what they wrote (formats.hdf5.together). A
    signal the command held while it forked (`deferred`) is the command's, not the worker's:
    the held state the fork copied is cleared."""
    _held["pending"], _held["depth"] = False, 0
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # the command died before the call: nothing would signal us
        os._exit(1)


def leave() -> NoReturn:
    """Ends an interrupted command with EXIT_CODE at once; its clean-up (temporary files, worker
    threads and processes, the Dask client) has run while the interruption unwound. Not through
    interpreter finalisation: CPython then turns the exit code into death by SIGINT once an
    interrupt has passed through some nested run of Python code (seen when Ctrl-C lands in the
    imports under `python -m`), whatever code the program chose."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(EXIT_CODE)


def finishing() -> None:
    """Results are about to be renamed into place: a signal is held until `committed` (no-op
    unless `install` replaced the handlers)."""
    global _finishing
    _finishing = signal.getsignal(signal.SIGINT) is _on_signal
    if _finishing and _held["received"]:  # an interruption a library swallowed: act on it now
        _finishing = False
        raise KeyboardInterrupt


def swallowed() -> bool:
    """Whether a signal came that has not ended the command: a library caught the
    KeyboardInterrupt, or the ImportError "initialization failed" it becomes inside a compiled
    module's import (matplotlib imports Axes3D under `except Exception` and warns)."""
    return bool(_held["received"])


def committed(paths: list[str]) -> None:
    """The results `paths` are in place: a signal from now on (or one held during the renames)
    ends the command at once, saying so."""
    global _committed, _finishing
    if not _finishing:
        return
    _committed = [*(_committed or []), *paths]
    _finishing = False
    if _held["pending"]:
        _leave_committed()


def ignore() -> None:
    """The command has completed and flushed its output: signals are ignored while the
    interpreter shuts down (which would otherwise reinstate their default, death by signal)."""
    if signal.getsignal(signal.SIGINT) is _on_signal:
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def call(
    func: Callable[..., T],
    *args: Any,
    progress: Callable[[int], None] | None = None,
    on_poll: Callable[[], None] | None = None,
    **kw: Any,
) -> T:
    """func(*args, **kw), interruptible; progress(n) is called with the units (trials, steps)
    finished since the last call, on_poll() every POLL seconds (a call that counts no units:
    a progress bar against an estimated time). Off the main thread (a Dask worker, a thread
    pool) signals never arrive, and the call runs directly."""
    if threading.current_thread() is not threading.main_thread():
        return func(*args, **kw)
    from quadcap import _core  # here: the command line's help starts without the compiled core

    _core.reset_cancel()
    outcome: dict[str, Any] = {}
    finished = threading.Event()

    def work() -> None:
        try:
            outcome["value"] = func(*args, **kw)
        except BaseException as exc:  # handed to the main thread
            outcome["error"] = exc
        finally:
            finished.set()

    # Waiting on an Event, not Thread.join: a join interrupted by KeyboardInterrupt marks a
    # running thread as stopped (CPython 3.11), and the interpreter would then exit while the
    # worker is still inside C++ (std::terminate when it asks for the GIL back).
    try:
        threading.Thread(target=work, name="quadcap-core", daemon=True).start()
    except RuntimeError as exc:  # "can't start new thread": a memory or process limit
        raise MemoryError(f"cannot start a thread: {exc}") from None
    reported = 0

    def report() -> None:
        nonlocal reported
        done = _core.progress()
        if progress is not None and done > reported:
            progress(done - reported)
            reported = done
        if on_poll is not None:
            on_poll()

    try:
        while not finished.wait(POLL):
            checkpoint()  # a signal held by a write in progress (`deferred`) stops the call too
            report()
    except BaseException:  # KeyboardInterrupt: stop the C++ loops, then leave
        _core.cancel()
        finished.wait()
        raise
    report()
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]
