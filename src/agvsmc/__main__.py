"""``python -m agvsmc`` and the ``agvsmc`` program: the command line.

Its first statements make a Ctrl-C or a SIGTERM end in one line: one that arrives while
the library loads (the first fraction of a second) ends the process with ``agvsmc:
interrupted`` (130) or ``agvsmc: terminated`` (143), as one later does. (A signal before
Python itself has started, its first ~10 ms, is Python's. The ``agvsmc`` program is the
script ``scripts/agvsmc``, which installs its handlers before it imports this module.)
Importing this module, as a docs walk does, changes nothing.
"""

import _signal  # (the C module: ``signal`` imports enum, a few milliseconds)
import os
import sys


def _leave(text: str, code: int):  # pragma: no cover - exercised in subprocess tests
    try:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()
    except Exception:  # noqa: BLE001 - a closed stream: the code still says it
        pass
    os._exit(code)


def _early(signum, frame):  # pragma: no cover - exercised in subprocess tests
    if signum == _signal.SIGINT:
        _leave("agvsmc: interrupted", 130)
    _leave("agvsmc: terminated", 143)


def _install() -> None:
    _signal.signal(_signal.SIGINT, _early)
    _signal.signal(_signal.SIGTERM, _early)


# at once when this is the program: ``python -m agvsmc``, or the ``agvsmc`` script
# (scripts/agvsmc, which imports this module, then calls console)
if __name__ == "__main__" or os.path.basename(sys.argv[0] if sys.argv else "") == "agvsmc":
    _install()


def console() -> None:  # pragma: no cover - exercised in subprocess tests
    """Load the command line and run it (:func:`agvsmc.cli.console`)."""
    _install()
    try:
        from .cli import console as run
    except KeyboardInterrupt:  # (a library's own handler, while it loaded)
        _leave("agvsmc: interrupted", 130)
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)  # main's: KeyboardInterrupt
    run()


if __name__ == "__main__":
    console()
