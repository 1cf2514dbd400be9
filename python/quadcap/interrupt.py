"""Ctrl-C and SIGTERM during a long C++ call (issue 11: every run stops within 0.5 s).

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
the temporary file is removed and the command reports "interrupted". After `finishing` (just
before the rename) signals are no-ops: the file in place is final and the command goes on to
report it. So a completed write is never reported as interrupted and an
interrupted one never as written.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, NoReturn, TypeVar

T = TypeVar("T")
POLL = 0.05  # s between looks at the worker and the progress count
EXIT_CODE = 130  # an interrupted command: 128 + SIGINT, as shells report Ctrl-C
MESSAGE = "quadcap: interrupted"  # on stderr
_finishing = False
_held = {"depth": 0, "pending": False}


def _on_signal(signum: int, frame: Any) -> None:
    if _finishing:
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
    """Ctrl-C and SIGTERM raise KeyboardInterrupt until `finishing` (the CLI calls this)."""
    global _finishing
    _finishing = False
    _held.update(depth=0, pending=False)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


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
    """A worker process of a command (its pool's initializer): Ctrl-C, which reaches the whole
    process group, is ignored and SIGTERM kills. The command stops its workers itself when
    interrupted (terminates them) and removes what they wrote (formats.hdf5.together)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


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
    """A result is about to be renamed into place: from now on the command completes (no-op
    unless `install` replaced the handlers)."""
    global _finishing
    _finishing = signal.getsignal(signal.SIGINT) is _on_signal
    if _finishing:  # ignored by the OS, so that interpreter shutdown cannot reinstate the default
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def call(
    func: Callable[..., T], *args: Any, progress: Callable[[int], None] | None = None, **kw: Any
) -> T:
    """func(*args, **kw), interruptible; progress(n) is called with the units (trials, steps)
    finished since the last call. Off the main thread (a Dask worker, a thread pool) signals
    never arrive, and the call runs directly."""
    if threading.current_thread() is not threading.main_thread():
        return func(*args, **kw)
    from quadcap import _core  # here: `quadcap --help` starts without the compiled core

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
    threading.Thread(target=work, name="quadcap-core", daemon=True).start()
    reported = 0

    def report() -> None:
        nonlocal reported
        done = _core.progress()
        if progress is not None and done > reported:
            progress(done - reported)
            reported = done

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
