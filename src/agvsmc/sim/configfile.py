"""Run configurations from files: TOML (``run.toml``, ``study.toml``) or a ``summary.json``.

Both use the schema of :meth:`agvsmc.sim.RunConfig.as_dict`, the ``config`` of every
``summary.json`` (docs/config.md); a ``summary.json`` is read through its ``config`` key, so
``--config summary.json`` reruns that run exactly. Errors name the file, the key and, for
TOML, the line.
"""

from __future__ import annotations

import json
import os
import re
from typing import Any

from ..errors import ParameterError
from .config import RunConfig

__all__ = ["ConfigFileError", "load_config", "MAX_CONFIG_BYTES"]

#: Largest configuration file read, bytes (a route's waypoints inline fit easily).
MAX_CONFIG_BYTES = 20_000_000


class ConfigFileError(ParameterError):
    """A configuration file that cannot be read or holds an invalid configuration."""


def _line_of(text: str, key: str) -> int | None:
    """The first line of ``text`` that assigns ``key`` (its last dotted part), 1-based."""
    leaf = re.escape(key.split(".")[-1])
    for number, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*(\[\s*)?(\"?){leaf}\2\s*(=|\])", line):
            return number
    return None


_KEY = re.compile(r"^(?:configuration: )?'?([A-Za-z_][\w.]*)'?")


def load_config(path: str | os.PathLike) -> RunConfig:
    """A :class:`RunConfig` from a TOML file or a ``summary.json``.

    Parameters
    ----------
    path : str or path-like
        ``*.json``: a ``summary.json`` of ``agvsmc simulate`` or ``montecarlo`` (its
        ``config``) or the configuration itself; anything else is read as TOML.

    Returns
    -------
    RunConfig

    Raises
    ------
    ConfigFileError
        One line naming the file: unreadable, too large, not valid TOML or JSON (with its
        line), or an invalid configuration (the key, and for TOML its line).
    """
    import tomllib

    name = os.fspath(path)
    try:
        size = os.path.getsize(name)
        if size > MAX_CONFIG_BYTES:
            raise ConfigFileError(f"{name}: larger than {MAX_CONFIG_BYTES} bytes")
        with open(name, "rb") as handle:
            raw = handle.read()
        text = raw.decode("utf-8")
    except OSError as exc:
        raise ConfigFileError(f"{name}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ConfigFileError(f"{name}: not a UTF-8 text file") from None
    is_json = name.lower().endswith(".json")
    try:
        data: Any = json.loads(text) if is_json else tomllib.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigFileError(f"{name}: invalid JSON: {exc.msg} (line {exc.lineno})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(f"{name}: invalid TOML: {exc}") from None
    if is_json and isinstance(data, dict) and "config" in data:
        data = data["config"]
    try:
        return RunConfig.from_dict(data)
    except ParameterError as exc:
        message = str(exc)
        where = ""
        # the key: "unknown key 'foo'", "vehicle: M must be ...", "rate_hz must be ..."
        found = (re.search(r"unknown key '(\w+)'", message)
                 or re.match(r"^\w+: (\w+) must", message) or _KEY.match(message))
        if found and not is_json:
            line = _line_of(text, found.group(1))
            if line is not None:
                where = f"line {line}: "
        raise ConfigFileError(f"{name}: {where}{message}") from None
