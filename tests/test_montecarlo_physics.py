"""The Monte Carlo path against plain loops written here: uncertain plants, load torques,
noise routing, and the single run.

What these tests are built to catch: a load scaled by the nominal ``k_R`` instead of the
vehicle's, a sine load at the wrong frequency or phase, noise drawn for the wrong state
entry (or with another entry's std), metrics of the measured instead of the true position,
and a kernel that propagates the nominal plant instead of each vehicle's own.

The load (docs/batch.md, ``Disturbance``): a torque ``T_load`` on each wheel enters the
motor equation as the voltage ``-k_R T_load`` of the *true* vehicle, held over each
sample; ``T_load = A`` (constant) or ``A sin(2 pi f t_k)`` with ``t_k`` the sample time.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from agvsmc import (
    DiscretePlant,
    SMCController,
    VehicleParams,
    make_trajectory,
    run_montecarlo,
    simulate,
)
from agvsmc.plant import PHYSICAL, State
from agvsmc.sim import Disturbance, Noise, Uncertainty
from agvsmc.sim.config import NOISE_FIELDS
from agvsmc.sim.metrics import METRIC_NAMES

REF = make_trajectory("sine")
RATE = 1000.0
DT = 1.0 / RATE
DURATION = 1.0
LATE = METRIC_NAMES.index("position_error_late_max")
RMS = METRIC_NAMES.index("position_error_rms")
FINAL = METRIC_NAMES.index("position_error_final")


def _load(disturbance: Disturbance, t: float) -> float:
    """The documented load torque per wheel at the sample time ``t``, N m."""
    if disturbance.kind == "constant":
        return disturbance.amplitude
    if disturbance.kind == "sine":
        return disturbance.amplitude * math.sin(2.0 * math.pi * disturbance.frequency * t)
    assert disturbance.kind == "none"
    return 0.0


def _plain_loop(
    params,
    x0,
    disturbance: Disturbance,
    duration: float = DURATION,
    *,
    load_k_R: float | None = None,
    load_delay: float = 0.0,
):
    """One vehicle, written out: the true plant from ``params``, a controller designed on
    the nominal vehicle, the documented load; the errors of the true position.

    ``load_k_R`` and ``load_delay`` only serve to build wrong variants (a load scaled by
    another ``k_R``, a load evaluated later than the sample time)."""
    nominal = VehicleParams()
    true = VehicleParams(**dict(zip(PHYSICAL, map(float, params))), u_max=nominal.u_max)
    plant = DiscretePlant.from_params(true, DT)
    ctrl = SMCController(REF, rate_hz=RATE)
    state = State(float(x0[0]), float(x0[1]), float(x0[2]), 0.0, 0.0, 0.0, 0.0)
    n = int(round(duration * RATE))
    u, err, times = [], [], []
    for k in range(n + 1):
        t = k * DT
        u_l, u_r = ctrl.step(t, state)
        u.append((u_l, u_r))
        (x_d, *_), (y_d, *_) = REF.derivatives(t)
        err.append(math.hypot(state.X - x_d, state.Y - y_d))
        times.append(t)
        if k < n:
            load = _load(disturbance, t + load_delay)
            k_R = true.k_R if load_k_R is None else load_k_R
            state = plant.step(state, u_l - k_R * load, u_r - k_R * load)
    err, times = np.array(err), np.array(times)
    return {
        "u": np.array(u),
        "final": np.array(state, dtype=float),
        "t": times,
        "late": float(np.max(err[times >= 0.5 * duration])),
        "rms": math.sqrt(float(np.mean(err**2))),
        "last": float(err[-1]),
    }


ALL_NINE = Uncertainty(0.2)
#: How close the voltages of the two loops are, V: rounding, which the rule's surfaces
#: (c1 = 1e4 at 1 kHz, 400 times the paper's) carry into the voltage (measured 8e-10 V;
#: 5e-12 V with the paper's gains). Each planted bug below moves them by 0.1 V or more.
VOLTS = 1e-8
K_R_ONLY = Uncertainty({"k_R": 0.2})
CASES = [
    ("constant", Disturbance("constant", 0.1), K_R_ONLY, False),
    ("sine", Disturbance("sine", 0.1, 2.0), K_R_ONLY, False),
    ("constant-all-nine", Disturbance("constant", 0.1), ALL_NINE, False),
    ("sine-all-nine", Disturbance("sine", 0.1, 2.0), ALL_NINE, False),
    ("sine-all-nine-compiled", Disturbance("sine", 0.1, 2.0), ALL_NINE, True),
    ("constant-compiled", Disturbance("constant", 0.1), K_R_ONLY, True),
]


@pytest.mark.parametrize("name,disturbance,uncertainty,compiled", CASES, ids=[c[0] for c in CASES])
def test_each_vehicle_equals_a_plain_loop_with_its_own_plant_and_load(
    name, disturbance, uncertainty, compiled
):
    res = run_montecarlo(
        REF,
        runs=3,
        seed=11,
        uncertainty=uncertainty,
        disturbance=disturbance,
        duration=DURATION,
        record=3,
        decimate=1,
        compiled=compiled,
    )
    nominal = np.asarray(VehicleParams().physical)
    factors = res.params / nominal
    uncertain = [j for j, p in enumerate(PHYSICAL) if uncertainty.relative()[p] > 0]
    # the draws are far enough from nominal for a nominal-parameter bug to show: every
    # vehicle's k_R (the load's scale) and some other parameters are off by over 1 %
    assert np.all(np.abs(factors[:, PHYSICAL.index("k_R")] - 1.0) > 0.01), factors
    assert np.all(
        np.sum(np.abs(factors[:, uncertain] - 1.0) > 0.01, axis=1) >= 0.5 * len(uncertain)
    ), factors
    assert np.all(factors[:, [j for j in range(9) if j not in uncertain]] == 1.0)
    assert np.all(res.status == 0)
    np.testing.assert_allclose(
        res.t, np.arange(int(round(DURATION * RATE)) + 1) * DT, rtol=0, atol=1e-15
    )
    for i in range(3):
        plain = _plain_loop(res.params[i], res.x0[i], disturbance)
        np.testing.assert_allclose(
            res.u_left[i],
            plain["u"][:, 0],
            rtol=0,
            atol=VOLTS,
            err_msg=f"{name}: u_left of vehicle {i}",
        )
        np.testing.assert_allclose(
            res.u_right[i],
            plain["u"][:, 1],
            rtol=0,
            atol=VOLTS,
            err_msg=f"{name}: u_right of vehicle {i}",
        )
        np.testing.assert_allclose(
            res.final[i],
            plain["final"],
            rtol=0,
            atol=1e-10,
            err_msg=f"{name}: final state of vehicle {i}",
        )
        assert res.metric_table[i, LATE] == pytest.approx(plain["late"], rel=1e-10, abs=1e-12)
        assert res.metric_table[i, RMS] == pytest.approx(plain["rms"], rel=1e-10, abs=1e-12)
        assert res.metric_table[i, FINAL] == pytest.approx(plain["last"], rel=1e-10, abs=1e-12)


def test_the_plain_loop_sees_each_load_bug():
    """Power of the comparison above: the plain loop with the load scaled by the nominal
    k_R, a sine at half its frequency or half a sample late, or the nominal plant, moves
    the voltages by far more than the VOLTS tolerance (measured: 0.11 V for the late sine,
    4.4 V or more for the others; the right loop: 8e-10 V)."""
    sine = Disturbance("sine", 0.1, 2.0)
    res = run_montecarlo(
        REF,
        runs=1,
        seed=11,
        uncertainty=ALL_NINE,
        disturbance=sine,
        duration=DURATION,
        record=1,
        decimate=1,
        compiled=False,
    )
    params, x0 = res.params[0], res.x0[0]
    u = np.stack([res.u_left[0], res.u_right[0]], axis=1)
    nominal = VehicleParams()
    right = _plain_loop(params, x0, sine)["u"]
    assert np.max(np.abs(right - u)) <= VOLTS
    variants = {
        "load scaled by the nominal k_R": _plain_loop(params, x0, sine, load_k_R=nominal.k_R),
        "sine at half its frequency": _plain_loop(params, x0, Disturbance("sine", 0.1, 1.0)),
        "sine half a sample late": _plain_loop(params, x0, sine, load_delay=0.5 * DT),
        "nominal plant": _plain_loop(nominal.physical, x0, sine),
    }
    for label, other in variants.items():
        assert np.max(np.abs(other["u"] - u)) > 100 * VOLTS, label


# --- noise routing --------------------------------------------------------------------

LEVEL = 1e-3  # SI units: V, m, rad, m/s, m/s^2, rad/s, rad/s^2
#: the state entries (X, Y, theta, v, dv/dt, omega, domega/dt) each field is drawn for
ENTRIES = {
    "voltage": (),
    "position": (0, 1),
    "heading": (2,),
    "speed": (3,),
    "acceleration": (4,),
    "yaw_rate": (5,),
    "yaw_acceleration": (6,),
}


def test_noise_fields_are_the_documented_ones():
    assert set(ENTRIES) == set(NOISE_FIELDS)


def _noisy(field: str | None, compiled: bool):
    noise = Noise() if field is None else Noise(**{field: LEVEL})
    return run_montecarlo(REF, runs=2, seed=5, noise=noise, duration=DURATION, compiled=compiled)


@pytest.fixture(scope="module")
def noise_runs():
    return {field: _noisy(field, compiled=True) for field in (None, *NOISE_FIELDS)}


def test_each_noise_field_changes_the_run_and_differently(noise_runs):
    """Every single-field run differs from the noise-free run and from every other
    single-field run (final states and metric tables), with the same seed."""
    for a, b in itertools.combinations(noise_runs, 2):
        ra, rb = noise_runs[a], noise_runs[b]
        # smallest measured difference of the final states over all pairs: 5.1e-4
        # (yaw_rate against yaw_acceleration)
        assert np.max(np.abs(ra.final - rb.final)) > 1e-6, (a, b)
        assert not np.allclose(
            ra.metric_table, rb.metric_table, rtol=1e-10, atol=0, equal_nan=True
        ), (a, b)


@pytest.mark.parametrize("field", NOISE_FIELDS)
def test_compiled_and_python_agree_with_each_noise(noise_runs, field):
    compiled = noise_runs[field]
    python = _noisy(field, compiled=False)
    np.testing.assert_allclose(python.final, compiled.final, rtol=0, atol=1e-12)
    np.testing.assert_allclose(python.metric_table, compiled.metric_table, rtol=1e-12, atol=1e-15)


def test_position_metrics_are_those_of_the_true_vehicle(noise_runs):
    """With position noise alone, position_error_final is the true vehicle's error at the
    last sample (from ``result.final`` and the reference), not the measured one (which is
    about 1e-3 m away)."""
    res = noise_runs["position"]
    n = int(round(DURATION * RATE))
    (x_d, *_), (y_d, *_) = REF.derivatives(n * DT)
    for i in range(res.runs):
        true = math.hypot(res.final[i, 0] - x_d, res.final[i, 1] - y_d)
        assert res.metric_table[i, FINAL] == pytest.approx(true, rel=0, abs=1e-12)


@pytest.mark.parametrize("field", NOISE_FIELDS)
def test_each_noise_field_reaches_exactly_its_own_entry(monkeypatch, field):
    """The controller's measured state and the applied voltages, recorded inside the closed
    loop of the Monte Carlo (Python path): only the entries of ``field`` are perturbed,
    by noise of the stated std and zero mean; every other entry is the true state."""
    recorded = []
    original = SMCController.kernel_step

    def recording_step(design, memory, t, x, xd, yd, hd):
        out, memory = original(design, memory, t, x, xd, yd, hd)
        recorded.append((tuple(x), (out.u_left, out.u_right)))
        return out, memory

    monkeypatch.setattr(SMCController, "kernel_step", staticmethod(recording_step))
    res = run_montecarlo(
        REF, runs=1, seed=5, noise=Noise(**{field: LEVEL}), duration=DURATION, compiled=False
    )
    monkeypatch.undo()
    n = int(round(DURATION * RATE))
    assert len(recorded) == n + 1
    measured = np.array([m for m, _ in recorded])
    out = np.array([u for _, u in recorded])
    plant = DiscretePlant.from_params(VehicleParams(), DT)

    if field == "voltage":
        # the controller sees the true state; the applied voltages, recovered from two
        # consecutive true states through the exact ZOH model, carry the noise
        x, x1 = measured[:-1], measured[1:]
        p10, p11 = plant.phi_v[1]
        a20, a21, a22 = plant.phi_a[2]
        u1 = (x1[:, 4] - p10 * x[:, 3] - p11 * x[:, 4]) / plant.gam_v[1]
        u2 = (x1[:, 6] - a20 * x[:, 2] - a21 * x[:, 5] - a22 * x[:, 6]) / plant.gam_a[2]
        applied = np.stack([(u1 - u2) / 2.0, (u1 + u2) / 2.0], axis=1)
        noise = applied - out[:-1]
        columns = [noise[:, 0], noise[:, 1]]
        # the last step ends in the recorded final state
        last = plant.step(State(*measured[-2]), *applied[-1])
        np.testing.assert_allclose(np.array(last), res.final[0], rtol=0, atol=1e-12)
    else:
        # replay the true plant with the voltages the controller gave (no voltage noise)
        true = [State(*res.x0[0], 0.0, 0.0, 0.0, 0.0)]
        for k in range(n):
            true.append(plant.step(true[-1], *out[k]))
        true = np.array(true)
        np.testing.assert_allclose(true[-1], res.final[0], rtol=0, atol=1e-12)
        diff = measured - true
        others = [j for j in range(7) if j not in ENTRIES[field]]
        assert np.max(np.abs(diff[:, others])) <= 1e-12, (field, np.max(np.abs(diff), axis=0))
        columns = [diff[:, j] for j in ENTRIES[field]]
    for c in columns:
        assert np.std(c) == pytest.approx(LEVEL, rel=0.15)  # ~n samples: 2 % spread
        assert abs(np.mean(c)) < 5 * LEVEL / math.sqrt(c.size)
    if len(columns) == 2:  # independent draws per axis / per wheel
        assert abs(np.corrcoef(columns[0], columns[1])[0, 1]) < 0.15


# --- the single run -------------------------------------------------------------------


@pytest.mark.parametrize("compiled", [False, True])
def test_a_nominal_vehicle_with_a_sine_load_is_the_single_run(compiled):
    """Zero uncertainty: vehicle 0 of the Monte Carlo is ``simulate`` with the same load."""
    load = Disturbance("sine", 0.1, 1.0)
    run = simulate(REF, duration=2.0, disturbance=load)
    mc = run_montecarlo(
        REF, runs=1, duration=2.0, disturbance=load, record=1, decimate=1, compiled=compiled
    )
    np.testing.assert_allclose(mc.params[0], VehicleParams().physical, rtol=0, atol=0)
    np.testing.assert_allclose(mc.u_left[0], run.u_left, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mc.u_right[0], run.u_right, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mc.final[0], run.final[0], rtol=0, atol=1e-12)
    for j, name in enumerate(METRIC_NAMES):
        expected = run.metrics[name]
        if expected is None:
            assert math.isnan(mc.metric_table[0, j]), name
        else:
            assert mc.metric_table[0, j] == pytest.approx(expected, rel=1e-12, abs=1e-12), name
    # and the load did act: the controller's voltages differ from the free run's (the
    # default design estimates the load and compensates it, so the paths hardly differ)
    free = simulate(REF, duration=2.0)
    assert np.max(np.abs(free.u_left - run.u_left)) > 0.1


def test_an_uncertain_vehicle_is_the_single_run_of_its_plant():
    """Vehicle i of the Monte Carlo (own parameters, constant load) is
    ``simulate(plant=its parameters, x0=its pose)`` with the same load (1e-10: the batch
    grades the position quadrature on the nominal vehicle, the single run on its own)."""
    load = Disturbance("constant", 0.05)
    mc = run_montecarlo(
        REF,
        runs=2,
        seed=3,
        uncertainty=ALL_NINE,
        disturbance=load,
        duration=DURATION,
        x0_spread=(0.1, 0.1),
        record=2,
        decimate=1,
        compiled=False,
    )
    for i in range(2):
        plant = VehicleParams(**dict(zip(PHYSICAL, map(float, mc.params[i]))))
        run = simulate(REF, duration=DURATION, plant=plant, x0=tuple(mc.x0[i]), disturbance=load)
        np.testing.assert_allclose(mc.u_left[i], run.u_left, rtol=0, atol=1e-10)
        np.testing.assert_allclose(mc.final[i], run.final[0], rtol=0, atol=1e-10)
        for j in (LATE, RMS, FINAL):
            assert mc.metric_table[i, j] == pytest.approx(run.metric_table[0, j], rel=1e-10)
