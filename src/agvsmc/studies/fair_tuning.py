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
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple, Sequence

from ..control.base import ControllerChoice
from ..errors import ParameterError
from ..paths.base import path_end_time, reference_name
from ..sim.config import MAX_RUNS, RunConfig
from ..validation import Interval, Validated, integer, param
from .compare import Comparison, _for_controller, compare_controllers
from .studyfile import MAX_SEED

__all__ = [
    "FairTuning",
    "TunedController",
    "tune_controllers",
    "tuned_comparison",
    "training_seed",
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
        if "trials" in settings:
            raise ParameterError("tuning: trials is the number of --tune, not a --tuning key")
        ints = {f.name for f in cls.declared_fields() if f.metadata["kind"] == "int"}
        given = {
            k: int(v) if k in ints and isinstance(v, float) and v.is_integer() else v
            for k, v in settings.items()
        }
        return cls.from_dict({"trials": trials, **given})


def training_seed(seed: int) -> int:
    """The seed of the training vehicles for a comparison drawn with ``seed`` (another
    draw: the comparison's vehicles stay held out).

    Parameters
    ----------
    seed : int
        The comparison's seed.

    Returns
    -------
    int
    """
    return seed + 1 if seed < MAX_SEED else seed - 1


class TunedController(NamedTuple):
    """One controller's tuning in one case.

    ``rule``: the controller as its rule designs it; ``tuned``: as tuned (the rule where
    no feasible trial beats it, or where it has nothing to tune); ``params``: the tuned
    option values (dotted keys under ``controller.options.``); ``trained``, ``rule_value``:
    the tuned and the rule's objective on the training vehicles (penalties included);
    ``result``: the :class:`~agvsmc.studies.tune.TuningResult` (None: nothing tuned);
    ``note``: why the rule was kept, if it was.
    """

    name: str
    rule: ControllerChoice
    tuned: ControllerChoice
    params: dict
    trained: float
    rule_value: float
    result: Any
    note: str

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
        from ..sim.configfile import dump_toml

        data = dataclasses.replace(config, controller=self.tuned).as_dict()
        for key in ("runs", "seed", "x0_spread"):
            data.pop(key, None)
        what = (
            ", ".join(f"{k} = {v:.6g}" for k, v in self.params.items())
            if self.params and not self.note
            else "the rule's values"
        )
        head = (
            f"# agvsmc compare --tune: {self.name} on {reference_name(config.reference)} at "
            f"{config.rate_hz:g} Hz; tuned: {what}\n"
            f"# objective on the training vehicles: {self.trained:.6g} (the rule: "
            f"{self.rule_value:.6g}){'; ' + self.note if self.note else ''}\n"
        )
        return head + dump_toml(data)


def _objective(config: RunConfig):
    from .studyfile import Objective

    stops = path_end_time(config.reference) is not None
    return Objective("moving_error_max" if stops else "position_error_late_max", "q95")


def _study(config: RunConfig, name: str, space: dict, tuning: FairTuning, seed: int):
    from .studyfile import Objective, Parameter, Study, TuneSpec

    peak = tuning.max_peak_voltage
    constraints = (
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


def tune_controllers(
    config: RunConfig,
    controllers: Sequence[Any],
    design: Mapping[str, Any] | None = None,
    *,
    tuning: FairTuning | None = None,
    cluster=None,
    progress: Callable[[str, Any], None] | None = None,
) -> list[TunedController]:
    """Tune each of ``controllers`` on ``config``'s case with the same budget.

    Parameters
    ----------
    config : RunConfig
        The case (as :func:`~agvsmc.studies.compare.compare_controllers` takes it; its
        ``seed`` is the held-out vehicles', the training vehicles are drawn with
        :func:`training_seed`).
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

    Returns
    -------
    list of TunedController
        In the order of ``controllers``.

    Raises
    ------
    ParameterError
        A controller or option the comparison refuses, or a tuning out of range.
    """
    from .._extras import check
    from .compare import check_design
    from .tune import TuningError, tune

    check(("optuna", "dask", "distributed", "pyarrow"), "compare --tune")
    tuning = FairTuning() if tuning is None else tuning
    if not isinstance(tuning, FairTuning):
        raise ParameterError(f"tuning must be a FairTuning, got {tuning!r}")
    design = check_design(list(controllers), design)
    configs = [_for_controller(config, c, design) for c in controllers]
    for cfg in configs:  # every design first: a failing one before minutes of work
        cfg.build_controller()
    if cluster is None:
        from .cluster import Cluster

        with Cluster() as own:
            return tune_controllers(
                config, controllers, design, tuning=tuning, cluster=own, progress=progress
            )
    seed = training_seed(config.seed)
    out = []
    for cfg in configs:
        name = cfg.controller.name
        space = cfg.build_controller().tuning_space()
        if not space:
            out.append(
                TunedController(
                    name, cfg.controller, cfg.controller, {}, math.nan, math.nan, None,
                    "it has nothing to tune",
                )
            )  # fmt: skip
            continue
        study = _study(cfg, name, space, tuning, seed)
        report = None if progress is None else functools.partial(progress, name)
        try:
            result = tune(study, cluster=cluster, trials=tuning.trials, yes=True, progress=report)
        except TuningError as exc:
            out.append(
                TunedController(
                    name, cfg.controller, cfg.controller, {}, math.nan, math.nan, None,
                    f"the rule is kept: {exc}",
                )
            )  # fmt: skip
            continue
        params = {k.removeprefix("controller.options."): v for k, v in result.best_params.items()}
        out.append(
            TunedController(
                name,
                cfg.controller,
                result.best_config.controller,
                params,
                result.best_value,
                result.default_value,
                result,
                "no feasible trial beat the rule on the training vehicles"
                if result.best_is_default
                else "",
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
    if rule is not None:
        rows = rule.rows + rows
    return dataclasses.replace(result, rows=rows)
