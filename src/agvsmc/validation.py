"""Validated, frozen parameter objects.

A parameter set is a frozen, keyword-only dataclass whose fields carry an
:class:`Interval` in their metadata. :class:`Validated` checks every such field on
construction and stores it as a plain ``float``, so a parameter object can never
hold an invalid or non-finite value.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from dataclasses import dataclass
from typing import Any

from .errors import ParameterError

__all__ = ["Interval", "POSITIVE", "NON_NEGATIVE", "GREATER_THAN_ONE", "OPEN_UNIT",
           "param", "check_real", "Validated"]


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
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def describe(self) -> str:
        """The constraint as it reads in an error message, e.g. ``"> 0"``."""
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


def param(default: float, constraint: Interval, doc: str) -> Any:
    """A dataclass field for a real parameter with its constraint and documentation."""
    return dataclasses.field(default=default,
                             metadata={"constraint": constraint, "doc": doc})


def check_real(value: Any, name: str, constraint: Interval = Interval(), *,
               owner: str | None = None) -> float:
    """Return ``value`` as a finite float inside ``constraint``.

    Raises
    ------
    ParameterError
        If ``value`` is not a real number, is not finite or violates the
        constraint; the message names ``owner``, ``name`` and the constraint.
    """
    prefix = f"{owner}: " if owner else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{prefix}{name} must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{prefix}{name} must be finite, got {x!r}")
    if not constraint.contains(x):
        raise ParameterError(f"{prefix}{name} must be {constraint.describe()}, got {x:g}")
    return x


@functools.cache
def _parameter_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if "constraint" in f.metadata)


class Validated:
    """Mixin for frozen dataclasses whose fields are declared with :func:`param`.

    Subclasses set the class attribute ``label`` (used in error messages) and may
    override :meth:`_check` for constraints that involve several fields.
    """

    label = "parameters"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            constraint = f.metadata.get("constraint")
            if constraint is None:
                continue
            x = check_real(getattr(self, f.name), f.name, constraint, owner=self.label)
            object.__setattr__(self, f.name, x)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; the default has none."""

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the validated fields, in declaration order."""
        return _parameter_names(cls)

    @classmethod
    def parameter_docs(cls) -> dict[str, str]:
        """``{name: "doc (constraint, default)"}`` for help texts."""
        out = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if "constraint" in f.metadata:
                out[f.name] = (f"{f.metadata['doc']} ({f.metadata['constraint'].describe()}, "
                               f"default {f.default:g})")
        return out

    def as_dict(self) -> dict[str, float]:
        """The parameter values by name, in declaration order."""
        return {name: getattr(self, name) for name in self.parameter_names()}
