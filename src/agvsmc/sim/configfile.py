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
from ..validation import check_input_file, echo
from .config import RunConfig

__all__ = [
    "ConfigFileError",
    "load_config",
    "load_output",
    "dump_toml",
    "OUTPUT_KEYS",
    "MAX_CONFIG_BYTES",
]

#: Largest configuration file read, bytes (a route's waypoints inline fit easily).
MAX_CONFIG_BYTES = 20_000_000


class ConfigFileError(ParameterError):
    """A configuration file that cannot be read or holds an invalid configuration."""


class _DuplicateKey(Exception):
    pass


def _unique(pairs: list) -> dict:
    """A JSON object, refusing a key given twice (``json`` keeps the last, silently)."""
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(echo(key))
        out[key] = value
    return out


def _line_of(text: str, key: str, table: str | None = None) -> int | None:
    """The first line of ``text`` that assigns ``key`` (within ``[table]`` if given; else
    anywhere), 1-based."""
    leaf = re.escape(key.split(".")[-1])
    inside = table is None
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"\s*\[\s*([\w.\"]+)\s*\]", line)
        if table is not None and header:
            inside = header.group(1).strip('"') == table
            continue
        if inside and re.match(rf"\s*(\[\s*)?(\"?){leaf}\2\s*(=|\])", line):
            return number
    return None if table is None else _line_of(text, key)


_KEY = re.compile(r"^(?:configuration: )?'?([A-Za-z_][\w.]*)'?")


def _read(name: str):
    """``(data, text, is_json)`` of a configuration file; a summary.json gives its config."""
    import tomllib

    check_input_file(
        name,
        limit=MAX_CONFIG_BYTES,
        error=ConfigFileError,
        empty="--config: the file name is empty",
    )
    shown = echo(name, quote=False)  # in messages: escaped, cut
    try:
        with open(name, "rb") as handle:  # read at most the limit, whatever the file does
            raw = handle.read(MAX_CONFIG_BYTES + 1)
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigFileError(f"{shown}: larger than {MAX_CONFIG_BYTES} bytes")
        text = raw.decode("utf-8-sig")  # a byte-order mark is fine
    except OSError as exc:
        raise ConfigFileError(f"{shown}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ConfigFileError(f"{shown}: not a UTF-8 text file") from None
    is_json = name.lower().endswith(".json")
    try:
        data: Any = json.loads(text, object_pairs_hook=_unique) if is_json else tomllib.loads(text)
    except _DuplicateKey as exc:  # (TOML refuses them itself)
        raise ConfigFileError(f"{shown}: invalid JSON: the key {exc} is given twice") from None
    except json.JSONDecodeError as exc:
        raise ConfigFileError(f"{shown}: invalid JSON: {exc.msg} (line {exc.lineno})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(f"{shown}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigFileError(f"{shown}: nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise ConfigFileError(f"{shown}: a value cannot be read ({exc})") from None
    if is_json and isinstance(data, dict) and "config" in data:
        data = data["config"]
    return data, text, is_json


#: The ``[output]`` table of a TOML file: the command line's output options.
OUTPUT_KEYS = {"out": str, "json": bool, "quiet": bool, "strict": bool}


def load_output(path: str | os.PathLike) -> dict:
    """The ``[output]`` table of a TOML configuration (``out``, ``json``, ``quiet``,
    ``strict``: what ``--out``, ``--json``, ``--quiet`` and ``--strict`` set); empty for
    JSON files and files without one.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    dict

    Raises
    ------
    ConfigFileError
        An unknown key or a value of the wrong type (named, with its line).
    """
    name = os.fspath(path)
    shown = echo(name, quote=False)
    data, text, is_json = _read(name)
    table = data.get("output", {}) if isinstance(data, dict) and not is_json else {}
    if not isinstance(table, dict):
        raise ConfigFileError(f"{shown}: line {_line_of(text, 'output')}: output must be a table")
    for key, value in table.items():
        kind = OUTPUT_KEYS.get(key)
        where = f"{shown}: line {_line_of(text, key)}: output"
        if kind is None:
            raise ConfigFileError(
                f"{where}: unknown key {echo(key)}; choose from {', '.join(OUTPUT_KEYS)}"
            )
        if kind is str and isinstance(value, str) and "\0" in value:
            raise ConfigFileError(f"{where}: {key} must not contain a NUL byte, got {value!r}")
        if not isinstance(value, kind) or (isinstance(value, str) and not value.strip()):
            raise ConfigFileError(
                f"{where}: {key} must be "
                f"{'true or false' if kind is bool else 'a directory name'}"
                f", got {echo(value)}"
            )
    return dict(table)


def load_config(path: str | os.PathLike, *, reference: Any = None) -> RunConfig:
    """A :class:`RunConfig` from a TOML file or a ``summary.json``.

    Parameters
    ----------
    path : str or path-like
        ``*.json``: a ``summary.json`` of ``agvsmc simulate`` or ``montecarlo`` (its
        ``config``) or the configuration itself; anything else is read as TOML.
    reference : Reference, optional
        The reference where the file has none (the command line's).

    Returns
    -------
    RunConfig

    Raises
    ------
    ConfigFileError
        One line naming the file: unreadable, too large, not valid TOML or JSON (with its
        line), or an invalid configuration (the key, and for TOML its line).
    """
    name = os.fspath(path)
    shown = echo(name, quote=False)
    data, text, is_json = _read(name)
    if isinstance(data, dict) and not is_json:  # [output] is the command line's business
        data = {k: v for k, v in data.items() if k != "output"}
    try:
        return RunConfig.from_dict(data, reference=reference)
    except ParameterError as exc:
        message = str(exc)
        where = ""
        # the key: "unknown key 'foo'", "vehicle: M must be ...", "rate_hz must be ..."
        # "plant: M must be ...", "configuration: reference: csv must be ..."
        nested = re.match(r"^(?:configuration: )?(\w+): (\w+) must", message)
        found = re.search(r"unknown key '(\w+)'", message) or nested or _KEY.match(message)
        if found and not is_json:
            line = (
                _line_of(text, nested.group(2), nested.group(1))
                if found is nested
                else _line_of(text, found.group(1))
            )
            if line is not None:
                where = f"line {line}: "
        raise ConfigFileError(f"{shown}: {where}{message}") from None


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON's escapes are TOML's
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{"
            + ", ".join(
                f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items() if v is not None
            )
            + "}"
        )
    raise TypeError(f"cannot write {value!r} as TOML")


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def dump_toml(data: dict) -> str:
    """A configuration dict (:meth:`RunConfig.as_dict`) as TOML text that
    :func:`load_config` reads back to the same configuration: scalars first, each table
    as a ``[table]`` (tables inside it inline); ``None`` values are left out.

    Parameters
    ----------
    data : dict

    Returns
    -------
    str
    """
    lines, tables = [], []
    for key, value in data.items():
        if value is None:
            continue
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, table in tables:
        lines += ["", f"[{_toml_key(key)}]"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items() if v is not None]
    return "\n".join(lines) + "\n"
