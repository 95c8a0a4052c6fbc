"""``python -m agvsmc`` and the ``agvsmc`` program: the command line.

This module loads nothing but the standard library before it has made a Ctrl-C or a
SIGTERM end in one line: one that arrives while the library loads (the first fraction of
a second) ends the process with ``agvsmc: interrupted`` (130) or ``agvsmc: terminated``
(143), as one later does.
"""

import os
import signal
import sys


def console() -> None:  # pragma: no cover - exercised in subprocess tests
    """Load the command line and run it (:func:`agvsmc.cli.console`)."""
    signal.signal(signal.SIGTERM, _terminated_early)
    try:
        from .cli import console as run
    except KeyboardInterrupt:
        _leave("agvsmc: interrupted", 130)
    run()


def _terminated_early(signum, frame):  # pragma: no cover - exercised in subprocess tests
    _leave("agvsmc: terminated", 143)


def _leave(text: str, code: int):  # pragma: no cover - exercised in subprocess tests
    try:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()
    except Exception:  # noqa: BLE001 - a closed stream: the code still says it
        pass
    os._exit(code)


if __name__ == "__main__":  # (importing the module, as a docs walk does, runs nothing)
    console()
