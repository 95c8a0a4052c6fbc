"""The experiment registry: what an experiment is and how its options are checked.

An experiment is a function ``fn(**options) -> StudyResult`` that computes and returns
data: JSON-ready ``metrics`` (what ``metrics.json`` holds) and ``data``, the objects its
figures are drawn from (runs, trajectories). Its verdicts on the claims are data too:
``metrics["verdict"]``, decided by :mod:`.verdicts`. It writes nothing and draws nothing:
:mod:`agvsmc.report` renders the figures and the report section from the result.
Register one with :func:`register_experiment`, declaring its options with :class:`Option`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ..errors import ParameterError
from ..validation import Interval, check_int, check_real

__all__ = [
    "Option",
    "Experiment",
    "StudyResult",
    "EXPERIMENTS",
    "register_experiment",
    "resolve_options",
    "run_experiment",
]


@dataclass(frozen=True)
class Option:
    """An experiment option: a real number or, with ``integer=True``, an integer.

    Attributes
    ----------
    default : float or int
        Value when not set.
    constraint : Interval
        Admissible values.
    doc : str
        One line for help texts.
    integer : bool
        Whether only integers are accepted (``runs=10.5`` is refused).
    """

    default: float
    constraint: Interval
    doc: str
    integer: bool = False

    def check(self, value: Any, name: str, owner: str) -> float | int:
        """``value`` checked against this option.

        Parameters
        ----------
        value : object
            The value given.
        name, owner : str
            The option's and the experiment's name (for the message).

        Returns
        -------
        float or int

        Raises
        ------
        ParameterError
            If the value is not admissible.
        """
        if self.integer:
            if isinstance(value, float) and value.is_integer():
                value = int(value)  # e.g. 1000.0 from the command line's number()
            return check_int(value, name, self.constraint, owner=owner)
        return check_real(value, name, self.constraint, owner=owner)


@dataclass(frozen=True)
class StudyResult:
    """What an experiment computed.

    Attributes
    ----------
    name : str
        Experiment name (the key in ``metrics.json``).
    metrics : dict
        JSON-ready numbers.
    data : dict
        Objects the figures are drawn from (not written to ``metrics.json``).
    options : dict
        The options it ran with.
    """

    name: str
    metrics: Mapping[str, Any]
    data: Mapping[str, Any] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """A registered experiment."""

    name: str
    title: str
    run: Callable[..., StudyResult]
    options: Mapping[str, Option] = field(default_factory=dict)
    #: Called with the options before anything runs: checks what the run needs and
    #: returns the files it writes beside its figures (``StudyResult.data["files"]``).
    prepare: Callable[..., list] | None = None


#: Registered experiments by name, in registration order.
EXPERIMENTS: dict[str, Experiment] = {}


def register_experiment(
    name: str, title: str, *, prepare: Callable[..., list] | None = None, **options: Option
):
    """Decorator registering ``fn(**options) -> StudyResult`` as experiment ``name``.

    Parameters
    ----------
    name : str
        Registry name (``reproduce --only name``).
    title : str
        One line for help texts.
    prepare : callable, optional
        ``prepare(**options) -> list of str``: called before any experiment runs, it
        checks what this run needs (raising if it cannot run) and returns the files it
        writes besides its figures (its ``StudyResult.data["files"]``).
    **options : Option
        The experiment's options.

    Returns
    -------
    callable
        The decorator.
    """

    def deco(fn):
        EXPERIMENTS[name] = Experiment(
            name=name, title=title, run=fn, options=options, prepare=prepare
        )
        return fn

    return deco


def resolve_options(name: str, settings: Mapping[str, Any] | None) -> dict[str, Any]:
    """Every option of experiment ``name``: the ``settings`` given, checked, the rest at
    their defaults.

    Parameters
    ----------
    name : str
        Experiment name.
    settings : mapping, optional
        Option values given.

    Returns
    -------
    dict

    Raises
    ------
    ParameterError
        Unknown experiment or option, or an invalid value.
    """
    if name not in EXPERIMENTS:
        raise ParameterError(f"unknown experiment {name!r}; choose from {', '.join(EXPERIMENTS)}")
    exp = EXPERIMENTS[name]
    settings = dict(settings or {})
    for key in settings:
        if key not in exp.options:
            known = ", ".join(exp.options) or "none"
            raise ParameterError(f"{name}: unknown option {key!r}; its options are {known}")
    return {
        key: opt.check(settings.get(key, opt.default), key, name)
        for key, opt in exp.options.items()
    }


def run_experiment(name: str, **settings: Any) -> StudyResult:
    """Run one registered experiment with its options (others at their defaults).

    Parameters
    ----------
    name : str
        A name of :data:`EXPERIMENTS`.
    **settings
        Option values.

    Returns
    -------
    StudyResult

    Raises
    ------
    ParameterError
        Unknown experiment or option, or an invalid option value.
    """
    options = resolve_options(name, settings)
    result = EXPERIMENTS[name].run(**options)
    return StudyResult(name=result.name, metrics=result.metrics, data=result.data, options=options)
