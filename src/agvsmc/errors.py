"""Exceptions raised by agvsmc.

Every error a user can provoke with bad input is an :class:`AgvsmcError`, so the
command line can turn it into a one-line message and exit code 2. Errors about a
value the user supplied are also :class:`ValueError`, so plain ``except ValueError``
works too.
"""

from __future__ import annotations

__all__ = ["AgvsmcError", "ParameterError", "NumericalError"]


class AgvsmcError(Exception):
    """Base class of every error agvsmc raises on purpose."""


class ParameterError(AgvsmcError, ValueError):
    """An input value is invalid: its message names the input and the constraint."""


class NumericalError(AgvsmcError, ArithmeticError):
    """A computation could not reach the accuracy it promises, or overflowed."""
