"""The ``agvsmc`` process around a command: signals, standard streams, printed lines, exit.

What the command line needs of the operating system, apart from its parsing (:mod:`.cli`):
a Ctrl-C ends in ``agvsmc: interrupted`` and exit code 130, a SIGTERM in ``agvsmc:
terminated`` and 143, however deep in a library it lands (:func:`guarded`, :func:`leave`);
a closed standard stream is ``/dev/null``; a printed line cannot rewrite the terminal
(:func:`emit`, :func:`one_line`).
"""

from __future__ import annotations

import os
import re
import signal
import sys
import threading
import time
import warnings
from typing import Callable

from ._extras import DASK_LOG
from .validation import ECHO_LIMIT, echo

__all__ = [
    "Terminated",
    "OutputError",
    "guarded",
    "leave",
    "signal_code",
    "emit",
    "one_line",
    "say",
    "Progress",
    "MAX_MESSAGE",
]


class Terminated(BaseException):
    """SIGTERM arrived (raised by the handler :func:`guarded` installs)."""


class OutputError(Exception):
    """Standard output cannot be written (a full disk, a closed pipe)."""


def on_sigterm(signum, frame):  # pragma: no cover - exercised in a subprocess test
    raise Terminated()


def guarded(run: Callable[[], int]) -> int:
    """``run()``'s exit code, with SIGTERM raised as :class:`Terminated`, closed standard
    streams opened on ``/dev/null``, numerical ``RuntimeWarning``\\ s silenced (the command
    reports problems in a line of its own) and a Ctrl-C or SIGTERM, however a library
    wrapped it, printed as one line: 130 or 143.

    Parameters
    ----------
    run : callable
        The command: no arguments, returns the exit code.

    Returns
    -------
    int
        ``run()``'s code, or 130 (Ctrl-C) or 143 (SIGTERM).
    """
    if os.environ.get("AGVSMC_CACHE_DIR") and not os.environ.get("MPLCONFIGDIR"):
        # keep matplotlib's font cache with agvsmc's own (README: files outside --out)
        os.environ["MPLCONFIGDIR"] = os.path.join(os.environ["AGVSMC_CACHE_DIR"], "matplotlib")
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, on_sigterm) if in_main else None
    streams, hook = (sys.stdout, sys.stderr), sys.unraisablehook
    sys.unraisablehook = _unraisable
    try:
        _open_closed_streams()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return run()
    except BaseException as exc:  # noqa: BLE001 - a signal, however a library wrapped it
        code = signal_code(exc)
        if code is None:
            raise
        print("agvsmc: interrupted" if code == 130 else "agvsmc: terminated", file=sys.stderr)
        return code
    finally:
        sys.stdout, sys.stderr = streams
        sys.unraisablehook = hook
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def leave(main: Callable[[], int]) -> None:  # pragma: no cover - exercised in subprocess tests
    """Run ``main``, then end the process at once with its code, once its output is
    flushed. The interpreter's own shutdown is skipped: Dask's exit handlers and threads
    run in it, and a signal there (a Ctrl-C just after "agvsmc: interrupted") ended the
    process with no code of ours.

    Parameters
    ----------
    main : callable
        The command line: no arguments, returns the exit code.
    """
    try:
        code = main()
    except KeyboardInterrupt:  # in the instant after main's own handler: still one line
        print("agvsmc: interrupted", file=sys.stderr)
        code = 130
    except Terminated:
        print("agvsmc: terminated", file=sys.stderr)
        code = 143
    for signum in (signal.SIGINT, signal.SIGTERM):  # the code is decided: nothing to stop
        signal.signal(signum, signal.SIG_IGN)
    finalizers = getattr(sys.modules.get("multiprocessing.util"), "_run_finalizers", None)
    if finalizers is not None:  # release what multiprocessing holds, as Python's exit does
        try:
            finalizers(0)
        except Exception:  # noqa: BLE001 - nothing left to report it to
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed or broken stream: nothing to add
            pass
    os._exit(code)


def signal_code(exc: BaseException | None) -> int | None:
    """130 or 143 when ``exc`` is a Ctrl-C or a SIGTERM, or was raised while handling one
    (Dask re-raises an interrupted wait as its own error), else None.

    Parameters
    ----------
    exc : BaseException or None
        The exception, followed through its causes and contexts.

    Returns
    -------
    int or None
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return 130
        if isinstance(exc, Terminated):
            return 143
        exc = exc.__cause__ or exc.__context__
    return None


def _unraisable(info) -> None:  # pragma: no cover - exercised in subprocess tests
    """An exception Python cannot raise (in a finaliser or a garbage-collection callback:
    Dask has several). A Ctrl-C or SIGTERM that landed there is sent again a moment later,
    from another thread, so that it stops the command (raised here it would be lost
    again); any other is Dask's to report (:data:`agvsmc._extras.DASK_LOG`)."""
    try:
        code = signal_code(info.exc_value) if info.exc_value is not None else None
        if code is None:
            if os.environ.get(DASK_LOG):
                sys.__unraisablehook__(info)
            return
    except BaseException as exc:  # noqa: BLE001 - a signal in this very hook
        code = signal_code(exc)
        if code is None:
            return
    signum = signal.SIGINT if code == 130 else signal.SIGTERM
    timer = threading.Timer(0.05, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _open_closed_streams() -> None:
    """A closed standard output or error (``>&-``) as ``/dev/null``: the command runs and
    writes its files, printing nothing there. The descriptor is opened too, so that no file
    the command opens takes its number (and a worker process's output)."""
    for fd, name in ((1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is not None:
            continue
        try:
            os.fstat(fd)
        except OSError:  # closed: take the number with /dev/null
            null = os.open(os.devnull, os.O_WRONLY)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
        setattr(sys, name, open(os.devnull, "w", encoding="utf-8"))  # noqa: SIM115


#: ASCII control characters (but tab and line feed) a printed line shows escaped.
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f]")

#: Longest message line the command prints (a last guard: messages cut what they echo).
MAX_MESSAGE = 1000


def printable(text: str) -> str:
    """``text`` with every character that is not printable escaped, but its tabs and line
    breaks: a control character or a Unicode format character (a right-to-left override)
    in a value cannot rewrite the terminal. The paths a line shows are escaped whole where
    it is built (:func:`~agvsmc.validation.echo`), line breaks included."""
    if text.isascii():
        return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)
    return "".join(c if c.isprintable() or c in "\n\t" else repr(c)[1:-1] for c in text)


def emit(text: str) -> None:
    """Write ``text`` to stdout, what is not printable escaped (:func:`printable`), and
    flush; a failure (a full disk, a closed pipe) is an :class:`OutputError` of the
    command, raised before any file is put in place.

    Parameters
    ----------
    text : str
        What to print.
    """
    text = printable(text)
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except OSError as exc:
        try:  # later flushes (at exit) must not fail again
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        raise OutputError(f"cannot write to standard output: {exc.strerror or exc}") from None


#: A quoted value longer than the echo limit in a message (one that was not cut where the
#: message was built), and a run of characters without a space.
_LONG_QUOTED = re.compile("(?<![A-Za-z0-9])'([^']{%d,})'(?![A-Za-z0-9])" % (ECHO_LIMIT + 1))
_LONG_WORD = re.compile(r"\S{%d,}" % (ECHO_LIMIT + 1))


def _cut(text: str) -> str:
    end = text[-1] if text[-1] in ":;," else ""  # (a file name's colon, before its reason)
    body = text[: len(text) - len(end)]
    return f"{body[:ECHO_LIMIT]}... ({len(body)} characters){end}"


def one_line(message) -> str:
    """A message as one line of at most :data:`MAX_MESSAGE` characters, control characters
    escaped: a name or path with a line break or an ANSI escape in it cannot spoof more
    lines or rewrite the terminal. A quoted value is cut to :data:`ECHO_LIMIT` characters
    (``'...'... (N characters)``), and in a line that is still too long so is every long
    word (a file name): the reason after it stays in view.

    Parameters
    ----------
    message : object
        The message (its ``str``).

    Returns
    -------
    str
    """
    text = str(message)
    text = echo(text, quote=False, limit=4 * len(text) + 1)  # (escaped, whole)
    text = _LONG_QUOTED.sub(lambda m: "'" + _cut(m.group(1)).replace("...", "'...", 1), text)
    if len(text) > MAX_MESSAGE:
        text = _LONG_WORD.sub(lambda m: _cut(m.group()), text)
    return echo(text, quote=False, limit=MAX_MESSAGE)


def say(kind: str, message) -> None:
    """``agvsmc: KIND: MESSAGE`` on stderr, in one line (:func:`one_line`).

    Parameters
    ----------
    kind : str
        ``error``, ``warning``, ``note``, or the command's name (progress lines).
    message : object
        The message.
    """
    print(f"agvsmc: {kind}: {one_line(message)}", file=sys.stderr, flush=True)


class Progress:
    """Progress of a long command on stderr: a bar on a terminal, else a line every 30 s
    (nothing when ``quiet``).

    Parameters
    ----------
    what : str
        The command, named in the lines.
    quiet : bool
        Show nothing.
    """

    def __init__(self, what: str, quiet: bool = False):
        self.what, self.quiet, self.last = what, quiet, 0.0
        self.tty = sys.stderr.isatty()

    def show(self, fraction: float, text: str, final: bool) -> None:
        """Show ``text`` with ``fraction`` of the work done.

        Parameters
        ----------
        fraction : float
            Of the work done, 0 to 1.
        text : str
            The counts, rate and ETA.
        final : bool
            The last time (the bar ends its line).
        """
        if self.quiet:
            return
        if self.tty:
            bar = "#" * int(30 * min(1.0, fraction))
            end = "\n" if final else ""
            print(f"\r[{bar:.<30s}] {text}\033[K", end=end, file=sys.stderr, flush=True)
        elif final or time.monotonic() - self.last >= 30.0:
            say(self.what, text)
            self.last = time.monotonic()

    @staticmethod
    def eta(done: float, total: float, elapsed: float) -> str:
        """``ETA 12 s`` (or minutes) at the rate so far.

        Parameters
        ----------
        done, total : float
            The work done and all of it.
        elapsed : float
            Seconds since the start.

        Returns
        -------
        str
        """
        if done <= 0 or elapsed <= 0:
            return "ETA -"
        left = elapsed * (total - done) / done
        return f"ETA {left:.0f} s" if left < 120 else f"ETA {left / 60:.0f} min"
