"""Fig 6: tracking of the paper's three references (Eq 53-55) with the improved law."""

from __future__ import annotations

from typing import Any

from ..paths.trajectories import TRAJECTORIES, make_trajectory
from ..sim.simulate import simulate
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .paper import FIG6_POSE, PAPER_GAINS, PAPER_REFERENCES
from .verdicts import fig6_verdict

__all__ = ["fig6", "FIG6_METRICS"]

#: The metrics Fig 6 reports per run.
FIG6_METRICS = (
    "position_error_rms",
    "position_error_max",
    "position_error_final",
    "position_error_late_max",
    "heading_error_rms",
    "peak_voltage",
    "chattering_left",
    "chattering_right",
)


#: Fig 6 is the paper's design: the continuous-time law (Eq 49-50), as printed.
FIG6_CONTROLLER = "continuous"


@register_experiment(
    "fig6",
    "Fig 6: tracking of the line, sine and function references",
    rate=Option(
        1000.0, Interval(10.0, 100_000.0, low_open=False, high_open=False), "controller rate, Hz"
    ),
    duration=Option(20.0, Interval(0.0, 600.0, high_open=False), "run length, s"),
)
def fig6(*, rate: float = 1000.0, duration: float = 20.0) -> StudyResult:
    """Eq 53-55 tracked with the improved law (continuous design), with and without
    feedforward.

    Parameters
    ----------
    rate : float
        Controller rate, Hz.
    duration : float
        Run length, s.

    Returns
    -------
    StudyResult
        Per reference and feedforward setting: position error (RMS, max, final, max over
        the second half), heading error RMS, peak voltage, chattering index; the
        ``verdict`` (:func:`~.verdicts.fig6_verdict`); data: the runs.
    """
    runs = []
    metrics: dict[str, Any] = {
        "rate_hz": rate,
        "duration": duration,
        "law": "improved",
        "controller": FIG6_CONTROLLER,
        "x0": list(FIG6_POSE),
        "references": {},
    }
    for name in PAPER_REFERENCES:
        ref = make_trajectory(name)
        with_ff = simulate(
            ref,
            gains=PAPER_GAINS,
            rate_hz=rate,
            duration=duration,
            controller=FIG6_CONTROLLER,
            x0=FIG6_POSE,
        )
        without = simulate(
            ref,
            gains=PAPER_GAINS,
            rate_hz=rate,
            duration=duration,
            feedforward=False,
            controller=FIG6_CONTROLLER,
            x0=FIG6_POSE,
        )
        runs.append((TRAJECTORIES[name][2], with_ff, without))
        metrics["references"][name] = {
            "feedforward": {k: with_ff.metrics[k] for k in FIG6_METRICS},
            "no_feedforward": {k: without.metrics[k] for k in FIG6_METRICS},
        }
    metrics["verdict"] = fig6_verdict(metrics)
    data: dict[str, Any] = {"runs": runs}
    return StudyResult("fig6", metrics, data)
