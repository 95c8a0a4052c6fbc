"""The one-line text forms of the run's records, as the command line gives them:
``--disturbance constant:0.1`` (:func:`parse_disturbance`) and ``--noise voltage=0.05``
(:func:`parse_noise`). (The sensors' form, ``--sensors default``, is
:func:`agvsmc.sensing.parse_sensors`, beside the sensors.)"""

from __future__ import annotations

from ..errors import ParameterError
from ..validation import parse_number
from .config import NOISE_FIELDS, Disturbance, Noise

__all__ = ["parse_disturbance", "parse_noise"]


def parse_disturbance(text: str) -> Disturbance:
    """``none``, ``constant:A``, ``sine:A,F`` or ``random:A`` (A in N m, F in Hz).

    Parameters
    ----------
    text : str
        The specification.

    Returns
    -------
    Disturbance

    Raises
    ------
    ParameterError
        Malformed text or invalid values.
    """
    kind, _, rest = text.strip().partition(":")
    values = [v for v in rest.split(",") if v.strip()] if rest else []
    need = {"none": 0, "constant": 1, "sine": 2, "random": 1}
    if (
        kind not in need
        or len(values) != need[kind]
        or (rest and not values)
        or (rest and len(rest.split(",")) != len(values))
    ):
        raise ParameterError(
            f"disturbance: expected none, constant:A, sine:A,F or random:A, got {text!r}"
        )
    nums = []
    for v in values:
        x = parse_number(v)
        if x is None:
            raise ParameterError(f"disturbance: expected numbers in {text!r}")
        nums.append(x)
    return Disturbance(kind, *(nums + [0.0, 0.0])[:2])


def parse_noise(text: str) -> Noise:
    """``NAME=STD,...`` with names voltage, position, heading, speed, acceleration,
    yaw_rate, yaw_acceleration (each at most once).

    Parameters
    ----------
    text : str
        The specification.

    Returns
    -------
    Noise

    Raises
    ------
    ParameterError
        Malformed text, unknown or repeated name, or an invalid value.
    """
    values: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in NOISE_FIELDS:
            raise ParameterError(
                f"noise: expected NAME=STD with NAME one of "
                f"{', '.join(NOISE_FIELDS)}; got {part.strip()!r}"
            )
        if name in values:
            raise ParameterError(f"noise: {name} given twice")
        x = parse_number(value)
        if x is None:
            raise ParameterError(f"noise: {name}: expected a number, got {value.strip()!r}")
        values[name] = x
    return Noise(**values)
