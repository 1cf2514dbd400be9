"""The `quadcap` command and `python -m quadcap`.

Ctrl-C and SIGTERM are taken over before the command line's imports (click, NumPy: about a
tenth of a second), so that a signal then also ends in "interrupted" and exit code 130 rather
than a traceback or death by signal. Only the interpreter's own start-up, before this module
runs, keeps the default handling.
"""

import sys

from quadcap import interrupt


def run() -> None:
    interrupt.install()
    try:
        from quadcap.cli import main

        main()
    except SystemExit as exc:
        if exc.code == interrupt.EXIT_CODE:
            interrupt.leave()
        raise
    except BaseException as exc:  # during the import: the command line reports the rest itself
        if not interrupt.by_signal(exc):
            raise
        print(interrupt.MESSAGE, file=sys.stderr)
        interrupt.leave()


if __name__ == "__main__":
    run()
