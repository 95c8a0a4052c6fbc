"""Validated, frozen parameter objects.

A parameter set is a frozen, keyword-only dataclass whose fields are declared with one of
the field helpers below; :class:`Validated` checks every such field on construction and
stores it in its canonical type, so a parameter object can never hold an invalid value:

* :func:`param`: a finite real inside an :class:`Interval` (stored as ``float``);
* :func:`integer`: an integer inside an :class:`Interval` (``int``; ``10.5`` and ``True``
  are refused);
* :func:`choice`: one of a fixed set of strings;
* :func:`flag`: a ``bool`` (``"no"`` or ``1`` are refused, not read as true);
* :func:`record`: a nested parameter object of a given class;
* :func:`vector`: a fixed number of named finite reals (stored as a tuple of floats).

:meth:`Validated.as_dict` gives the values in declaration order, nested records as
dictionaries (JSON-ready); :meth:`Validated.from_dict` builds an object back from such a
dictionary, naming any unknown key.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import os
import re
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .errors import ParameterError

__all__ = [
    "Interval",
    "POSITIVE",
    "NON_NEGATIVE",
    "GREATER_THAN_ONE",
    "OPEN_UNIT",
    "param",
    "integer",
    "choice",
    "flag",
    "record",
    "converted",
    "vector",
    "check_real",
    "check_int",
    "check_flag",
    "check_instance",
    "parse_number",
    "parse_real",
    "parse_integer",
    "parse_numbers",
    "parse_assignment",
    "parse_record_list",
    "Validated",
    "echo",
    "ECHO_LIMIT",
    "PATH_ECHO_LIMIT",
    "MIN_RATE_HZ",
    "MAX_RATE_HZ",
    "RATE_HZ",
]


@dataclass(frozen=True)
class Interval:
    """The admissible values of a real parameter.

    Parameters
    ----------
    low, high : float
        Bounds; ``-inf`` / ``inf`` for none.
    low_open, high_open : bool
        Whether the bound itself is excluded.
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = True
    high_open: bool = True

    def contains(self, x: float) -> bool:
        """Whether ``x`` satisfies the constraint.

        Parameters
        ----------
        x : float
            The value.

        Returns
        -------
        bool
        """
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def describe(self) -> str:
        """The constraint as it reads in an error message, e.g. ``"> 0"``."""
        if self.high == math.inf and not self.high_open:  # +inf admitted
            return f"{'>' if self.low_open else '>='} {self.low:g} (inf admitted)"
        if math.isinf(self.high):
            if math.isinf(self.low):
                return "finite"
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if math.isinf(self.low):
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        left = "(" if self.low_open else "["
        right = ")" if self.high_open else "]"
        return f"in {left}{self.low:g}, {self.high:g}{right}"


POSITIVE = Interval(low=0.0)
NON_NEGATIVE = Interval(low=0.0, low_open=False)
GREATER_THAN_ONE = Interval(low=1.0)
OPEN_UNIT = Interval(low=0.0, high=1.0)

_ANY = Interval()


#: The sample rates agvsmc supports, Hz: every sampled part (a controller, the sensors and
#: their estimator, the sampled plant) runs at one of them.
MIN_RATE_HZ = 10.0
MAX_RATE_HZ = 100_000.0
#: :data:`MIN_RATE_HZ` to :data:`MAX_RATE_HZ`, both included.
RATE_HZ = Interval(MIN_RATE_HZ, MAX_RATE_HZ, low_open=False, high_open=False)


def param(default: float | None, constraint: Interval, doc: str, *, optional: bool = False) -> Any:
    """A dataclass field for a real parameter.

    Parameters
    ----------
    default : float or None
        Default value (None only if ``optional``).
    constraint : Interval
        Admissible values.
    doc : str
        One line for help texts (with the unit; for an optional field, what None means).
    optional : bool
        Whether ``None`` is allowed (the owner then decides the value).

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(
        default=default,
        metadata={"kind": "real", "constraint": constraint, "doc": doc, "optional": optional},
    )


def integer(default: int, constraint: Interval, doc: str) -> Any:
    """A dataclass field for an integer parameter.

    Parameters
    ----------
    default : int
        Default value.
    constraint : Interval
        Admissible values.
    doc : str
        One line for help texts.

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(
        default=default, metadata={"kind": "int", "constraint": constraint, "doc": doc}
    )


def choice(default: str, choices: Sequence[str], doc: str) -> Any:
    """A dataclass field whose value is one of ``choices``.

    Parameters
    ----------
    default : str
        Default value.
    choices : sequence of str
        Admissible values.
    doc : str
        One line for help texts.

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(
        default=default, metadata={"kind": "choice", "choices": tuple(choices), "doc": doc}
    )


def flag(default: bool, doc: str) -> Any:
    """A dataclass field holding a ``bool``.

    Parameters
    ----------
    default : bool
        Default value.
    doc : str
        One line for help texts.

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(default=default, metadata={"kind": "flag", "doc": doc})


def record(cls: type, doc: str, *, optional: bool = False, cli: str | None = None) -> Any:
    """A dataclass field holding a nested parameter object.

    Parameters
    ----------
    cls : type
        Its class; the default is ``cls()``.
    doc : str
        One line for help texts.
    optional : bool
        Whether ``None`` is allowed (and the default).
    cli : str, optional
        The command-line flag that sets its fields, ``--CLI NAME=VALUE`` (a controller's
        options; default ``--option FIELD.NAME=VALUE`` only).

    Returns
    -------
    dataclasses.Field
    """
    factory = (lambda: None) if optional else cls
    return dataclasses.field(
        default_factory=factory,
        metadata={"kind": "record", "cls": cls, "optional": optional, "doc": doc, "cli": cli},
    )


def converted(
    factory: Any,
    cls: type,
    doc: str,
    *,
    to_dict: Any,
    from_dict: Any,
    cli: Mapping[str, Any] | None = None,
) -> Any:
    """A dataclass field holding an object of ``cls`` that is not itself a record (e.g. a
    reaching law), written by ``to_dict`` and read by ``from_dict``.

    Parameters
    ----------
    factory : callable
        Makes the default.
    cls : type
        The class (or base class) of the value.
    doc : str
        One line for help texts.
    to_dict, from_dict : callable
        ``to_dict(value)`` gives its JSON-ready form, ``from_dict(data)`` reads it back
        (raising :class:`ParameterError` for bad data).
    cli : mapping, optional
        How the command line sets it (read by the command line).

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(
        default_factory=factory,
        metadata={
            "kind": "object",
            "cls": cls,
            "doc": doc,
            "to_dict": to_dict,
            "from_dict": from_dict,
            "cli": dict(cli or {}),
        },
    )


def vector(
    default: Sequence[float], names: Sequence[str], doc: str, constraint: Interval = _ANY
) -> Any:
    """A dataclass field holding ``len(names)`` finite reals.

    Parameters
    ----------
    default : sequence of float
        Default values.
    names : sequence of str
        Names of the entries (in error messages: ``field.name``).
    doc : str
        One line for help texts.
    constraint : Interval
        Admissible values of each entry.

    Returns
    -------
    dataclasses.Field
    """
    return dataclasses.field(
        default=tuple(float(v) for v in default),
        metadata={"kind": "vector", "names": tuple(names), "constraint": constraint, "doc": doc},
    )


def check_real(
    value: Any, name: str, constraint: Interval = _ANY, *, owner: str | None = None
) -> float:
    """Return ``value`` as a finite float inside ``constraint`` (``+inf`` only where the
    constraint's upper bound is a closed infinity).

    Parameters
    ----------
    value : object
        The value to check.
    name : str
        Its name in error messages.
    constraint : Interval, optional
        The admissible values (default: any finite real).
    owner : str, optional
        Prefix of error messages (e.g. ``"vehicle"``).

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``value`` is not a real number (``bool`` and strings are not), is not finite
        or violates the constraint; the message names ``owner``, ``name`` and the
        constraint.
    """
    prefix = f"{owner}: " if owner else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{prefix}{name} must be a real number, got {_show(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        x = math.inf
    if not math.isfinite(x) and not (x == math.inf and _admits_inf(constraint)):
        raise ParameterError(f"{prefix}{name} must be finite, got {_show(value)}")
    if not constraint.contains(x):
        raise ParameterError(f"{prefix}{name} must be {constraint.describe()}, got {x:g}")
    return x


def _admits_inf(constraint: Interval) -> bool:
    """Whether ``+inf`` is admitted: an upper bound that is a closed infinity."""
    return constraint.high == math.inf and not constraint.high_open


def check_int(
    value: Any, name: str, constraint: Interval = _ANY, *, owner: str | None = None
) -> int:
    """Return ``value`` as an ``int`` inside ``constraint``.

    Parameters
    ----------
    value : object
        The value to check: an integer (``numpy`` integers too); ``bool`` and
        non-integral numbers are refused.
    name : str
        Its name in error messages.
    constraint : Interval, optional
        The admissible values.
    owner : str, optional
        Prefix of error messages.

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        Not an integer, or outside ``constraint``.
    """
    prefix = f"{owner}: " if owner else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{prefix}{name} must be an integer, got {_show(value)}")
    k = int(value)
    if not constraint.contains(k):
        raise ParameterError(f"{prefix}{name} must be {constraint.describe()}, got {k}")
    return k


def check_flag(value: Any, name: str, *, owner: str | None = None) -> bool:
    """Return ``value`` if it is a ``bool`` (``numpy.bool_`` too).

    Parameters
    ----------
    value : object
        The value to check.
    name : str
        Its name in error messages.
    owner : str, optional
        Prefix of error messages.

    Returns
    -------
    bool

    Raises
    ------
    ParameterError
        For anything else (``"no"``, ``0``, ``None``): none of them is read as a truth value.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    prefix = f"{owner}: " if owner else ""
    raise ParameterError(f"{prefix}{name} must be True or False, got {_show(value)}")


def check_instance(
    value: Any, cls: type | tuple, name: str, *, owner: str | None = None, what: str | None = None
) -> Any:
    """Return ``value`` if it is an instance of ``cls``.

    Parameters
    ----------
    value : object
        The value to check.
    cls : type or tuple of types
        The accepted class(es).
    name : str
        Its name in error messages.
    owner : str, optional
        Prefix of error messages.
    what : str, optional
        How the accepted class reads in the message (default: its name).

    Returns
    -------
    object
        ``value``.

    Raises
    ------
    ParameterError
        If ``value`` is not an instance of ``cls``.
    """
    if isinstance(value, cls):
        return value
    prefix = f"{owner}: " if owner else ""
    if what is None:
        names = [c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,))]
        what = " or ".join(names)
    raise ParameterError(f"{prefix}{name} must be {_article(what)}, got {_show(value)}")


_NUMBER = re.compile(
    r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?(inf|infinity|nan)",
    re.IGNORECASE | re.ASCII,
)


def parse_number(text: str) -> float | None:
    """A decimal number as typed (``12``, ``-1.5e-3``, ``.5``; ``inf`` and ``nan``, which the
    validation then refuses by name), or ``None``.

    Only ASCII digits: ``float()`` also reads other scripts' digits, underscores and
    hexadecimal forms, none of which a parameter file or command line should contain.
    Nothing is evaluated.

    Parameters
    ----------
    text : str
        The text to read.

    Returns
    -------
    float or None
    """
    if not isinstance(text, str):
        return None
    t = text.strip()
    if not _NUMBER.fullmatch(t):
        return None
    return float(t)


def parse_integer(text: str) -> int:
    """A decimal integer as typed (ASCII digits, at most 30).

    Parameters
    ----------
    text : str
        The text.

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        ``expected an integer, got '...'``.
    """
    t = text.strip() if isinstance(text, str) else ""
    if not re.fullmatch(r"[+-]?[0-9]{1,30}", t, re.ASCII):
        raise ParameterError(f"expected an integer, got {text!r}")
    return int(t)


def parse_real(text: str) -> float:
    """:func:`parse_number`, or a :class:`ParameterError` ``expected a number, got '...'``.

    Parameters
    ----------
    text : str
        The text.

    Returns
    -------
    float
    """
    x = parse_number(text)
    if x is None:
        raise ParameterError(f"expected a number, got {text!r}")
    return x


def parse_numbers(text: str, count: int, shape: str) -> tuple[float, ...]:
    """``count`` comma-separated numbers.

    Parameters
    ----------
    text : str
        The text.
    count : int
        How many.
    shape : str
        Their names in the error (``X,Y,THETA``).

    Returns
    -------
    tuple of float
    """
    parts = text.split(",")
    if len(parts) != count:
        raise ParameterError(f"expected {shape}, got {text!r}")
    return tuple(parse_real(p) for p in parts)


def parse_assignment(text: str, *, words: bool = False) -> tuple[str, float | str]:
    """``NAME=VALUE`` with a real VALUE, or with ``words`` also a word (``method=raw``: the
    record that takes it checks it).

    Parameters
    ----------
    text : str
        The text.
    words : bool
        Take a word too.

    Returns
    -------
    (str, float or str)

    Raises
    ------
    ParameterError
        ``expected NAME=VALUE, got '...'`` or ``NAME: expected a number, got '...'``.
    """
    name, sep, value = (part.strip() for part in text.partition("="))
    if not sep or not name:
        raise ParameterError(f"expected NAME=VALUE, got {text!r}")
    x = parse_number(value)
    if x is None and not (words and value.isidentifier()):
        kind = "a number or a word" if words else "a number"
        raise ParameterError(f"{name}: expected {kind}, got {value!r}")
    return name, value if x is None else x


def parse_record_list(cls: Any, text: Any) -> Any:
    """A small record from its command-line form: ``none`` (its defaults) or a
    comma-separated list of ``FIELD=NUMBER`` (``jitter=0.01,drop=0.1``); a table is read
    as its fields, a record of ``cls`` kept as it is.

    Parameters
    ----------
    cls : type
        A :class:`Validated` record of real fields (its ``label`` names it in errors).
    text : str, mapping or cls
        The specification.

    Returns
    -------
    cls

    Raises
    ------
    ParameterError
        Malformed text, an unknown or repeated field, or an invalid value (named).
    """
    if isinstance(text, cls):
        return text
    if not isinstance(text, str):
        return cls.from_dict(text)
    text = text.strip()
    if text == "none":
        return cls()
    names = cls.field_names()
    forms = ", ".join(f"{n}=..." for n in names)
    values: dict = {}
    for part in text.split(","):
        name, sep, item = (x.strip() for x in part.partition("="))
        if not sep or name not in names:
            raise ParameterError(
                f"{cls.label}: expected none or a list of {forms}; got {part.strip()!r}"
            )
        if name in values:
            raise ParameterError(f"{cls.label}: {name} given twice")
        x = parse_number(item)
        if x is None:
            raise ParameterError(f"{cls.label}: {name}: expected a number, got {item!r}")
        values[name] = x
    return cls(**values)


def _article(what: str) -> str:
    return ("an " if what[:1].lower() in "aeiou" else "a ") + what


#: Most characters of a value an error message echoes (then ``... (N characters)``).
ECHO_LIMIT = 80
#: Most characters of a file name an error message echoes: the path the user must find,
#: whole up to Linux's PATH_MAX.
PATH_ECHO_LIMIT = 4096


def echo(value: Any, *, quote: bool = True, limit: int | None = None) -> str:
    """A value the user gave, as an error message shows it: its ``repr`` (or, with
    ``quote=False``, a string as it is: a file name), control characters escaped (an ANSI
    escape or a line break in a file name cannot rewrite the user's screen or spoof a
    line) and cut to ``limit`` characters, with its length: ``'abc'... (1000000
    characters)``.

    Parameters
    ----------
    value : object
        The value.
    quote : bool
        Show a string's ``repr`` (default) rather than the string.
    limit : int, optional
        Most characters shown of it (a string's quotes not counted): by default
        :data:`ECHO_LIMIT` for a value, :data:`PATH_ECHO_LIMIT` for a file name
        (``quote=False``; a path object is shown as its text), which the user needs whole.

    Returns
    -------
    str
    """
    if not quote and isinstance(value, os.PathLike):
        value = os.fsdecode(os.fspath(value))
    if limit is None:
        limit = ECHO_LIMIT if quote else PATH_ECHO_LIMIT
    quoted = quote and isinstance(value, str)
    text = repr(value) if quote or not isinstance(value, str) else value
    q = text[0] if quoted else ""
    body = text[1:-1] if quoted else text
    out: list[str] = []
    used = 0
    for ch in body:
        if used >= limit:
            n = len(value) if isinstance(value, str) else len(text)
            return f"{q}{''.join(out)}{q}... ({n} characters)"
        piece = ch if ch.isprintable() else repr(ch)[1:-1]
        out.append(piece)
        used += len(piece)
    return f"{q}{''.join(out)}{q}"


_show = echo


def _declared_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    return tuple(f for f in dataclasses.fields(cls) if "kind" in f.metadata)


# (declared a function of a class: mypy takes a class for no Hashable, python/mypy#11470)
_declared: Callable[[type], tuple[dataclasses.Field, ...]] = functools.cache(_declared_fields)


class Validated:
    """Mixin for frozen dataclasses whose fields are declared with the field helpers.

    Subclasses set the class attribute ``label`` (used in error messages) and may
    override :meth:`_check` for constraints that involve several fields.
    """

    label = "parameters"

    def __post_init__(self) -> None:
        owner = self.label
        for f in _declared(type(self)):
            value = getattr(self, f.name)
            object.__setattr__(self, f.name, _coerce(f, value, owner))
        self._check()

    def _check(self) -> None:
        """Cross-field checks; the default has none."""

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the real-valued fields (:func:`param`), in declaration order."""
        return tuple(f.name for f in _declared(cls) if f.metadata["kind"] == "real")

    @classmethod
    def declared_fields(cls) -> tuple[dataclasses.Field, ...]:
        """The declared fields (with their metadata: kind, doc, ...), in order."""
        return _declared(cls)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every declared field, in declaration order."""
        return tuple(f.name for f in _declared(cls))

    @classmethod
    def parameter_docs(cls) -> dict[str, str]:
        """``{name: "doc (constraint, default)"}`` of the declared fields, for help texts."""
        out = {}
        for f in _declared(cls):
            kind = f.metadata["kind"]
            doc = f.metadata["doc"]
            if kind in ("real", "int") and f.default is None:
                out[f.name] = f"{doc} ({f.metadata['constraint'].describe()})"
            elif kind in ("real", "int"):
                out[f.name] = (
                    f"{doc} ({f.metadata['constraint'].describe()}, default {f.default:g})"
                )
            elif kind == "choice":
                out[f.name] = (
                    f"{doc} (one of {', '.join(f.metadata['choices'])}, default {f.default})"
                )
            elif kind == "flag":
                out[f.name] = f"{doc} (true or false, default {str(f.default).lower()})"
            elif kind == "vector":
                assert f.default is not dataclasses.MISSING  # vector() gives a default
                out[f.name] = (
                    f"{doc} ({','.join(f.metadata['names'])}, default "
                    f"{','.join(f'{v:g}' for v in f.default)})"
                )
            else:
                out[f.name] = doc
        return out

    def as_dict(self) -> dict[str, Any]:
        """The declared fields by name, in declaration order; nested records as dicts,
        vectors as lists (JSON-ready)."""
        out: dict[str, Any] = {}
        for f in _declared(type(self)):
            value = getattr(self, f.name)
            kind = f.metadata["kind"]
            if kind == "record":
                value = None if value is None else value.as_dict()
            elif kind == "vector":
                value = list(value)
            elif kind == "object":
                value = f.metadata["to_dict"](value)
            elif kind == "real" and value == math.inf:
                value = "inf"  # JSON has no infinity (where a constraint admits it)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        """Build an object from :meth:`as_dict`-style data (missing keys take their defaults).

        Parameters
        ----------
        data : mapping
            Values by field name.

        Returns
        -------
        Validated

        Raises
        ------
        ParameterError
            If ``data`` is not a mapping, has an unknown key, or a value is invalid.
        """
        if not isinstance(data, Mapping):
            raise ParameterError(f"{cls.label}: expected a table of values, got {_show(data)}")
        fields = {f.name: f for f in _declared(cls)}
        kwargs = {}
        for key, value in data.items():
            if key not in fields:
                raise ParameterError(
                    f"{cls.label}: unknown key {key!r}; its keys are {', '.join(fields)}"
                )
            f = fields[key]
            if f.metadata["kind"] == "record" and isinstance(value, Mapping):
                value = f.metadata["cls"].from_dict(value)
            elif f.metadata["kind"] == "object" and not isinstance(value, f.metadata["cls"]):
                value = f.metadata["from_dict"](value)
            elif (
                f.metadata["kind"] == "real"
                and _admits_inf(f.metadata["constraint"])
                and isinstance(value, str)
                and value.strip().lower() in ("inf", "infinity")
            ):
                value = math.inf  # as :meth:`as_dict` writes it
            kwargs[key] = value
        return cls(**kwargs)


def _coerce(f: dataclasses.Field, value: Any, owner: str) -> Any:
    kind = f.metadata["kind"]
    if kind == "real":
        if value is None and f.metadata.get("optional"):
            return None
        return check_real(value, f.name, f.metadata["constraint"], owner=owner)
    if kind == "int":
        return check_int(value, f.name, f.metadata["constraint"], owner=owner)
    if kind == "flag":
        return check_flag(value, f.name, owner=owner)
    if kind == "choice":
        choices = f.metadata["choices"]
        if not isinstance(value, str) or value not in choices:
            raise ParameterError(
                f"{owner}: {f.name} must be one of {', '.join(choices)}, got {_show(value)}"
            )
        return value
    if kind == "record":
        if value is None and f.metadata["optional"]:
            return None
        if isinstance(value, Mapping):  # its table form
            return f.metadata["cls"].from_dict(value)
        return check_instance(value, f.metadata["cls"], f.name, owner=owner)
    if kind == "object":  # anything else is read as its table (or name) form
        if not isinstance(value, f.metadata["cls"]):
            value = f.metadata["from_dict"](value)
        return check_instance(value, f.metadata["cls"], f.name, owner=owner)
    if kind == "vector":
        names = f.metadata["names"]
        prefix = f"{owner}: " if owner else ""
        if (
            isinstance(value, (str, bytes, Mapping))
            or not isinstance(value, Sequence)
            and not hasattr(value, "__array__")
        ):
            raise ParameterError(
                f"{prefix}{f.name} must be {len(names)} numbers "
                f"({', '.join(names)}), got {_show(value)}"
            )
        items = list(value)
        if len(items) != len(names):
            raise ParameterError(
                f"{prefix}{f.name} must be {len(names)} numbers "
                f"({', '.join(names)}), got {len(items)}"
            )
        return tuple(
            check_real(v, f"{f.name}.{n}", f.metadata["constraint"], owner=owner)
            for v, n in zip(items, names)
        )
    raise AssertionError(kind)  # pragma: no cover


def check_input_file(name: str, *, limit: int, error: type, empty: str) -> None:
    """Refuse an input file before it is opened: an empty name, something that is not a
    regular file (a directory, a device, a pipe: it could hang or never end) or a file over
    ``limit`` bytes, as ``error`` (a :class:`ParameterError`) with one line naming it.

    Parameters
    ----------
    name : str
        The path.
    limit : int
        Largest size, bytes.
    error : type
        The exception to raise.
    empty : str
        The message for an empty name.
    """
    import os

    if not name.strip():
        raise error(empty)
    shown = echo(name, quote=False)
    try:
        if not os.path.isfile(name):
            raise error(
                f"{echo(name, limit=PATH_ECHO_LIMIT)}: not a regular file"
                if os.path.exists(name)
                else f"{shown}: cannot read (No such file or directory)"
            )
        if os.path.getsize(name) > limit:
            raise error(f"{shown}: larger than {limit} bytes")
    except OSError as exc:
        raise error(f"{shown}: cannot read ({exc.strerror or exc})") from None
