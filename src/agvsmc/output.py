"""Writing result files all-or-nothing.

Outputs are rendered to bytes first and written only when every one of them
exists, each through a temporary file renamed into place, so a failure never
leaves a half-written file or a partial set behind.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping

__all__ = ["figure_png", "to_json", "check_directory", "write_files"]


def figure_png(fig, *, dpi: int = 120) -> bytes:
    """Render a matplotlib figure to PNG bytes."""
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
    """Serialise to JSON (indented, non-finite floats as ``null``, numpy scalars as numbers)."""
    return json.dumps(_jsonable(value), indent=2, allow_nan=False) + "\n"


def check_directory(directory: str | os.PathLike) -> Path:
    """Fail early (before any work) if ``directory`` cannot be an output directory.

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


def write_files(directory: str | os.PathLike, files: Mapping[str, bytes | str]) -> list[Path]:
    """Write ``{file name: content}`` into ``directory`` (created if missing).

    Returns
    -------
    list of Path
        The paths written, in the order given.

    Raises
    ------
    OSError
        If the directory cannot be created or written; files already renamed
        into place by this call are removed again.
    """
    out = check_directory(directory)
    out.mkdir(parents=True, exist_ok=True)
    umask = os.umask(0)
    os.umask(umask)
    staged: list[tuple[str, Path]] = []
    done: list[Path] = []
    try:
        for name, content in files.items():
            data = content.encode("utf-8") if isinstance(content, str) else content
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual mode
            staged.append((name, Path(tmp)))
        for name, tmp in staged:
            target = out / name
            os.replace(tmp, target)
            done.append(target)
    except BaseException:
        for _, tmp in staged:
            tmp.unlink(missing_ok=True)
        for target in done:
            target.unlink(missing_ok=True)
        raise
    return done
