"""What a real drive adds to the paper's ideal one: the plant effects (docs/plant.md).

:class:`PlantEffects` is the validated record of the effects a run simulates, each off
by default (``PlantEffects()`` is the paper's drive, bit for bit):

* ``delay`` -- the voltages reach the motors ``delay`` samples after the controller
  computes them (the computation and the PWM update take time). A whole number of
  samples shifts the held sequence; a fraction ``f`` of a sample is a transport delay
  inside the hold: over ``[kT, kT + fT)`` the motors still see the voltage before. Both
  are propagated exactly (:func:`agvsmc.plant.plant_step` over each part of the hold).
* ``overrun`` -- the probability that the control computation of a sample overruns its
  timer: the sample is skipped, the voltages of the last one stay on the motors, and the
  estimator (with sensors) propagates over it without readings.

The closed loop (:mod:`agvsmc.sim.loop`) reads them as numbers (:class:`EffectsSpec`),
the same in the single run and the batch engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .. import _jit
from ..validation import Interval, Validated, param

__all__ = ["PlantEffects", "EffectsSpec", "MAX_DELAY", "MAX_OVERRUN", "delayed_voltages"]

#: Largest input delay, samples.
MAX_DELAY = 5.0
#: Largest probability of a timer overrun per sample.
MAX_OVERRUN = 0.5
#: Slots of the loop's history of commanded voltages (more than MAX_DELAY + 1).
DELAY_SLOTS = 8


@dataclass(frozen=True, kw_only=True)
class PlantEffects(Validated):
    """The drive effects a run simulates (SI units; each off by default).

    Attributes
    ----------
    delay : float
        Input delay, samples, 0 to 5 (a fraction: a transport delay inside the hold).
    overrun : float
        Probability per sample that the controller misses the sample (a timer overrun),
        0 to 0.5.
    """

    label = "effects"

    delay: float = param(
        0.0,
        Interval(0.0, MAX_DELAY, low_open=False, high_open=False),
        "input delay, samples (0 to 5; a fraction: a transport delay inside the hold)",
    )
    overrun: float = param(
        0.0,
        Interval(0.0, MAX_OVERRUN, low_open=False, high_open=False),
        "probability per sample that the controller misses the sample (timer overrun)",
    )

    @property
    def any(self) -> bool:
        """Whether any effect is on."""
        return self != PlantEffects()

    @property
    def whole_delay(self) -> int:
        """The whole samples of the delay."""
        return int(math.floor(self.delay))

    @property
    def delay_fraction(self) -> float:
        """The fraction of a sample of the delay, in ``[0, 1)``."""
        return self.delay - math.floor(self.delay)


class EffectsSpec(NamedTuple):
    """The effects as the closed loop uses them (numbers only)."""

    delay_whole: int  # whole samples of the input delay
    delay_fraction: float  # the rest, a fraction of the hold in [0, 1)
    overrun: float  # probability per sample of a skipped controller sample

    @classmethod
    def of(cls, effects: PlantEffects) -> "EffectsSpec":
        """The spec of ``effects``.

        Parameters
        ----------
        effects : PlantEffects

        Returns
        -------
        EffectsSpec
        """
        return cls(effects.whole_delay, float(effects.delay_fraction), float(effects.overrun))


@_jit.twin
def delayed_voltages(history, k: int, whole: int, fraction: float):
    """The voltages on the motors over hold ``k`` with the input delay.

    Parameters
    ----------
    history : array, shape (DELAY_SLOTS, 2)
        The commanded voltages by sample, ``history[j % DELAY_SLOTS] = (u_left, u_right)`` of
        sample ``j`` (zero before the first: the drive starts at rest).
    k : int
        The hold (``[kT, (k+1)T)``; the command of sample ``k`` is in the history).
    whole : int
        Whole samples of the delay.
    fraction : float
        The rest, ``f`` in ``[0, 1)``.

    Returns
    -------
    first_left, first_right, left, right : float
        Over ``[kT, kT + fT)`` the command of sample ``k - whole - 1`` (its first part;
        unused with ``f = 0``), then that of sample ``k - whole``.
    """
    j = k - whole
    left = 0.0
    right = 0.0
    if j >= 0:
        row = history[j % DELAY_SLOTS]
        left = row[0]
        right = row[1]
    first_left = left
    first_right = right
    if fraction > 0.0:
        first_left = 0.0
        first_right = 0.0
        if j >= 1:
            row = history[(j - 1) % DELAY_SLOTS]
            first_left = row[0]
            first_right = row[1]
    return first_left, first_right, left, right
