"""Every field of a run's configuration round-trips through ``RunConfig.as_dict`` (the
``config`` of ``summary.json``), its JSON text and its TOML text, and a Monte Carlo
reruns bit for bit from its ``summary.json`` (issue 21, item 3)."""

from __future__ import annotations

import json
import tempfile
from dataclasses import replace
from pathlib import Path

import pandas as pd
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from agvsmc.control import CONTROLLERS, BaselineTuning, ControllerChoice, Gains, RobustTuning
from agvsmc.errors import ParameterError
from agvsmc.laws.base import LAWS, make_law
from agvsmc.output import to_json
from agvsmc.paths import ROUTES, make_route, make_trajectory
from agvsmc.paths.base import Setpoint, describe_reference
from agvsmc.paths.trajectories import TRAJECTORIES, Trajectory
from agvsmc.plant import VehicleParams
from agvsmc.sensing import EstimatorTuning, parse_sensors
from agvsmc.sim import RunConfig, load_config
from agvsmc.sim.config import NOISE_FIELDS, Disturbance, Noise, Uncertainty
from agvsmc.sim.configfile import dump_toml

FACTOR = st.floats(0.5, 2.0)


def _scaled(draw, cls, names=None):
    """An instance of ``cls`` with a few of its fields scaled from their defaults."""
    values = cls().as_dict()
    names = (
        [k for k, v in values.items() if isinstance(v, float) and not isinstance(v, bool) and v > 0]
        if names is None
        else names
    )
    for name in draw(st.lists(st.sampled_from(names), max_size=3, unique=True)):
        values[name] = values[name] * draw(FACTOR)
    return cls.from_dict(values)


@st.composite
def references(draw, single: bool):
    kind = draw(
        st.sampled_from(
            ["trajectory", "route", "waypoints", "custom"] + (["setpoint"] if single else [])
        )
    )
    if kind == "trajectory":
        return make_trajectory(draw(st.sampled_from(sorted(TRAJECTORIES))))
    if kind == "route":
        return make_route(draw(st.sampled_from(sorted(ROUTES))), v_max=draw(st.floats(0.3, 1.5)))
    if kind == "waypoints":
        from agvsmc.paths.waypoints import from_waypoints

        length = draw(st.floats(1.0, 10.0))
        return from_waypoints(
            [[0.0, 0.0], [length, 0.0], [length, draw(st.floats(1, 5))]],
            dwell=[0.0, draw(st.floats(0.0, 2.0)), 0.0],
        )
    if kind == "custom":
        a = draw(st.floats(0.1, 2.0))
        return Trajectory.from_expressions("t", f"{a!r}*sin(t)")
    return Setpoint(v_d=draw(st.floats(0.0, 1.0)), theta_d=draw(st.floats(-3.0, 3.0)))


@st.composite
def configs(draw):
    """A random valid RunConfig: a single run or a Monte Carlo."""
    runs = draw(st.sampled_from([1, 1, 2, 7]))
    controller = draw(st.sampled_from(sorted(CONTROLLERS)))
    kw: dict = {
        "reference": draw(references(single=runs == 1)),
        "runs": runs,
        "seed": draw(st.integers(0, 2**63)),
        "rate_hz": draw(st.sampled_from([100.0, 250.0, 1000.0, 1234.5])),
    }
    record = CONTROLLERS[controller].options_type
    takes = record.field_names()
    options: dict = {}
    if "law" in takes and draw(st.booleans()):
        name = draw(st.sampled_from(sorted(LAWS)))
        options["law"] = (
            make_law(name, k=1.7)
            if name in ("constant", "exponential", "power")
            else make_law(name, k1=draw(st.floats(1.0, 2.0)))
        )
    if "gains" in takes:
        options["gains"] = _scaled(draw, Gains)
    if "robust" in takes:
        options["robust"] = _scaled(draw, RobustTuning, ["K_speed", "K_attitude", "boundary_layer"])
    if "feedforward" in takes:
        options["feedforward"] = draw(st.booleans())
    if "baseline" in takes:
        options["baseline"] = _scaled(draw, BaselineTuning)
    try:
        kw["controller"] = ControllerChoice(controller, record(**options))
    except ParameterError:  # a law the controller fixes otherwise
        assume(False)
    kw["vehicle"] = _scaled(draw, VehicleParams, ["M", "m", "J_z", "k_R"])
    if runs == 1 and draw(st.booleans()):
        kw["plant"] = _scaled(draw, VehicleParams, ["M", "m", "J_z", "k_R"])
    # a duration of whole samples (as_dict writes the run's length: see the test below)
    kw["duration"] = draw(st.none() | st.integers(1, 3000).map(lambda n: n / kw["rate_hz"]))
    kw["x0"] = (draw(st.floats(-5, 5)), draw(st.floats(-5, 5)), draw(st.floats(-10, 10)))
    kind = draw(st.sampled_from(["none", "constant", "sine", "random"]))
    kw["disturbance"] = Disturbance(
        kind, draw(st.floats(0.0, 0.5)), draw(st.floats(0.0, 3.0)) if kind == "sine" else 0.0
    )
    if draw(st.booleans()):
        kw["sensors"] = parse_sensors("default")
        kw["estimator"] = _scaled(draw, EstimatorTuning, ["odometry_noise", "heading_noise"])
        kw["noise"] = Noise(voltage=draw(st.floats(0.0, 0.1)))
    else:
        kw["noise"] = Noise(
            **{
                name: draw(st.floats(0.0, 0.01))
                for name in draw(st.lists(st.sampled_from(NOISE_FIELDS), max_size=3, unique=True))
            }
        )
    if draw(st.booleans()):
        rel = draw(
            st.floats(0.0, 0.3)
            | st.fixed_dictionaries(
                {}, optional={p: st.floats(0.0, 0.3) for p in ("M", "J_z", "k_R")}
            )
        )
        kw["uncertainty"] = Uncertainty(rel, draw(st.sampled_from(["uniform", "normal"])))
    if runs > 1 or draw(st.booleans()):
        kw["x0_spread"] = (draw(st.floats(0.0, 0.5)), draw(st.floats(0.0, 0.5)))
    try:
        return RunConfig(**kw)
    except ParameterError:
        assume(False)


def _assert_same(again: RunConfig, config: RunConfig) -> None:
    # a route has no value equality: the same description is the same route
    assert describe_reference(again.reference) == describe_reference(config.reference)
    assert replace(again, reference=config.reference) == config


@settings(max_examples=150, deadline=None)
@given(configs())
def test_every_field_round_trips_through_as_dict_json_and_toml(config):
    data = config.as_dict()
    _assert_same(RunConfig.from_dict(data), config)
    _assert_same(RunConfig.from_dict(json.loads(to_json(data))), config)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "summary.json").write_text(to_json({"config": data, "metrics": {}}))
        _assert_same(load_config(Path(tmp) / "summary.json"), config)
        (Path(tmp) / "run.toml").write_text(dump_toml(data))
        _assert_same(load_config(Path(tmp) / "run.toml"), config)


def test_a_duration_between_samples_comes_back_as_the_run_s_length():
    config = RunConfig(reference=make_trajectory("sine"), rate_hz=1000.0, duration=1.23456)
    again = RunConfig.from_dict(config.as_dict())
    assert (again.duration, again.samples) == (1.235, config.samples) == (1.235, 1235)
    assert again == replace(config, duration=1.235) and again.as_dict() == config.as_dict()


def test_the_monte_carlo_fields_are_written_for_one_vehicle_too():
    config = RunConfig(reference=make_trajectory("sine"), x0=(0.0, 0.1, 4.0), x0_spread=(0.3, 0.2))
    data = config.as_dict()
    assert (data["runs"], data["x0_spread"], data["x0"]) == (1, [0.3, 0.2], [0.0, 0.1, 4.0])
    assert RunConfig(reference=make_trajectory("sine")).as_dict()["runs"] == 1


def test_a_fixed_law_is_the_configuration_s_law():
    config = RunConfig(reference=make_trajectory("sine"), controller="smc-sign")
    assert config.law == make_law("constant") == config.options.law
    assert RunConfig.from_dict(config.as_dict()) == config


@settings(
    max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    runs=st.integers(1, 3),
    seed=st.integers(0, 2**63),
    spread=st.floats(0.0, 0.5),
    heading=st.floats(-7.0, 7.0),
    rel=st.floats(0.0, 0.3),
    distribution=st.sampled_from(["uniform", "normal"]),
    samples=st.integers(20, 200),
    rate=st.sampled_from(["100", "500"]),
    load=st.sampled_from(["none", "random:0.1", "sine:0.2,1.5"]),
)
def test_a_monte_carlo_reruns_bit_for_bit_from_its_summary(
    cli, runs, seed, spread, heading, rel, distribution, samples, rate, load
):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        duration = repr(samples / float(rate))
        argv = [
            "--trajectory",
            "sine",
            "--runs",
            runs,
            "--seed",
            seed,
            "--x0-spread",
            f"{spread!r},{spread / 2!r}",
            "--x0",
            f"0,0.1,{heading!r}",
            "--uncertainty",
            repr(rel),
            "--distribution",
            distribution,
            "--duration",
            duration,
            "--rate",
            rate,
            "--disturbance",
            load,
            "--quiet",
        ]
        assert cli("montecarlo", *argv, "--out", tmp / "a")[0] == 0
        assert (
            cli(
                "montecarlo", "--config", tmp / "a" / "summary.json", "--out", tmp / "b", "--quiet"
            )[0]
            == 0
        )
        first, again = ((tmp / d / "summary.json").read_text() for d in "ab")
        assert again == first
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp / "a" / "runs.parquet"),
            pd.read_parquet(tmp / "b" / "runs.parquet"),
            check_exact=True,
        )
