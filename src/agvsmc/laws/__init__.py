"""Reaching laws of sliding mode control (paper Eq 34-44).

One module per law family (:mod:`.classic`: constant, exponential, power;
:mod:`.quick_power`: Eq 34; :mod:`.double_power`: Eq 35; :mod:`.improved`: Eq 36 and its
bound Eq 44), the interface and registry in :mod:`.base`, the numerics of reaching times
in :mod:`.timing`. Times are in seconds when ``s`` is in its own unit and ``t`` in
seconds.
"""

from .base import (
    LAW_CODES,
    LAWS,
    ReachingLaw,
    ReachingTrajectory,
    make_law,
    rate_by_code,
    register_law,
)
from .classic import (
    ConstantLaw,
    ExponentialLaw,
    PowerLaw,
    constant_rate,
    exponential_rate,
    power_rate,
)
from .quick_power import QuickPowerLaw, quick_power_rate
from .double_power import DoublePowerLaw, double_power_rate
from .improved import ImprovedLaw, improved_rate, logistic

__all__ = [
    "LAWS",
    "LAW_CODES",
    "ReachingLaw",
    "ReachingTrajectory",
    "make_law",
    "rate_by_code",
    "register_law",
    "ConstantLaw",
    "ExponentialLaw",
    "PowerLaw",
    "QuickPowerLaw",
    "DoublePowerLaw",
    "ImprovedLaw",
    "constant_rate",
    "exponential_rate",
    "power_rate",
    "quick_power_rate",
    "double_power_rate",
    "improved_rate",
    "logistic",
]
