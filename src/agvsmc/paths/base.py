"""What a reference is: the protocol every path follows, and the inner-loop setpoint.

A **reference path** is any object with a method

``derivatives(t) -> ((X_d, X_d', X_d'', X_d''', X_d''''), (Y_d, ..., Y_d''''))``

giving, at the time ``t`` (s), the desired position (m) and its first four time
derivatives (the feedforward of Eq 49-50 needs the fourth) as plain floats. That is all
that is required: the simulator, the controller object and the batch engine sample it
through :func:`sample_reference`, which checks every value. Optional, used when present:

* ``evaluate(t)`` with ``t`` an array of shape ``(n,)``: the same values as an array of
  shape ``(2, 5, n)`` (``[axis, order, time]``), for fast sampling of long runs in the
  batch engine;
* ``heading(t)``: the vehicle's heading along the path, ``(theta_p, theta_p',
  theta_p'', theta_p''', direction)`` (rad, rad/s, rad/s^2, rad/s^3; direction ``+1``
  forwards, ``-1`` backwards): while the path moves, the direction of its velocity (plus
  ``pi`` backwards); while it rests, the heading to hold there, and how it turns on the
  spot. A path without it is driven forwards, and its heading at rest is the last one it
  moved along (the controllers hold it). :class:`agvsmc.paths.WaypointPath` has one
  (stops, dwells, reverse segments and turns on the spot);
* ``evaluate_heading(t)`` with ``t`` an array of shape ``(n,)``: the same, shape ``(5, n)``;
* ``end_time`` (s): when the path comes to rest for good (a route's run covers it);
* ``name`` (str) and ``describe()`` (a JSON-ready dict), for the run's configuration.

:class:`agvsmc.paths.Trajectory` (expressions in ``t``) follows the protocol;
docs/paths.md has a worked example of a user's own reference. A :class:`Setpoint` is the
other kind of reference: constant ``v_d``, ``theta_d`` for the inner loop alone (Fig 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import ParameterError
from ..validation import Interval, Validated, param
from ..validation import echo as _short

__all__ = [
    "Reference",
    "Setpoint",
    "is_setpoint",
    "check_reference",
    "sample_reference",
    "reference_at",
    "reference_row",
    "reference_name",
    "describe_reference",
    "ORDER",
    "singular_times",
    "SINGULAR_HEADING_RATE",
    "REST_SPEED",
    "REF_WIDTH",
    "HEADING_COLUMN",
    "NO_HEADING",
    "path_end_time",
]

#: Highest derivative a reference supplies (the feedforward of Eq 50 needs the 4th).
ORDER = 4
#: First column of the heading channel in a sampled reference row.
HEADING_COLUMN = 2 * (ORDER + 1)
#: Columns of a sampled reference: ``X_d .. X_d''''``, ``Y_d .. Y_d''''`` and the heading
#: channel ``theta_p, theta_p', theta_p'', theta_p''', direction`` (``Reference.heading``).
REF_WIDTH = HEADING_COLUMN + 5
#: The heading channel of a path that has none: the heading is not given (NaN: the
#: controllers take it from the velocity and hold it at rest), driven forwards.
NO_HEADING = (math.nan, 0.0, 0.0, 0.0, 1.0)


@runtime_checkable
class Reference(Protocol):
    """The protocol of a reference path (see the module documentation)."""

    def derivatives(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The position and its derivatives up to order 4.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of two tuples of 5 floats
            ``((X_d, ..., X_d''''), (Y_d, ..., Y_d''''))`` in m, m/s, m/s^2, ...
        """


_SETPOINT_SPEED = Interval(-100.0, 100.0, low_open=False, high_open=False)
_SETPOINT_HEADING = Interval(-1e6, 1e6, low_open=False, high_open=False)


@dataclass(frozen=True)
class Setpoint(Validated):
    """Constant targets for the inner loop alone (no outer loop), as in Fig 5.

    Attributes
    ----------
    v_d : float
        Desired speed, m/s.
    theta_d : float
        Desired heading, rad.
    """

    label = "setpoint"

    v_d: float = param(1.0, _SETPOINT_SPEED, "desired speed, m/s")
    theta_d: float = param(1.0, _SETPOINT_HEADING, "desired heading, rad")

    @property
    def name(self) -> str:
        """``"setpoint"``."""
        return "setpoint"

    def describe(self) -> dict:
        """``{"setpoint": {"v_d": ..., "theta_d": ...}}``."""
        return {"setpoint": self.as_dict()}


def is_setpoint(reference: Any) -> bool:
    """Whether ``reference`` is an inner-loop :class:`Setpoint`.

    Parameters
    ----------
    reference : object
        A reference.

    Returns
    -------
    bool
    """
    return isinstance(reference, Setpoint)


def check_reference(reference: Any) -> Any:
    """Return ``reference`` if it is a :class:`Setpoint` or follows :class:`Reference`.

    Parameters
    ----------
    reference : object
        A candidate reference.

    Returns
    -------
    object
        ``reference``.

    Raises
    ------
    ParameterError
        Otherwise, naming what is missing.
    """
    if is_setpoint(reference):
        return reference
    if not callable(getattr(reference, "derivatives", None)):
        raise ParameterError(
            f"reference must be a path with a derivatives(t) method or a "
            f"Setpoint, got {_short(reference)}"
        )
    return reference


def reference_name(reference: Any) -> str:
    """The reference's ``name``, or its class name.

    Parameters
    ----------
    reference : object
        A reference.

    Returns
    -------
    str
    """
    name = getattr(reference, "name", None)
    return name if isinstance(name, str) else type(reference).__name__


def describe_reference(reference: Any) -> dict:
    """A JSON-ready description of the reference for a run's configuration.

    Parameters
    ----------
    reference : object
        A reference (its ``describe()`` if it has one, else its name).

    Returns
    -------
    dict
    """
    describe = getattr(reference, "describe", None)
    if callable(describe):
        out = describe()
        if isinstance(out, dict):
            return out
    return {"name": reference_name(reference)}


def _row(reference: Any, t: float) -> list[float]:
    try:
        xd, yd = reference.derivatives(t)
        values = [float(v) for v in xd] + [float(v) for v in yd]
        if len(xd) != ORDER + 1 or len(yd) != ORDER + 1:
            raise ValueError
    except ParameterError:
        raise
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        raise ParameterError(
            f"reference {reference_name(reference)}: derivatives({t:g}) must return two "
            f"sequences of {ORDER + 1} numbers (the position and its derivatives up to "
            f"order {ORDER})"
        ) from None
    heading = getattr(reference, "heading", None)
    if not callable(heading):
        return values + list(NO_HEADING)
    try:
        hd = [float(v) for v in heading(t)]
        if len(hd) != 5:
            raise ValueError
    except ParameterError:
        raise
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        raise ParameterError(
            f"reference {reference_name(reference)}: heading({t:g}) must return 5 numbers "
            f"(the heading, its three rates and the direction +1 or -1)"
        ) from None
    return values + hd


def _bad_heading(hd) -> bool:
    return not math.isnan(hd[0]) and not (all(map(math.isfinite, hd)) and hd[4] in (1.0, -1.0))


def _check_heading(reference: Any, t: np.ndarray, values: np.ndarray) -> None:
    """A given heading channel is finite with direction +1 or -1 (NaN heading: none)."""
    hd = values[:, HEADING_COLUMN:]
    given = ~np.isnan(hd[:, 0])
    if not np.any(given):
        return
    g = hd[given]
    bad = ~(np.all(np.isfinite(g), axis=1) & ((g[:, 4] == 1.0) | (g[:, 4] == -1.0)))
    if np.any(bad):
        k = int(np.flatnonzero(given)[int(np.argmax(bad))])
        raise ParameterError(
            f"reference {reference_name(reference)}: heading at t = "
            f"{float(t[k]):g} s must be finite, with direction +1 or -1"
        )


def reference_row(reference: Any, t: float) -> list[float]:
    """The reference's derivatives at one time ``t``, checked, as one flat list.

    Parameters
    ----------
    reference : Reference
        A path (not a :class:`Setpoint`).
    t : float
        Time, s.

    Returns
    -------
    list of REF_WIDTH (15) floats
        ``X_d .. X_d'''', Y_d .. Y_d''''`` and the heading channel (:data:`NO_HEADING`
        for a path without one).

    Raises
    ------
    ParameterError
        If the reference returns the wrong shape or a value that is not finite.
    """
    values = _row(reference, t)
    if not all(map(math.isfinite, values[:HEADING_COLUMN])):
        raise ParameterError(
            f"trajectory {reference_name(reference)}: not finite at "
            f"t = {t:g} s (derivatives up to order {ORDER} must be)"
        )
    if _bad_heading(values[HEADING_COLUMN:]):
        raise ParameterError(
            f"reference {reference_name(reference)}: heading at t = {t:g} s "
            f"must be finite, with direction +1 or -1"
        )
    return values


def reference_at(
    reference: Any, t: float
) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """The reference's derivatives and heading channel at one time ``t``, checked (what
    the controller object reads at every step).

    Parameters
    ----------
    reference : Reference
        A path (not a :class:`Setpoint`).
    t : float
        Time, s.

    Returns
    -------
    xd, yd, hd : tuple of 5 floats
        ``X_d .. X_d''''``, ``Y_d .. Y_d''''`` and the heading channel
        (``Reference.heading``; :data:`NO_HEADING` for a path without one).

    Raises
    ------
    ParameterError
        As :func:`reference_row`.
    """
    values = reference_row(reference, t)
    return (
        tuple(values[: ORDER + 1]),
        tuple(values[ORDER + 1 : HEADING_COLUMN]),
        tuple(values[HEADING_COLUMN:]),
    )


def sample_reference(reference: Any, t, *, vectorized: bool = True) -> np.ndarray:
    """The reference's derivatives at the times ``t``, checked.

    Parameters
    ----------
    reference : Reference
        A path (not a :class:`Setpoint`).
    t : array_like, shape (n,)
        Sample times, s.
    vectorized : bool
        Use the reference's ``evaluate`` when it has one (default); otherwise, or when
        False, call ``derivatives`` at every time (what the controller object does, so a
        simulation sampled this way equals a loop over its ``step`` bit for bit).

    Returns
    -------
    ndarray, shape (n, REF_WIDTH)
        ``X_d .. X_d'''', Y_d .. Y_d''''`` and the heading channel, per sample.

    Raises
    ------
    ParameterError
        If the reference returns the wrong shape, or a value that is not finite (the
        message names the first such time).
    """
    t = np.asarray(t, dtype=float)
    evaluate = getattr(reference, "evaluate", None)
    if vectorized and callable(evaluate):
        out = np.empty((t.size, REF_WIDTH))
        out[:, :HEADING_COLUMN] = _evaluated(reference, evaluate, t)
        _check_finite(reference, t, out)
        out[:, HEADING_COLUMN:] = _headings(reference, t)
        _check_heading(reference, t, out)
        return out
    try:
        out = np.array([_row(reference, float(tk)) for tk in t.tolist()], dtype=float)
    except ParameterError:
        if callable(evaluate):  # word the error as the vectorised path does, if it can
            _check_finite(reference, t, _evaluated(reference, evaluate, t))
        raise
    out = out.reshape(t.size, REF_WIDTH)
    _check_finite(reference, t, out)
    _check_heading(reference, t, out)
    return out


def _headings(reference: Any, t: np.ndarray) -> np.ndarray:
    """The heading channel at the times ``t``, shape ``(n, 5)``."""
    vector = getattr(reference, "evaluate_heading", None)
    if callable(vector):
        values = np.asarray(vector(t), dtype=float)
        if values.shape != (5, t.size):
            raise ParameterError(
                f"reference {reference_name(reference)}: evaluate_heading(t) must return an "
                f"array of shape (5, {t.size}), got {values.shape}"
            )
        return values.T
    if callable(getattr(reference, "heading", None)):
        return np.array(
            [_row(reference, float(tk))[HEADING_COLUMN:] for tk in t.tolist()], dtype=float
        ).reshape(t.size, 5)
    return np.tile(np.array(NO_HEADING), (t.size, 1))


def path_end_time(reference: Any) -> float | None:
    """When a path comes to rest for good (its ``end_time``, s), or None if it does not
    say (it does not stop, or is not a route).

    Parameters
    ----------
    reference : object
        A reference.

    Returns
    -------
    float or None
    """
    end = getattr(reference, "end_time", None)
    if isinstance(end, (int, float)) and not isinstance(end, bool) and math.isfinite(end):
        return float(end)
    return None


def _evaluated(reference: Any, evaluate, t: np.ndarray) -> np.ndarray:
    values = np.asarray(evaluate(t), dtype=float)
    if values.shape != (2, ORDER + 1, t.size):
        raise ParameterError(
            f"reference {reference_name(reference)}: evaluate(t) must return an array of "
            f"shape (2, {ORDER + 1}, {t.size}), got {values.shape}"
        )
    return np.ascontiguousarray(values.reshape(2 * (ORDER + 1), t.size).T)


def _check_finite(reference: Any, t: np.ndarray, values: np.ndarray) -> None:
    bad = ~np.all(np.isfinite(values[:, :HEADING_COLUMN]), axis=1)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise ParameterError(
            f"trajectory {reference_name(reference)}: not finite at "
            f"t = {float(t[k]):g} s (derivatives up to order {ORDER} must be)"
        )


#: A reference is "near a singularity" of Eq 15 (the desired heading ``arg z``) where the
#: direction of its velocity turns faster than this between two samples at which it moves
#: (rad/s): it reverses, passes a cusp, or turns on the spot. A reference that comes to
#: rest (a waypoint route at its end) is not singular.
SINGULAR_HEADING_RATE = 10.0
#: Below this speed (m/s) a reference is at rest, its direction undefined and not compared.
REST_SPEED = 1e-12
_SCAN_BLOCK = 65536


def singular_times(reference: Any, t) -> np.ndarray:
    """The sample times at which a path is near a singularity of Eq 15: its direction of
    travel turned by more than ``SINGULAR_HEADING_RATE * dt`` since the previous sample at
    which it moved (see :data:`SINGULAR_HEADING_RATE`). The direction is the velocity's
    times the heading channel's direction: a reversal the path plans (a route's change of
    direction at a stop) keeps the vehicle's heading and is not singular.

    Parameters
    ----------
    reference : Reference
        A path (a :class:`Setpoint` has none: empty result).
    t : array_like, shape (n,)
        Sample times in increasing order, s (evaluated in blocks: bounded memory).

    Returns
    -------
    ndarray
        The singular times, s, in order.
    """
    t = np.asarray(t, dtype=float)
    if is_setpoint(reference):
        return t[:0]
    found = []
    last = None  # (t, vx, vy) of the last moving sample of the blocks before
    for lo in range(0, t.size, _SCAN_BLOCK):
        block = t[lo : lo + _SCAN_BLOCK]
        d = sample_reference(reference, block)
        moving = np.hypot(d[:, 1], d[:, 6]) > REST_SPEED
        sign = d[moving, HEADING_COLUMN + 4]  # +1 forwards, -1 a planned reverse
        tm, vx, vy = block[moving], sign * d[moving, 1], sign * d[moving, 6]
        if last is not None:
            tm, vx, vy = np.r_[last[0], tm], np.r_[last[1], vx], np.r_[last[2], vy]
        if tm.size >= 2:
            turn = np.arctan2(
                np.abs(vx[:-1] * vy[1:] - vy[:-1] * vx[1:]), vx[:-1] * vx[1:] + vy[:-1] * vy[1:]
            )
            found.append(tm[1:][turn > SINGULAR_HEADING_RATE * np.diff(tm)])
        if tm.size:
            last = (tm[-1], vx[-1], vy[-1])
    return np.concatenate(found) if found else t[:0]
