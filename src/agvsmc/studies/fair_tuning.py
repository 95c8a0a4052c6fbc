"""Fair tuning for a comparison: every controller tuned with the same budget, objective and
constraints (``agvsmc compare --tune TRIALS``, docs/baselines.md, "Tuned comparison").

Each compared controller declares what may be tuned (:meth:`Controller.tuning_space
<agvsmc.control.base.Controller.tuning_space>`: its own options, each range containing the
value its rule gives). :func:`tune_controllers` gives each the same optuna budget
(:func:`~agvsmc.studies.tune.tune`: seeded TPE, the same training vehicles for every trial
and every controller), the same objective (the 95th percentile of the error the verdict
ranks on: a route's moving error, any other path's late error) and the same constraints
(:class:`FairTuning`: the 95th percentiles of the time at the supply limit, the chattering
and the peak voltage). The training vehicles are drawn with another seed than the
comparison's Monte Carlo, whose vehicles are therefore held out: :func:`tuned_comparison`
reruns the comparison with the tuned controllers on them, beside the rule-based one.

A tuning never returns a controller worse than its rule on the training vehicles: the rule
is evaluated first, and kept where no feasible trial beats it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Sequence

from ..control.base import ControllerChoice
from ..errors import ParameterError
from ..paths.base import path_end_time, reference_name
from ..sim.config import MAX_RUNS, RunConfig
from ..validation import Interval, Validated, integer, param
from .compare import Comparison, _for_controller, compare_controllers

__all__ = [
    "FairTuning",
    "TunedController",
    "tune_controllers",
    "tuned_comparison",
    "tune_and_compare",
    "training_seed",
    "tuned_file",
    "better_than_rule",
    "TUNING_EXTRAS",
]


@dataclass(frozen=True, kw_only=True)
class FairTuning(Validated):
    """What every controller of a tuned comparison gets: the budget, the training vehicles
    and the constraints (the same for all)."""

    label = "tuning"

    trials: int = integer(20, Interval(1, 100_000, low_open=False, high_open=False),
                          "optuna trials per controller and case")  # fmt: skip
    runs: int = integer(50, Interval(1, MAX_RUNS, low_open=False, high_open=False),
                        "training vehicles of each trial")  # fmt: skip
    batch: int = integer(4, Interval(1, 256, low_open=False, high_open=False),
                         "trials asked of the optimiser at once")  # fmt: skip
    max_failures: float = param(
        0.0,
        Interval(0.0, 1.0, low_open=False, high_open=False),
        "share of the training vehicles a trial may lose, at most (0: none)",
    )
    max_saturation: float = param(
        0.5,
        Interval(0.0, 1e6, low_open=False, high_open=False),
        "95th percentile of the time either wheel is at the supply limit, at most, s",
    )
    max_chattering: float = param(
        50.0,
        Interval(0.0, math.inf, low_open=True, high_open=False),
        "95th percentile of the chattering (mean of the wheels' total variation rate), "
        "at most, V/s",
    )
    max_peak_voltage: float | None = param(
        None,
        Interval(0.0, math.inf, low_open=True, high_open=True),
        "95th percentile of the peak voltage, at most, V (default: the supply limit u_max)",
        optional=True,
    )

    @classmethod
    def from_options(cls, trials: Any, settings: Mapping[str, Any]) -> "FairTuning":
        """The tuning of ``--tune TRIALS --tuning NAME=VALUE ...``: ``settings`` as the
        command line reads them (numbers as floats; an integral one is taken for an
        integer field).

        Parameters
        ----------
        trials : int
            Trials per controller and case.
        settings : mapping
            Field name -> value (not ``trials``).

        Returns
        -------
        FairTuning

        Raises
        ------
        ParameterError
            An unknown name or a value out of range.
        """
        if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 100_000:
            raise ParameterError(
                f"--tune: trials must be an integer in [1, 100000], got {trials!r}"
            )
        if "trials" in settings:
            raise ParameterError("tuning: trials is the number of --tune, not a --tuning key")
        keys = [f.name for f in cls.declared_fields() if f.name != "trials"]
        for key in settings:
            if key not in keys:
                raise ParameterError(f"tuning: unknown key {key!r}; its keys are {', '.join(keys)}")
        ints = {f.name for f in cls.declared_fields() if f.metadata["kind"] == "int"}
        given = {
            k: int(v) if k in ints and isinstance(v, float) and v.is_integer() else v
            for k, v in settings.items()
        }
        return cls.from_dict({"trials": trials, **given})

    def check_size(self, config: RunConfig, controllers: int, *, yes: bool = False) -> None:
        """Refuse a tuning of more than :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS`
        vehicle-steps unless ``yes`` (``compare --yes``): ``controllers`` x (``trials`` +
        the rule) x ``runs`` training vehicles x the case's samples.

        Parameters
        ----------
        config : RunConfig
            The case.
        controllers : int
            How many are tuned.
        yes : bool
            Run it anyway.

        Raises
        ------
        SweepError
            Too large without ``yes``.
        """
        from .sweep import check_size

        steps = controllers * (self.trials + 1) * self.runs * config.samples
        check_size(steps, confirmed=yes, what="tuning (compare --tune)")


def training_seed(seed: int) -> int:
    """The seed of the training vehicles for a comparison drawn with ``seed`` (another
    draw, :func:`~agvsmc.studies.studyfile.other_seed`: the comparison's vehicles stay
    held out).

    Parameters
    ----------
    seed : int
        The comparison's seed.

    Returns
    -------
    int
    """
    from .studyfile import other_seed

    return other_seed(seed)


#: The extras a tuned comparison needs.
TUNING_EXTRAS = ("optuna", "dask", "distributed", "pyarrow")


def tuned_file(name: str, case: str | None = None, rate_hz: float | None = None) -> str:
    """The file of a tuned controller: ``tuned-NAME.toml`` (``compare --tune``), or with
    the case's label and rate ``tuned-CASE-RATEhz-NAME.toml`` (``reproduce``: ``sine, +-40
    %`` at 100 Hz is ``tuned-sine-pm40-100hz-NAME.toml``).

    Parameters
    ----------
    name : str
        The controller.
    case : str, optional
        The case's label.
    rate_hz : float, optional
        Its rate, Hz (with ``case``).

    Returns
    -------
    str
    """
    if case is None:
        return f"tuned-{name}.toml"
    stem = re.sub(r"[^a-z0-9]+", "-", case.lower().replace("+-", "pm")).strip("-")
    return f"tuned-{stem}-{rate_hz:g}hz-{name}.toml"


class TunedController(NamedTuple):
    """One controller's tuning in one case.

    ``rule``: the controller as its rule designs it; ``tuned``: as tuned (the rule where
    it has nothing to tune, or no trial beats it: :func:`tune_controllers`); ``params``:
    its option values (dotted keys under ``controller.options.``; a drive bandwidth above
    the cap 0.3 x rate runs at the cap); ``trained``, ``rule_value``: the objective of the
    tuned and of the rule on the training vehicles (NaN: not run); ``failures``,
    ``rule_failures``: the training vehicles each lost (-1: not run);
    ``result``: the :class:`~agvsmc.studies.tune.TuningResult` (None: nothing tuned, or
    no trial met the constraints);
    ``note``: why the rule was kept, if it was.
    """

    name: str
    rule: ControllerChoice
    tuned: ControllerChoice
    params: dict
    trained: float
    rule_value: float
    failures: int
    rule_failures: int
    result: Any
    note: str

    def summary(self) -> dict:
        """The tuning as JSON-ready numbers (``compare.json``, ``metrics.json``)."""
        return {
            "params": self.params,
            "training_objective": self.trained,
            "rule_training_objective": self.rule_value,
            "training_failures": self.failures,
            "rule_training_failures": self.rule_failures,
            "note": self.note,
        }

    def toml(self, config: RunConfig) -> str:
        """The case with the tuned controller as a configuration file (``simulate
        --config``, ``montecarlo --config``, ``compare --config``).

        Parameters
        ----------
        config : RunConfig
            The case (its Monte Carlo's runs and seed are left out).

        Returns
        -------
        str
        """
        from .tune import config_toml

        what = (
            ", ".join(f"{k} = {v:.6g}" for k, v in self.params.items())
            if self.params and not self.note
            else "the rule's values"
        )
        head = (
            f"# agvsmc compare --tune: {self.name} on {reference_name(config.reference)} at "
            f"{config.rate_hz:g} Hz; tuned: {what}\n"
            f"# objective on the training vehicles: {self.trained:.6g}, {self.failures} lost "
            f"(the rule: {self.rule_value:.6g}, {self.rule_failures} lost)"
            f"{'; ' + self.note if self.note else ''}\n"
            "# (with the Monte Carlo's load: compare's nominal row has none, --disturbance "
            "none)\n"
        )
        return config_toml(dataclasses.replace(config, controller=self.tuned), head)


def _objective(config: RunConfig):
    from .studyfile import Objective

    stops = path_end_time(config.reference) is not None
    return Objective("moving_error_max" if stops else "position_error_late_max", "q95")


def _study(config: RunConfig, name: str, space: dict, tuning: FairTuning, seed: int):
    from .studyfile import Objective, Parameter, Study, TuneSpec

    peak = tuning.max_peak_voltage
    constraints = (
        Objective("failures", "mean", tuning.max_failures),  # (the share lost)
        Objective("saturation_time", "q95", tuning.max_saturation),
        Objective("chattering", "q95", tuning.max_chattering),
        Objective("peak_voltage", "q95", config.vehicle.u_max if peak is None else peak),
    )
    spec = TuneSpec(
        space=tuple(
            Parameter(f"controller.options.{key}", lo, hi, log=True)
            for key, (lo, hi) in space.items()
        ),
        objective=_objective(config),
        constraints=constraints,
        runs=tuning.runs,
        seed=seed,
        holdout=0,
        holdout_seed=seed,
        trials=tuning.trials,
        batch=tuning.batch,
        chunk=max(1, math.ceil(tuning.runs / 2)),
    )
    return Study(f"compare --tune ({name})", config.as_dict(), None, spec)


def _kept(
    name: str, rule: ControllerChoice, default: Any, note: str, params: dict, result: Any = None
) -> TunedController:
    nan = math.nan
    return TunedController(
        name,
        rule,
        rule,
        params,
        nan if default is None else default.objective,
        nan if default is None else default.objective,
        -1 if default is None else default.failures,
        -1 if default is None else default.failures,
        result,
        note,
    )


def better_than_rule(trials, failures: int, objective: float):
    """The trial a tuning takes: of the ``trials`` (a tuning's frame: ``feasible``,
    ``failures``, ``objective`` per trial) that meet every constraint, lose at most
    ``failures`` training vehicles (the rule's) and have an objective below ``objective``
    (the rule's), the one with the lowest objective (the first of equals); None if there
    is none.

    Parameters
    ----------
    trials : pandas.DataFrame
        :attr:`~agvsmc.studies.tune.TuningResult.trials`.
    failures : int
        The rule's lost training vehicles.
    objective : float
        The rule's objective.

    Returns
    -------
    pandas.Series or None
    """
    better = trials[
        trials["feasible"].astype(bool)
        & (trials["failures"] <= failures)
        & (trials["objective"] < objective)
    ]
    return None if better.empty else better.loc[better["objective"].idxmin()]


def tune_controllers(
    config: RunConfig,
    controllers: Sequence[Any],
    design: Mapping[str, Any] | None = None,
    *,
    tuning: FairTuning | None = None,
    cluster=None,
    progress: Callable[[str, Any], None] | None = None,
    yes: bool = False,
) -> list[TunedController]:
    """Tune each of ``controllers`` on ``config``'s case with the same budget.

    Each gets :class:`FairTuning`'s trials of :func:`~agvsmc.studies.tune.tune` over its
    :meth:`~agvsmc.control.base.Controller.tuning_space`, on the same training vehicles
    (:func:`training_seed`), the objective the 95th percentile of the error the verdict
    ranks on, the constraints no training vehicle lost and those of :class:`FairTuning`.
    Of the trials that meet every constraint, those that lose no more training vehicles
    than the rule and have a lower objective are candidates, and the lowest is taken;
    without one the rule is kept: a tuned controller is never worse than its rule there.

    Parameters
    ----------
    config : RunConfig
        The case (as :func:`~agvsmc.studies.compare.compare_controllers` takes it; its
        ``seed`` is the held-out vehicles').
    controllers : sequence
        Names, tables or :class:`~agvsmc.control.ControllerChoice` (as for
        :func:`~agvsmc.studies.compare.compare_controllers`).
    design : mapping, optional
        Options for the controllers that take them.
    tuning : FairTuning, optional
        Budget, training vehicles and constraints (default: :class:`FairTuning`).
    cluster : Cluster, optional
        Where the Monte Carlos run (default: a LocalCluster of this machine for the call).
    progress : callable, optional
        Called with the controller's name and each
        :class:`~agvsmc.studies.tune.TuneProgress`.
    yes : bool
        Run a tuning of more than :data:`~agvsmc.sim.config.CONFIRM_VEHICLE_STEPS`
        vehicle-steps (:meth:`FairTuning.check_size`).

    Returns
    -------
    list of TunedController
        In the order of ``controllers``.

    Raises
    ------
    ParameterError
        A controller or option the comparison refuses, or a tuning out of range.
    SweepError
        Too large without ``yes``.
    """
    from .._extras import check
    from .compare import check_design
    from .tune import TuningError, _plain, run_value, tune

    check(TUNING_EXTRAS, "compare --tune")
    tuning = FairTuning() if tuning is None else tuning
    if not isinstance(tuning, FairTuning):
        raise ParameterError(f"tuning must be a FairTuning, got {tuning!r}")
    design = check_design(list(controllers), design)
    configs = [_for_controller(config, c, design) for c in controllers]
    built = [cfg.build_controller() for cfg in configs]  # (a failing one before any work)
    tuning.check_size(config, len(configs), yes=yes)
    if cluster is None:
        from .cluster import Cluster

        with Cluster() as own:
            return tune_controllers(
                config, controllers, design, tuning=tuning, cluster=own, progress=progress,
                yes=yes,
            )  # fmt: skip
    seed = training_seed(config.seed)
    out = []
    for cfg, ctrl in zip(configs, built):
        name, rule = cfg.controller.name, cfg.controller
        space = ctrl.tuning_space()
        if not space:
            out.append(_kept(name, rule, None, "it has nothing to tune", {}))
            continue
        at_rule = {k: run_value(cfg, f"controller.options.{k}", ctrl) for k in space}
        study = _study(cfg, name, space, tuning, seed)
        report = None if progress is None else functools.partial(progress, name)
        try:
            result = tune(study, cluster=cluster, trials=tuning.trials, yes=True, progress=report)
        except TuningError as exc:
            note = (
                f"the rule is kept: no trial of {tuning.trials} met every constraint on "
                f"the training vehicles"
            )
            out.append(_kept(name, rule, exc.default, note, at_rule))
            continue
        default = result.default_evaluation
        row = better_than_rule(result.trials, default.failures, default.objective)
        if row is None:
            note = (
                "the rule is kept: no trial that meets every constraint beats it on the "
                "training vehicles"
            )
            out.append(_kept(name, rule, default, note, at_rule, result))
            continue
        chosen = {p.key: _plain(row[p.key]) for p in study.tune.space}  # type: ignore[union-attr]
        tuned_config = study.config(chosen, runs=tuning.runs, seed=seed)
        out.append(
            TunedController(
                name,
                rule,
                tuned_config.controller,
                {k.removeprefix("controller.options."): v for k, v in chosen.items()},
                float(row["objective"]),
                default.objective,
                int(row["failures"]),
                default.failures,
                result,
                "",
            )
        )
    return out


def tuned_comparison(
    config: RunConfig,
    tuned: Sequence[TunedController],
    rule: Comparison | None = None,
    *,
    path: str | None = None,
    nominal: bool = True,
) -> Comparison:
    """The comparison of the tuned controllers on ``config``'s (held-out) vehicles, its
    rows marked ``tuning = "tuned"``, after the rows of ``rule`` (the rule-based
    comparison of the same case) if given: the two side by side, each ranked on its own.

    Parameters
    ----------
    config : RunConfig
        The case (its seed: the held-out vehicles).
    tuned : sequence of TunedController
        From :func:`tune_controllers`.
    rule : Comparison, optional
        The rule-based comparison of the case.
    path : str, optional
        The path's label in the rows.
    nominal : bool
        Also run the nominal vehicle.

    Returns
    -------
    Comparison
    """
    result = compare_controllers(
        config, controllers=[t.tuned for t in tuned], path=path, nominal=nominal
    )
    rows = tuple(r._replace(tuning="tuned") for r in result.rows)
    if rule is None:
        return dataclasses.replace(result, rows=rows)
    # the controllers are the rule's: compare.json's --config reruns the comparison
    return dataclasses.replace(result, rows=rule.rows + rows, controllers=rule.controllers)


def tune_and_compare(
    config: RunConfig,
    controllers: Sequence[Any],
    design: Mapping[str, Any] | None,
    rule: Comparison,
    **tuning: Any,
) -> tuple[Comparison, list[TunedController]]:
    """:func:`tune_controllers` then :func:`tuned_comparison` beside ``rule``: what
    ``compare --tune`` runs.

    Parameters
    ----------
    config : RunConfig
        The case.
    controllers : sequence
        As for :func:`tune_controllers`.
    design : mapping or None
        Their options.
    rule : Comparison
        The rule-based comparison of the case.
    **tuning
        ``tuning``, ``cluster``, ``progress``, ``yes`` of :func:`tune_controllers`.

    Returns
    -------
    (Comparison, list of TunedController)
    """
    tuned = tune_controllers(config, controllers, design, **tuning)
    return tuned_comparison(config, tuned, rule), tuned
