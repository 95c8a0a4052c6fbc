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
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["figure_png", "to_json", "check_directory", "check_targets", "stage_files",
           "StagedFiles", "write_files", "stage_streamed"]

_SIGNALS = {signal.SIGINT, signal.SIGTERM}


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
    NotADirectoryError
        If it, or its nearest existing ancestor, is not a directory.
    """
    out = Path(directory)
    probe = out
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise NotADirectoryError(f"{probe} exists and is not a directory")
    return out


def check_targets(directory: str | os.PathLike, names) -> Path:
    """:func:`check_directory`, and that none of the files ``names`` exists as anything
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
    NotADirectoryError
        The directory is not one.
    IsADirectoryError
        A target exists and is a directory (or another non-regular file).
    """
    out = check_directory(directory)
    for name in names:
        target = out / name
        if target.exists() and not target.is_file():
            raise IsADirectoryError(f"{target} exists and is not a regular file")
    return out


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

    def __init__(self, directory: Path, staged: list[tuple[Path, Path]],
                 created: Sequence[Path] = ()):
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
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        backups: list[tuple[Path, Path | None]] = []  # (target, its old version or None)
        try:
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
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)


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
        If the directory cannot be created or written, or a target is a directory; any
        temporary file already written is deleted (and a directory this call created is
        removed again).
    """
    out = check_targets(directory, files)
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
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
            staged.append((out / name, Path(tmp)))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual mode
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


def stage_streamed(directory: str | os.PathLike, files: Mapping[str, bytes | str],
                   writers: Mapping[str, Any]) -> StagedFiles:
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
