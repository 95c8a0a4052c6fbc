"""Writing result files as one set: all new, or all as they were.

Outputs are rendered to bytes first. :func:`stage_files` writes each under a temporary name
in the target directory (checking first that no target is a directory);
:meth:`StagedFiles.commit` then moves the old versions aside, moves the new ones into
place and only then deletes the old ones. If anything fails (or the process is
interrupted) before the commit completes, every file of this set is restored to its old
version or, if it is new, removed, and the temporary files are deleted: a file that was
there before is either untouched or replaced by its complete new version, and no set is
left half old, half new. Interrupt signals are held back during the commit (a few renames),
so the commit itself is never cut in half.

:func:`check_targets` fails early (before any work) on an output directory that cannot be
written, and :class:`DirectoryLock` keeps a second agvsmc command out of a directory one is
writing (``sweep`` and ``tune``; docs/sweeps.md, "Locking").
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import math
import os
import signal
import socket
import stat
import tempfile
import threading
from pathlib import Path
from typing import Any, Mapping, Self, Sequence

from .errors import AgvsmcError, ParameterError

__all__ = [
    "figure_png",
    "to_json",
    "check_directory",
    "check_writable",
    "check_targets",
    "stage_files",
    "StagedFiles",
    "write_files",
    "stage_streamed",
    "DirectoryLock",
    "OutputDirectoryError",
    "LOCK_FILE",
]

#: The lock file of :class:`DirectoryLock`, in the directory it locks.
LOCK_FILE = ".agvsmc.lock"


class OutputDirectoryError(AgvsmcError):
    """An output directory that cannot be written, or that another agvsmc command holds."""


_SIGNALS = {signal.SIGINT, signal.SIGTERM}


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM back (delivered on leaving): a few steps never cut."""
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


def figure_png(fig, *, dpi: int = 120) -> bytes:
    """Render a matplotlib figure to PNG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(value: Any) -> str:
    """Serialise to JSON (indented, non-finite floats as ``null``, numpy scalars as numbers).

    Parameters
    ----------
    value : object
        Dicts, lists, numbers, strings.

    Returns
    -------
    str
    """
    return json.dumps(_jsonable(value), indent=2, allow_nan=False) + "\n"


def check_directory(directory: str | os.PathLike) -> Path:
    """Fail early (before any work) if ``directory`` cannot be an output directory.

    Parameters
    ----------
    directory : path
        The output directory (it need not exist yet).

    Returns
    -------
    Path

    Raises
    ------
    ParameterError
        The path holds a NUL byte (no file system takes one).
    NotADirectoryError
        If it, or its nearest existing ancestor, is not a directory.
    """
    if "\0" in os.fsdecode(os.fspath(directory)):
        raise ParameterError(
            f"output directory {os.fsdecode(os.fspath(directory))!r}: a "
            f"path cannot contain a NUL byte"
        )
    out = Path(directory)
    probe = _existing(out)
    if probe.exists() and not probe.is_dir():
        raise NotADirectoryError(f"{probe} exists and is not a directory")
    return out


def _existing(path: Path) -> Path:
    """``path``, or its nearest ancestor that exists."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable(directory: str | os.PathLike) -> Path:
    """:func:`check_directory`, and that a file can be created there: a probe file is
    created, then removed, in ``directory`` or (if it does not exist yet) in its nearest
    existing ancestor, where it would be created. A read-only file system, ``/proc`` or a
    directory without write permission fails here, before any work.

    Parameters
    ----------
    directory : path
        The output directory (it need not exist yet).

    Returns
    -------
    Path

    Raises
    ------
    OutputDirectoryError
        No file can be created there (one line naming the directory and the reason).
    """
    out = check_directory(directory)
    probe = _existing(out)
    try:
        fd, name = tempfile.mkstemp(prefix=".agvsmc-probe-", dir=probe)
    except OSError as exc:
        where = "write in it" if probe == out else f"create it in {probe}"
        raise OutputDirectoryError(f"{out}: cannot {where} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)
    return out


def check_targets(directory: str | os.PathLike, names) -> Path:
    """:func:`check_writable`, and that none of the files ``names`` exists as anything
    but a regular file (a directory of that name would fail the commit).

    Parameters
    ----------
    directory : path
        The output directory.
    names : iterable of str
        The file names to be written.

    Returns
    -------
    Path

    Raises
    ------
    ParameterError
        The path holds a NUL byte.
    NotADirectoryError
        The directory is not one.
    OutputDirectoryError
        No file can be created there.
    IsADirectoryError
        A target exists and is a directory (or another non-regular file).
    """
    check_writable(directory)
    return _check_names(directory, names)


def _check_names(directory, names) -> Path:
    out = check_directory(directory)
    for name in names:
        target = out / name
        if target.exists() and not target.is_file():
            raise IsADirectoryError(f"{target} exists and is not a regular file")
    return out


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` naming ``path`` if it names no file ("No space left on device" alone)."""
    if exc.filename is None:
        exc.filename = str(path)
    return exc


class StagedFiles:
    """New files written under temporary names, not yet in place (see :func:`stage_files`).

    Parameters
    ----------
    directory : Path
        The output directory.
    staged : list of (Path, Path)
        Each target and its temporary file.
    created : sequence of Path
        Directories created to hold them, innermost first (removed again by
        :meth:`discard` if still empty).
    """

    def __init__(
        self, directory: Path, staged: list[tuple[Path, Path]], created: Sequence[Path] = ()
    ):
        self.directory = directory
        self._staged = staged
        self._created = list(created)  # directories stage_files made, innermost first

    @property
    def targets(self) -> list[Path]:
        """The final paths, in the order given."""
        return [target for target, _ in self._staged]

    def discard(self) -> None:
        """Delete the temporary files, and the directories created for them if they are
        empty; nothing in place changes."""
        for _, tmp in self._staged:
            tmp.unlink(missing_ok=True)
        self._staged = []
        _remove_empty(self._created)
        self._created = []

    def commit(self) -> list[Path]:
        """Put every new file in place, or (on any failure) none.

        Returns
        -------
        list of Path
            The paths written.

        Raises
        ------
        OSError
            If a rename fails; every target is then as it was before.
        """
        backups: list[tuple[Path, Path | None]] = []  # (target, its old version or None)
        with _signals_held():
            try:
                for target, tmp in self._staged:
                    backup = None
                    if target.exists():
                        backup = target.with_name(f".{target.name}.{os.getpid()}.old")
                        os.replace(target, backup)
                    backups.append((target, backup))
                    os.replace(tmp, target)
            except BaseException:
                for target, backup in reversed(backups):
                    if backup is not None:
                        if backup.exists():
                            os.replace(backup, target)
                    else:
                        target.unlink(missing_ok=True)
                self.discard()
                raise
            for _, backup in backups:
                if backup is not None:
                    backup.unlink(missing_ok=True)
            done = self.targets
            self._staged, self._created = [], []
            return done

    def commit_after(self, announce: Any = None) -> list[Path]:
        """Call ``announce()`` (a command printing its summary), then :meth:`commit`; if
        it fails or is interrupted, :meth:`discard` instead: the summary is printed and
        the files are in place, or neither.

        Parameters
        ----------
        announce : callable, optional
            Called with no arguments before the files are put in place.

        Returns
        -------
        list of Path
            The paths written.
        """
        try:
            if announce is not None:
                announce()
        except BaseException:
            self.discard()
            raise
        return self.commit()


def stage_files(directory: str | os.PathLike, files: Mapping[str, bytes | str]) -> StagedFiles:
    """Write ``{file name: content}`` under temporary names in ``directory`` (created if
    missing, with its parents).

    Parameters
    ----------
    directory : path
        The output directory.
    files : mapping of str to bytes or str
        Contents by file name (str is written as UTF-8).

    Returns
    -------
    StagedFiles
        Call :meth:`~StagedFiles.commit` to put them in place, or
        :meth:`~StagedFiles.discard`.

    Raises
    ------
    OSError
        If the directory cannot be created or written (naming the file), or a target is a
        directory; any temporary file already written is deleted (and a directory this
        call created is removed again).
    """
    out = _check_names(directory, files)
    created = []
    probe = out
    while not probe.exists():
        created.append(probe)
        probe = probe.parent
    umask = os.umask(0)
    os.umask(umask)
    staged: list[tuple[Path, Path]] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, content in files.items():
            data = content.encode("utf-8") if isinstance(content, str) else content
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
                staged.append((out / name, Path(tmp)))
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual mode
            except OSError as exc:
                raise _named(exc, out / name)
    except BaseException:
        StagedFiles(out, staged, created).discard()
        raise
    return StagedFiles(out, staged, created)


def _remove_empty(directories: Sequence[Path]) -> None:
    for path in directories:  # innermost first; only while empty
        try:
            path.rmdir()
        except OSError:
            break


def write_files(directory: str | os.PathLike, files: Mapping[str, bytes | str]) -> list[Path]:
    """Write ``{file name: content}`` into ``directory`` as one set (stage, then commit).

    Parameters
    ----------
    directory : path
        The output directory (created if missing).
    files : mapping of str to bytes or str
        Contents by file name.

    Returns
    -------
    list of Path
        The paths written, in the order given.

    Raises
    ------
    OSError
        If anything cannot be written; the directory is then as it was.
    """
    return stage_files(directory, files).commit()


def stage_streamed(
    directory: str | os.PathLike, files: Mapping[str, bytes | str], writers: Mapping[str, Any]
) -> StagedFiles:
    """:func:`stage_files` of ``files``, and the files of ``writers`` written in pieces:
    ``{file name: write}``, where ``write(handle)`` writes the file's bytes to a binary
    file (a large CSV goes to the disk a chunk at a time, never whole in memory). They are
    one set: :meth:`~StagedFiles.commit` puts all in place, or none.

    Parameters
    ----------
    directory : path
        The output directory.
    files : mapping of str to bytes or str
        Contents by file name.
    writers : mapping of str to callable
        ``write(handle)`` by file name.

    Returns
    -------
    StagedFiles

    Raises
    ------
    OSError
        As :func:`stage_files`; whatever was staged is deleted again.
    """
    check_targets(directory, writers)
    staged = stage_files(directory, files)
    umask = os.umask(0)
    os.umask(umask)
    try:
        for name, write in writers.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=staged.directory)
            staged._staged.append((staged.directory / name, Path(tmp)))
            with os.fdopen(fd, "wb") as fh:
                write(fh)
            os.chmod(tmp, 0o666 & ~umask)
    except BaseException:
        staged.discard()
        raise
    return staged


class _Hold:
    """This process's hold of a directory lock: the thread, how many times it took it, the
    lock file (open, flocked), what it says, and the directories created for it."""

    def __init__(self, thread: int, fd: int, path: Path, info: dict, created: list):
        self.thread, self.fd, self.path, self.info = thread, fd, path, info
        self.created, self.count = created, 1


_HELD: dict[str, _Hold] = {}  # real path of the directory -> this process's hold
_HELD_GUARD = threading.Lock()


def _hold_of(directory: str | os.PathLike) -> _Hold | None:
    """This thread's hold of the lock of ``directory`` (the same object for as long as it
    is held without a break), or None."""
    with _HELD_GUARD:
        hold = _HELD.get(os.path.realpath(directory))
    return hold if hold is not None and hold.thread == threading.get_ident() else None


def _start_ticks(pid: int) -> int | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), else None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return int(fh.read().rsplit(b")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _alive(info: dict) -> bool:
    """Whether the process of a lock's ``info`` (on this host) still runs: its pid exists
    and, where /proc tells, started when the lock says (not a reused pid)."""
    pid = info.get("pid")
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except OSError:  # (another user's process: it exists)
        pass
    ticks = info.get("ticks")
    now = _start_ticks(pid)
    return ticks is None or now is None or now == ticks


def _describe(info: dict | None) -> str:
    if not info:
        return "another agvsmc command"

    def shown(key: str) -> str:  # what a file says, printable and short
        value = info.get(key)
        text = "?" if value is None or str(value).strip() == "" else str(value)[:80]
        return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)

    return (
        f"agvsmc {shown('command')} (pid {shown('pid')} on {shown('host')}, started "
        f"{shown('started')})"
    )


class DirectoryLock:
    """An exclusive lock on an output directory, so that two agvsmc commands never write
    into one directory at once (docs/sweeps.md, "Locking").

    :meth:`acquire` creates the directory if needed and the lock file :data:`LOCK_FILE`
    in it, takes an ``fcntl.flock`` on it (released by the kernel when the process ends,
    however it ends) and writes who holds it: the command, the pid, the host and the start
    time. Another command (another process, or another thread of this one) is refused with
    one line naming them. A lock file left by a process that died on this host (its flock
    gone, its pid no longer running) is taken over, and :attr:`note` says so; one left by a
    process on another host is refused (nothing here can tell whether it still runs).
    :meth:`release` (also on leaving a ``with`` block, whatever ends it) removes the lock
    file, and the directory again if it created it and it is empty. The same thread may
    take the same lock again (it is counted).

    Parameters
    ----------
    directory : path
        The output directory (created if missing).
    command : str
        What holds it, for the message (``sweep``, ``tune``).

    Attributes
    ----------
    note : str or None
        After :meth:`acquire`: a stale lock taken over, else None.
    """

    def __init__(self, directory: str | os.PathLike, command: str):
        self.directory = Path(directory)
        self.command = command
        self.note: str | None = None
        self._key: str | None = None

    @property
    def path(self) -> Path:
        """The lock file."""
        return self.directory / LOCK_FILE

    def acquire(self) -> Self:
        """Take the lock (see the class).

        Returns
        -------
        DirectoryLock
            ``self``.

        Raises
        ------
        OutputDirectoryError
            Another command holds the directory, or the lock file cannot be written.
        """
        out = check_directory(self.directory)
        created, probe = [], out
        while not probe.exists():
            created.append(probe)
            probe = probe.parent
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputDirectoryError(f"{out}: cannot create it ({exc.strerror or exc})") from None
        key = os.path.realpath(out)
        with _HELD_GUARD, _signals_held():
            hold = _HELD.get(key)
            if hold is not None:
                if hold.thread != threading.get_ident():
                    _remove_empty(created)
                    raise self._busy(hold.info)
                hold.count += 1
                self._key = key
                return self
            try:
                fd, info, self.note = self._take()
            except BaseException:
                _remove_empty(created)
                raise
            self._key = key
            _HELD[key] = _Hold(threading.get_ident(), fd, self.path, info, created)
        return self

    def _busy(self, info: dict | None) -> OutputDirectoryError:
        return OutputDirectoryError(
            f"{self.directory} is in use by {_describe(info)}; "
            f"wait for it to end or give another --out"
        )

    def _take(self) -> tuple[int, dict, str | None]:
        import fcntl

        path = self.path
        for _ in range(100):  # (another process replaced the file: open it again)
            if os.path.islink(path):  # (never written through: it may point anywhere)
                raise OutputDirectoryError(
                    f"{path}: a symbolic link, not agvsmc's lock file; remove it"
                )
            try:
                fd = os.open(
                    path,
                    os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK,
                    0o644,
                )
            except OSError as exc:
                raise OutputDirectoryError(
                    f"{path}: cannot create the lock file ({exc.strerror or exc})"
                ) from None
            try:
                if not stat.S_ISREG(os.fstat(fd).st_mode):
                    raise OutputDirectoryError(
                        f"{path}: not a regular file, not agvsmc's lock file; remove it"
                    )
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    raise self._busy(_read_info(fd)) from None
                except OSError:  # a file system without flock: the file's word only
                    pass
                try:
                    same = os.lstat(path).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if not same:  # released (and removed) while we opened it
                    os.close(fd)
                    continue
                note = self._judge(_read_info(fd))
                info = {
                    "command": self.command,
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                    "ticks": _start_ticks(os.getpid()),
                }
                data = (json.dumps(info) + "\n").encode()
                try:
                    os.ftruncate(fd, 0)
                    if os.pwrite(fd, data, 0) != len(data):
                        raise OSError(28, os.strerror(28))
                except OSError as exc:
                    os.unlink(path)
                    raise OutputDirectoryError(
                        f"{path}: cannot write the lock file ({exc.strerror or exc})"
                    ) from None
                return fd, info, note
            except BaseException:
                os.close(fd)
                raise
        raise OutputDirectoryError(f"{path}: cannot take the lock (the file keeps changing)")

    def _judge(self, info: dict | None) -> str | None:
        """What an earlier holder's lock file says, once its flock is ours: None (free),
        a note (a dead holder on this host, taken over), or a refusal."""
        if info is None:
            return None
        if not info:
            return f"{self.directory}: replaced an unreadable lock file ({self.path})"
        if info.get("host") != socket.gethostname():
            raise OutputDirectoryError(
                f"{self.directory} is locked by {_describe(info)}, on another host: agvsmc "
                f"cannot tell whether it still runs; if it does not, delete {self.path}"
            )
        if info.get("pid") != os.getpid() and _alive(info):  # (no flock, or not here)
            raise OutputDirectoryError(
                f"{self.directory} is locked by {_describe(info)}, which still runs; if it "
                f"is not an agvsmc command writing there, delete {self.path}"
            )
        return f"{self.directory}: took over the lock of {_describe(info)}, which no longer runs"

    def release(self) -> None:
        """Give the lock back (the last of this thread's holds removes the lock file)."""
        if self._key is None:
            return
        with _HELD_GUARD, _signals_held():
            key, self._key = self._key, None
            hold = _HELD.get(key)
            if hold is None:
                return
            hold.count -= 1
            if hold.count > 0:
                return
            del _HELD[key]
            try:
                hold.path.unlink(missing_ok=True)  # before the flock goes: see _take
            except OSError:
                pass
            os.close(hold.fd)
            _remove_empty(hold.created)

    def __enter__(self) -> Self:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_info(fd: int) -> dict | None:
    """A lock file's content: the holder's description, {} if unreadable, None if empty."""
    try:
        raw = os.pread(fd, 4096, 0)
    except OSError:
        return {}
    if not raw.strip():
        return None
    try:
        info = json.loads(raw)
    except (ValueError, RecursionError):  # (not JSON, or nested past the parser's depth)
        return {}
    return info if isinstance(info, dict) else {}
