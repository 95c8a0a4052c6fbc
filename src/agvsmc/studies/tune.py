"""Gain tuning for a user's vehicle: optuna's seeded TPE on a robust Monte Carlo objective.

:func:`tune` optimises the parameters of a study file's ``[tune.space]`` (gains, law and
observer parameters: any dotted key of the configuration) for a statistic of a metric
over a Monte Carlo of uncertain vehicles (default: the 95th percentile of the late error),
under constraints or penalties on other statistics (chattering, peak voltage, time
saturated ...), all named in ``[tune]`` (docs/sweeps.md).

Every trial runs the same ``runs`` vehicles (the same seed: common random numbers, so
trials differ only by their parameters), chunked on the Dask cluster; ``batch`` trials are
asked of the optimiser at once and evaluated in parallel, and told in trial order, so the
same seed gives the same trials whatever the number of workers. The best configuration
and the defaults (``[base]``) are then rerun on ``holdout`` new vehicles (``holdout_seed``):
the figures a user can trust are those, not the tuning's own.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple


from ..errors import AgvsmcError, ParameterError
from ..sim.config import RunConfig
from ..validation import echo
from .cluster import Cluster
from .studyfile import Objective, Parameter, Study, StudyFileError, describe
from .sweep import check_size, compile_first, statistic, with_derived

__all__ = [
    "tune",
    "check_tuning",
    "TuningResult",
    "TuneProgress",
    "TuningError",
    "evaluate",
    "config_toml",
]


class TuningError(AgvsmcError):
    """A tuning that cannot give a result (no trial met the constraints).

    Parameters
    ----------
    message : str
        What went wrong.
    default : Evaluation, optional
        The defaults' :class:`Evaluation` on the tuning vehicles, where they ran (kept as
        :attr:`default`).
    """

    def __init__(self, message: str, default: "Evaluation | None" = None):
        super().__init__(message)
        self.default = default


class TuneProgress(NamedTuple):
    """Trials done of the total, the best feasible objective so far, seconds elapsed."""

    done: int
    total: int
    best: float
    elapsed: float


class Evaluation(NamedTuple):
    """A configuration's Monte Carlo: the objective (penalties included), the value of
    each constraint's statistic, feasibility and the failures."""

    value: float
    objective: float
    constraints: tuple
    feasible: bool
    failures: int
    runs: int


def evaluate(frame, objective: Objective, constraints) -> Evaluation:
    """The objective and constraints over a runs frame (:func:`with_derived` columns).

    A constraint's statistic above its ``max`` makes the configuration infeasible, or,
    with ``penalty > 0``, adds ``penalty * (value - max)`` to the objective. A statistic
    that is not finite (every vehicle diverged) violates its constraint.

    Parameters
    ----------
    frame : pandas.DataFrame
        A runs frame (:func:`~agvsmc.studies.sweep.with_derived`).
    objective : Objective
        What is minimised.
    constraints : sequence of Objective
        Bounds (``max``) and penalties.
    """
    raw = statistic(frame, objective)
    value = raw
    values, feasible = [], True
    for c in constraints:
        v = statistic(frame, c)
        values.append(v)
        excess = v - c.max if math.isfinite(v) else math.inf
        if excess > 0:
            if c.penalty > 0:
                value += c.penalty * excess
            else:
                feasible = False
    return Evaluation(value, raw, tuple(values), feasible, int(frame["failed"].sum()), len(frame))


@dataclass(frozen=True)
class TuningResult:
    """What a tuning found.

    Attributes
    ----------
    trials : pandas.DataFrame
        One row per trial (``trials.parquet``): ``trial``, the parameters, ``value`` (the
        objective with penalties), ``objective``, each constraint's statistic,
        ``feasible``, ``failures``, ``state`` (``COMPLETE``, or ``FAIL`` for a
        configuration that is invalid or has no finite objective) and ``seconds``.
    best_params : dict
        The best feasible trial's parameters (the defaults' values where no trial beats
        the defaults on the tuning vehicles: :attr:`best_is_default`).
    best_config : RunConfig
        ``[base]`` with them (the tuning's Monte Carlo: its runs and seed).
    default_config : RunConfig
        ``[base]`` itself (the defaults), on the same vehicles.
    default_value : float
        The defaults' (``[base]``'s) value on the tuning vehicles.
    holdout : dict
        ``{"tuned": Evaluation, "defaults": Evaluation}`` on the held-out vehicles (empty
        for a tuning without: ``holdout = 0``, as ``compare --tune`` runs it).
    objective, constraints, space
        As in the study file.
    runs, holdout_runs, seed, holdout_seed : int
    best_is_default : bool
        No feasible trial beats the defaults on the tuning vehicles: the defaults are the
        result (a tuning never returns worse than what it started from).
    default_evaluation : Evaluation
        The defaults' :class:`Evaluation` on the tuning vehicles.
    """

    trials: Any
    best_params: dict
    best_config: RunConfig
    default_config: RunConfig
    default_value: float
    holdout: dict
    objective: Objective
    constraints: tuple
    space: tuple
    runs: int
    holdout_runs: int
    seed: int
    holdout_seed: int
    best_is_default: bool = False
    default_evaluation: Any = None

    def to_frame(self):
        """The trials as a :class:`pandas.DataFrame` (a copy)."""
        return self.trials.copy()

    @property
    def best_value(self) -> float:
        """The best trial's value on the tuning vehicles (the defaults' where they are
        the result)."""
        if self.best_is_default:
            return float(self.default_value)
        return float(self.trials.loc[self.trials["best"], "value"].iloc[0])

    def verdict(self) -> dict:
        """Whether the tuned configuration beats the defaults on the held-out vehicles.

        Returns
        -------
        dict
            ``beats``: its held-out value is lower than the defaults' and it meets every
            constraint there; ``ratio``: the defaults' held-out value over its own (inf if
            its own is not positive); ``feasible``: whether it meets every constraint on
            the held-out vehicles.
        """
        if not self.holdout:
            raise TuningError("this tuning ran no held-out vehicles (holdout = 0)")
        tuned, defaults = self.holdout["tuned"], self.holdout["defaults"]
        return {
            "beats": bool(tuned.value < defaults.value and tuned.feasible),
            "ratio": defaults.value / tuned.value if tuned.value > 0 else math.inf,
            "feasible": bool(tuned.feasible),
        }

    def plot(self):
        """Objective against trial, best so far (a Figure)."""
        from .plots import plot_tuning

        return plot_tuning(self)

    def best_toml(self) -> str:
        """The tuned configuration as TOML that ``simulate --config`` and
        ``montecarlo --config`` accept (without ``runs``, ``seed`` and ``x0_spread``:
        ``montecarlo --config best.toml --runs N --seed S`` reruns a Monte Carlo)."""
        held = (
            f"; on {self.holdout_runs} held-out vehicles (seed "
            f"{self.holdout_seed}): {self.holdout['tuned'].value:.6g}, the defaults "
            f"{self.holdout['defaults'].value:.6g}"
            if self.holdout
            else ""
        )
        head = (
            f"# agvsmc tune: the best of {len(self.trials)} trials, "
            f"{self.objective.label} = {self.best_value:.6g} on {self.runs} vehicles "
            f"(seed {self.seed}){held}\n"
            + (
                "# tuned: the defaults (no trial beat them on the tuning vehicles)\n"
                if self.best_is_default
                else f"# tuned: {describe(self.best_params)}\n"
            )
        )
        return config_toml(self.best_config, head)


def config_toml(config: RunConfig, head: str) -> str:
    """``config`` as a configuration file after the comment lines ``head``, without its
    Monte Carlo's ``runs``, ``seed`` and ``x0_spread`` (``montecarlo --config FILE --runs N
    --seed S`` reruns one).

    Parameters
    ----------
    config : RunConfig
        The tuned run.
    head : str
        Comment lines, each ending with a newline.

    Returns
    -------
    str
    """
    from ..sim.configfile import dump_toml

    data = config.as_dict()
    for key in ("runs", "seed", "x0_spread"):
        data.pop(key, None)
    return head + dump_toml(data)


def _distribution(p: Parameter):
    import optuna

    if p.choices is not None:
        return optuna.distributions.CategoricalDistribution(list(p.choices))
    assert p.low is not None and p.high is not None  # a range: both bounds (studyfile)
    if p.integer:
        return optuna.distributions.IntDistribution(int(p.low), int(p.high), log=p.log)
    return optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)


def _check_space(study: Study) -> float:
    """Each parameter at its bounds (or each choice) on ``[base]``: a key the
    configuration does not have, or a value it refuses, before anything runs. Returns the
    most samples a trial can have: ``[base]``'s, times for each parameter the most its
    values give over ``[base]``'s (a rate and a duration multiply)."""
    spec = study.tune
    assert spec is not None  # check_tuning refused a study without [tune]
    base = study.config({}, runs=spec.runs, seed=spec.seed).samples
    samples = float(base)
    for p in spec.space:
        most = base
        for value in (
            p.choices
            if p.choices is not None
            else ((int(p.low), int(p.high)) if p.integer else (p.low, p.high))
        ):
            try:
                config = study.config({p.key: value}, runs=spec.runs, seed=spec.seed)
            except ParameterError as exc:
                raise StudyFileError(
                    f"{echo(study.path, quote=False)}: tune.space: {p.key} = {echo(value)}: {exc}"
                ) from None
            most = max(most, config.samples)
        samples *= most / base
    _check_together(study)
    return samples


#: The most combinations of choices :func:`_check_together` tries.
_MAX_COMBINATIONS = 256


def _check_together(study: Study) -> None:
    """Every combination of the choices (past :data:`_MAX_COMBINATIONS`, each value of each
    choice with the others at their first), with the numeric parameters all at their lower
    and all at their upper bounds, on ``[base]``: a space where some trials can never run
    (``law.name = ["power"]`` with ``law.params.k1``, which power does not have) is
    refused before anything runs, as a sweep refuses such a cell."""
    import itertools

    spec = study.tune
    assert spec is not None
    choices = [p for p in spec.space if p.choices is not None]
    combos: Any = itertools.product(*(p.choices for p in choices))
    if math.prod(len(p.choices) for p in choices) > _MAX_COMBINATIONS:
        # too many to try: each value of each choice once, the others at their first
        firsts = [p.choices[0] for p in choices]
        combos = [
            tuple(v if j == i else f for j, f in enumerate(firsts))
            for i, p in enumerate(choices)
            for v in p.choices
        ]
    for combo in combos:
        chosen = {p.key: v for p, v in zip(choices, combo)}
        for end in ("low", "high"):
            params = {}  # in the order of tune.space
            for p in spec.space:
                value = chosen[p.key] if p.key in chosen else getattr(p, end)
                params[p.key] = int(value) if p.integer else value
            try:
                study.config(params, runs=spec.runs, seed=spec.seed)
            except ParameterError as exc:
                raise StudyFileError(
                    f"{echo(study.path, quote=False)}: tune.space: these values cannot run "
                    f"together ({describe(params)}): {exc}"
                ) from None


@contextlib.contextmanager
def _quiet_optuna():
    import optuna

    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(logging.WARNING)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(level)


def _run(cluster: Cluster, configs: list[dict], chunk: int, names: list[str]) -> list:
    """The runs frames of the Monte Carlos of ``configs``, in that order (``names``: each
    one as the error of a failed task names it)."""
    frames: dict[int, Any] = {}

    def on_done(j: int, result) -> None:
        frames[j] = with_derived(result.runs_frame())

    cluster.montecarlos(enumerate(configs), chunk=chunk, on_done=on_done, name=names.__getitem__)
    return [frames[j] for j in range(len(configs))]


def check_tuning(study: Study, *, trials: int | None = None, yes: bool = False) -> int:
    """Check the tuning of ``study`` before anything runs: the trial count, the size and
    the search space; the number of trials. Tuning needs the ``studies`` extra
    (optuna, Dask, pyarrow).

    Parameters
    ----------
    study : Study
        With a ``[tune]``.
    trials : int, optional
        Trials (default: the file's ``trials``).
    yes : bool
        Allow more than :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS` vehicle-steps.

    Returns
    -------
    int

    Raises
    ------
    StudyFileError
        No ``[tune]``, no trial count, or a parameter the configuration refuses.
    ParameterError
        A trial count out of range.
    SweepError
        Too many vehicle-steps without ``yes``.
    """
    from .._extras import check

    check(("optuna", "dask", "distributed", "pyarrow"), "tuning (agvsmc tune)")
    spec = study.tune
    if spec is None:
        raise StudyFileError(f"{echo(study.path, quote=False)}: no [tune] table")
    n = trials if trials is not None else spec.trials
    if n is None:
        raise StudyFileError(
            f"{echo(study.path, quote=False)}: tune: the number of trials "
            f"is missing (give --trials or trials = N in [tune])"
        )
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 100_000:
        raise ParameterError(f"trials must be an integer in [1, 100000], got {echo(n)}")
    samples = _check_space(study)  # (the most a trial has)
    check_size(
        math.ceil(((n + 1) * spec.runs + 2 * spec.holdout) * samples), confirmed=yes, what="tuning"
    )
    return n


def tune(
    study: Study,
    *,
    cluster: Cluster,
    trials: int | None = None,
    progress: Callable[[TuneProgress], None] | None = None,
    yes: bool = False,
) -> TuningResult:
    """Tune ``study``'s ``[tune.space]`` on ``cluster``.

    Parameters
    ----------
    study : Study
        With a ``[tune]`` (:func:`~agvsmc.studies.studyfile.load_study`).
    cluster : Cluster
        Where the Monte Carlos run.
    trials : int, optional
        Trials (default: the file's ``trials``).
    progress : callable, optional
        Called with a :class:`TuneProgress` after each batch of trials.
    yes : bool
        Run more than :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS` vehicle-steps.

    Returns
    -------
    TuningResult

    Raises
    ------
    StudyFileError
        No ``[tune]``, no trial count, or a parameter the configuration refuses.
    SweepError
        Too many vehicle-steps without ``yes``.
    TuningError
        No trial met the constraints (or, without constraints, has a finite objective).
    """
    n = check_tuning(study, trials=trials, yes=yes)
    import optuna
    import pandas as pd

    spec = study.tune
    assert spec is not None  # check_tuning refused a study without [tune]
    base = study.config({}, runs=spec.runs, seed=spec.seed)
    dists = {p.key: _distribution(p) for p in spec.space}
    start = time.monotonic()
    with _quiet_optuna():
        sampler = optuna.samplers.TPESampler(seed=spec.seed % 2**32)
        opt = optuna.create_study(direction="minimize", sampler=sampler)
        compile_first([base], cluster)
        rows: list[dict] = []
        default: Evaluation | None = None
        best = math.inf
        done = 0
        while done < n:
            asked = [opt.ask(dists) for _ in range(min(spec.batch, n - done))]
            configs, valid = [], []
            for t in asked:
                try:
                    configs.append(study.config(t.params, runs=spec.runs, seed=spec.seed).as_dict())
                    valid.append(t)
                except ParameterError as exc:
                    t.set_user_attr("error", str(exc))
            first = default is None
            batch_start = time.monotonic()
            frames = _run(
                cluster,
                ([base.as_dict()] if first else []) + configs,
                spec.chunk,
                (["the defaults"] if first else [])
                + [f"trial {t.number} ({describe(t.params)})" for t in valid],
            )
            seconds = (time.monotonic() - batch_start) / max(1, len(frames))
            if first:
                default = evaluate(frames.pop(0), spec.objective, spec.constraints)
            results = dict(zip((t.number for t in valid), frames))
            for t in asked:
                row = {"trial": t.number, **t.params}
                frame = results.get(t.number)
                if frame is None:
                    opt.tell(t, state=optuna.trial.TrialState.FAIL)
                    row.update(
                        value=math.nan,
                        objective=math.nan,
                        feasible=False,
                        failures=-1,
                        state="FAIL",
                        seconds=0.0,
                        error=t.user_attrs["error"],
                    )
                else:
                    ev = evaluate(frame, spec.objective, spec.constraints)
                    for j, (v, c) in enumerate(zip(ev.constraints, spec.constraints)):
                        if c.penalty == 0:  # TPE's feasibility: <= 0
                            t.set_constraint(
                                f"{j}:{c.label}", v - c.max if math.isfinite(v) else 1e300
                            )
                    ok = math.isfinite(ev.value)
                    if ok:
                        opt.tell(t, ev.value)
                    else:
                        opt.tell(t, state=optuna.trial.TrialState.FAIL)
                    row.update(
                        value=ev.value,
                        objective=ev.objective,
                        feasible=bool(ev.feasible and ok),
                        failures=ev.failures,
                        state="COMPLETE" if ok else "FAIL",
                        seconds=seconds,
                        error="",
                    )
                    for c, v in zip(spec.constraints, ev.constraints):
                        row[f"{c.metric}_{c.statistic}"] = v
                    if row["feasible"] and ev.value < best:
                        best = ev.value
                rows.append(row)
            done += len(asked)
            if progress is not None:
                progress(TuneProgress(done, n, best, time.monotonic() - start))
    frame = pd.DataFrame(rows)
    usable = frame[frame["feasible"]]
    assert default is not None  # the first batch ran the defaults (n >= 1)
    default_ok = bool(default.feasible and math.isfinite(default.value))
    values = usable["value"].to_numpy(dtype=float)
    if default_ok and (usable.empty or default.value <= values.min()):
        return _defaults_win(study, frame, base, default, cluster, spec)
    if usable.empty and spec.constraints:
        raise TuningError(
            f"no trial of {n} met the constraints with a finite objective; "
            f"widen tune.space or loosen tune.constraints",
            default,
        )
    if usable.empty:
        raise TuningError(
            f"no trial of {n} has a finite objective (each was refused, or "
            f"its {spec.objective.label} is not finite); change tune.space",
            default,
        )
    top = int(values.argmin())
    best_trial = int(usable["trial"].iloc[top])
    frame["best"] = frame["trial"] == best_trial
    best_params = {p.key: _plain(frame.loc[frame["best"], p.key].iloc[0]) for p in spec.space}
    best_config = study.config(best_params, runs=spec.runs, seed=spec.seed)
    if not spec.holdout:  # the caller holds its own vehicles out (compare --tune)
        return TuningResult(
            frame, best_params, best_config, base, default.value, {}, spec.objective,
            spec.constraints, spec.space, spec.runs, 0, spec.seed, spec.holdout_seed,
            default_evaluation=default,
        )  # fmt: skip
    held = [
        study.config(best_params, runs=spec.holdout, seed=spec.holdout_seed).as_dict(),
        study.config({}, runs=spec.holdout, seed=spec.holdout_seed).as_dict(),
    ]
    tuned_h, default_h = (
        evaluate(f, spec.objective, spec.constraints)
        for f in _run(
            cluster,
            held,
            spec.chunk,
            [f"the held-out run of trial {best_trial}", "the held-out run of the defaults"],
        )
    )
    return TuningResult(
        frame,
        best_params,
        best_config,
        base,
        default.value,
        {"tuned": tuned_h, "defaults": default_h},
        spec.objective,
        spec.constraints,
        spec.space,
        spec.runs,
        spec.holdout,
        spec.seed,
        spec.holdout_seed,
        default_evaluation=default,
    )


def run_value(config: RunConfig, key: str, controller: Any = None) -> Any:
    """The value the dotted ``key`` has in the run of ``config``: the configuration's, or,
    where it leaves it to the controller (a gain of the SMC's preset, None in the file),
    the value the controller runs with; None if neither has one.

    Parameters
    ----------
    config : RunConfig
        The run.
    key : str
        A dotted key of a study file (``gains.c0``, ``controller.options.gains.c0``).
    controller : Controller, optional
        ``config``'s controller, built already (default: built here).

    Returns
    -------
    object
    """
    from .sweep import value_at

    value = value_at(config.as_dict(), key)
    if value is not None:
        return value
    target: Any = config.build_controller() if controller is None else controller
    for part in key.removeprefix("controller.options.").split("."):
        target = getattr(target, part, None)
    return target if isinstance(target, (int, float, str)) else None


def _defaults_win(study: Study, frame, base: RunConfig, default: Evaluation, cluster, spec):
    """The result where no feasible trial beats the defaults on the tuning vehicles: the
    defaults, rerun once on the held-out vehicles (the same run for both sides)."""
    frame["best"] = False
    best_params = {p.key: _plain(run_value(base, p.key)) for p in spec.space}
    if not spec.holdout:
        return TuningResult(
            frame, best_params, base, base, default.value, {}, spec.objective,
            spec.constraints, spec.space, spec.runs, 0, spec.seed, spec.holdout_seed,
            best_is_default=True, default_evaluation=default,
        )  # fmt: skip
    (held,) = _run(
        cluster,
        [study.config({}, runs=spec.holdout, seed=spec.holdout_seed).as_dict()],
        spec.chunk,
        ["the held-out run of the defaults"],
    )
    held_ev = evaluate(held, spec.objective, spec.constraints)
    return TuningResult(
        frame,
        best_params,
        base,
        base,
        default.value,
        {"tuned": held_ev, "defaults": held_ev},
        spec.objective,
        spec.constraints,
        spec.space,
        spec.runs,
        spec.holdout,
        spec.seed,
        spec.holdout_seed,
        best_is_default=True,
        default_evaluation=default,
    )


def _plain(value: Any) -> Any:
    """A numpy scalar from the frame as the Python number (or string) it was."""
    return value.item() if hasattr(value, "item") else value
