"""The `quadcap` command and `python -m quadcap`.

Ctrl-C and SIGTERM are taken over before the command line's imports (click, NumPy: about a
tenth of a second), so that a signal then also ends in "interrupted" and exit code 130 rather
than a traceback or death by signal. Only the interpreter's own start-up, before this module
runs, keeps the default handling. The first handlers come from `_signal`, the interpreter's
built-in module: `signal` itself imports enum, which on a loaded machine takes long enough
for a Ctrl-C to land in it.
"""

import _signal
import os


def _interrupted_early(signum: int, frame: object) -> None:
    """A signal before quadcap.interrupt's handlers are in place (while it is imported):
    nothing has been written yet, so the command ends at once, as an interruption."""
    os.write(2, b"quadcap: interrupted\n")  # interrupt.MESSAGE
    os._exit(130)  # interrupt.EXIT_CODE


for _sig in (_signal.SIGINT, _signal.SIGTERM, _signal.SIGHUP):
    _signal.signal(_sig, _interrupted_early)

import errno  # noqa: E402
import sys  # noqa: E402

# One OpenBLAS thread (quadcap's heavy work is its C++ core; BLAS serves small fits): under a
# memory limit OpenBLAS's thread pool retries its buffer allocations for minutes on the main
# thread, holding the GIL, so that no signal handler can run. Set before NumPy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _address_space_left() -> float:
    """Bytes this process may still map under RLIMIT_AS (`ulimit -v`); infinity without one."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft == resource.RLIM_INFINITY:
            return float("inf")
        with open("/proc/self/statm") as f:
            return float(soft - int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE"))
    except (ImportError, OSError, ValueError):  # pragma: no cover - not Linux
        return float("inf")


class _RoomToLoad:
    """Refuses the first import of a library that does not survive running out of memory as
    it loads (a MemoryError: the one 'out of memory' line) when the address-space limit leaves
    less than it takes. NumPy and SciPy: OpenBLAS's initialisation takes a 32 MB buffer and,
    without room for it, retries for minutes holding the GIL or prints its own message and
    exits (each library maps about 80 MB, buffer included). Matplotlib: its compiled modules
    (FreeType, Agg) died by SIGSEGV when their initialisation ran short (pyplot and Agg map
    about 41 MB)."""

    need = {"numpy": 100 << 20, "scipy": 100 << 20, "matplotlib": 48 << 20}

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        need = self.need.pop(name, None)
        if need is not None:
            room = _address_space_left()
            if room < need:
                raise MemoryError(
                    f"loading {name} needs about {need >> 20} MB of address space, "
                    f"{max(room, 0) / 2**20:.0f} MB is left under the limit"
                )


sys.meta_path.insert(0, _RoomToLoad())  # type: ignore[arg-type]

from quadcap import interrupt  # noqa: E402


def run() -> None:
    try:
        interrupt.install()  # its handlers raise KeyboardInterrupt from their first line on
        from quadcap.cli import main

        if interrupt.swallowed():  # a signal in the imports a library swallowed (the CLI's
            raise KeyboardInterrupt  # own install would forget it)
        main()
    except SystemExit as exc:
        if exc.code == interrupt.EXIT_CODE:
            interrupt.leave()
        raise
    except BaseException as exc:  # during the import: the command line reports the rest itself
        if _out_of_memory(exc):
            os.write(2, b"quadcap: error: out of memory (loading the program's libraries)\n")
            os._exit(1)  # nothing is written yet; the interpreter's shutdown may need memory too
        if not interrupt.by_signal(exc):
            raise
        print(interrupt.MESSAGE, file=sys.stderr)
        interrupt.leave()


# What an ImportError says when a compiled library could not load for want of memory: the
# loader could not map it (NumPy wraps the loader's message), or its module's initialisation
# ran out and CPython kept only the text (matplotlib's "FT2Font: PyType_Ready failed:
# MemoryError: <EMPTY MESSAGE>").
_IMPORT_OUT_OF_MEMORY = ("failed to map segment", "MemoryError")


def _out_of_memory(exc: BaseException) -> bool:
    """A MemoryError of an import (the command line's own, or a command's lazy one the command
    line did not take: a compiled library that could not load under a memory limit is an
    ImportError, _IMPORT_OUT_OF_MEMORY; the import system's own listing of a package folder an
    OSError ENOMEM)."""
    seen: BaseException | None = exc
    while seen is not None:
        if (
            isinstance(seen, MemoryError)
            or (
                isinstance(seen, ImportError)
                and any(text in str(seen) for text in _IMPORT_OUT_OF_MEMORY)
            )
            or (isinstance(seen, OSError) and seen.errno == errno.ENOMEM)
        ):
            return True
        seen = seen.__cause__ or seen.__context__
    return False


if __name__ == "__main__":
    run()
