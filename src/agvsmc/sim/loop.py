"""The closed loop, written once.

:func:`run_vehicle` is one vehicle over one run, sample by sample: measure (the true
state with noise, or with sensors the sensor readings, :func:`agvsmc.sensing.sensors.measure`,
turned into the controller's state by the estimator,
:func:`agvsmc.sensing.estimator_kernel.estimator_step`), control (``controller_step``), metrics
(:mod:`agvsmc.sim.metrics`), record, load and voltage noise, propagate the plant exactly
(:func:`agvsmc.plant.plant_step`'s :func:`~agvsmc.plant.discrete.nodes_step`), check for
divergence. :func:`run_chunk` runs it for a
block of vehicles of a batch, each with its own true parameters (its own exact
discretisation: :func:`vehicle_coefficients` and :func:`plant_record`, which the
Gymnasium environments use too), initial pose and seed.

Both are plain Python over plain numbers. ``controller_step`` is a placeholder:
:func:`loop_for` binds it to a controller's ``kernel_step`` (:func:`agvsmc._jit.bound`),
as Python for :func:`agvsmc.simulate` and the reference path of the batch engine, or
compiled for the batch engine. The loop is therefore the same for every controller and
every path, and the compiled engine equals the single run to rounding.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..control.base import ControlOutput, Controller
from ..plant.discrete import (
    DiscretePlant,
    nodes_distance,
    nodes_step,
    matrix2,
    matrix3,
    plant_coefficients,
)
from ..plant.effects import (
    DELAY_SLOTS,
    delayed_voltages,
    drive_voltages,
    friction_loads,
    supply_voltage,
)
from ..plant.drive import VoltageLimits, limit_voltages
from ..plant.frames import wrap_angle_scalar
from ..plant.slip import slip_hold
from ..plant.vehicle import PHYSICAL, State, attitude_inertia, model_coefficients, speed_inertia
from ..sensing.estimator_kernel import (
    F_DROPPED,
    estimator_coast,
    estimator_memory,
    estimator_memory_lists,
    estimator_start,
    estimator_step,
)
from ..sensing.sensors import fix_queue_reset, measure
from .metrics import (
    A_DROPPED,
    A_SKIPPED,
    N_ACC,
    metrics_energy,
    metrics_path,
    metrics_result,
    metrics_start,
    metrics_step,
)

__all__ = [
    "SERIES",
    "LoopSpec",
    "VehicleRun",
    "Truth",
    "run_vehicle",
    "run_chunk",
    "loop_for",
    "vehicle_coefficients",
    "plant_record",
    "LOAD_NONE",
    "LOAD_CONSTANT",
    "LOAD_SINE",
    "LOAD_RANDOM",
    "OK",
    "CONTROL_NON_FINITE",
    "STATE_NON_FINITE",
    "INTERRUPTED",
    "STOP_EVERY",
    "python_step",
]

#: Recorded series, in this order (SI units: s, m, rad, m/s, rad/s, V). Positions,
#: heading, speeds and the errors are the true vehicle's; theta and theta_d are wrapped.
#: The ``_hat`` series are what the controller was given: the estimate with sensors,
#: the (noisy) measured state without.
SERIES = (
    "t",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "x_d",
    "y_d",
    "theta_d",
    "v_d",
    "e_x",
    "e_y",
    "e_theta",
    "e_v",
    "s3",
    "s4",
    "u_left",
    "u_right",
    "x_hat",
    "y_hat",
    "theta_hat",
    "v_hat",
    "omega_hat",
)

LOAD_NONE, LOAD_CONSTANT, LOAD_SINE, LOAD_RANDOM = 0, 1, 2, 3
#: :attr:`VehicleRun.status`: completed; the controller's voltages became non-finite;
#: the state became non-finite; stopped by the ``stop`` flag (Ctrl-C).
OK, CONTROL_NON_FINITE, STATE_NON_FINITE, INTERRUPTED = 0, 1, 2, 3
#: Column of ``k_R`` in a row of true physical parameters (:data:`agvsmc.plant.PHYSICAL`).
PHYS_K_R = PHYSICAL.index("k_R")
PHYS_K_E = PHYSICAL.index("k_e")
#: Samples between two looks at the ``stop`` flag (a power of two).
STOP_EVERY = 4096


class LoopSpec(NamedTuple):
    """What is common to every vehicle of a run."""

    n: int  # samples after t = 0 (the run has n + 1)
    T: float  # sample period, s
    u_max: float  # supply limit, V (time at the limit in the metrics)
    has_position: bool  # a path (position metrics) or a setpoint
    decimate: int  # record every decimate-th sample
    load_kind: int  # LOAD_*
    load_amplitude: float  # N m per wheel (std for LOAD_RANDOM)
    load_frequency: float  # Hz (LOAD_SINE)
    voltage_noise: float  # std of additive noise on each applied voltage, V
    state_noise: tuple  # std of the noise on each measured state entry (7)
    noisy: bool  # whether anything is drawn at all
    sensors: object  # SensorSpec (exact: the controller sees the state)
    route_end: float  # when the path comes to rest for good, s (0: any stop)
    effects: object  # EffectsSpec: input delay, timer overruns
    current_max: float  # the motor drivers' current limit, A (inf: none)
    speed_max: float  # the motor drivers' wheel-speed limit, rad/s (inf: none)


class VehicleRun(NamedTuple):
    """How :func:`run_vehicle` ended."""

    status: int  # OK, CONTROL_NON_FINITE, STATE_NON_FINITE or INTERRUPTED
    k: int  # the last sample reached
    state: State  # the last finite state
    control: ControlOutput  # the last control output


#: Below this reference speed squared (m^2/s^2) the reference rests
#: (:data:`agvsmc.control.reference.REST_SPEED` squared).
_REST2 = 1e-24


def controller_step(design, memory, t, x, xd, yd, hd):
    """Placeholder for a controller's ``kernel_step``; :func:`loop_for` binds it."""
    raise NotImplementedError("the closed loop is built for a controller by loop_for()")


class Truth(NamedTuple):
    """What the sensors need of the true vehicle (SI units)."""

    k_R: float  # a load torque T acts as the voltage -k_R T
    r: float
    l: float
    S_v: float
    S_theta: float
    k_e: float  # back-EMF constant = torque constant (SI): the current is T / k_e
    k_T: float  # V s/(N m): the motor's electrical time constant is k_T / k_R
    J: float  # wheel moment of inertia, kg m^2 (wheel slip)
    M_t: float  # body and wheels' mass M + 2 m, kg (wheel slip)
    J_t: float  # yaw inertia with the wheels' masses J_z + m l^2 / 2, kg m^2 (wheel slip)

    @classmethod
    def of(cls, p) -> "Truth":
        """The record of a :class:`~agvsmc.plant.VehicleParams`.

        Parameters
        ----------
        p : VehicleParams

        Returns
        -------
        Truth
        """
        return cls(p.k_R, p.r, p.l, p.S_v, p.S_theta, p.k_e, p.k_T, p.J, p.M + 2.0 * p.m,
                   p.J_z + 0.5 * p.m * p.l * p.l)  # fmt: skip


@_jit.twin
def vehicle_coefficients(phys, T, node_tau, node_w):
    """The exact zero-order-hold discretisation of one true vehicle of a batch.

    Parameters
    ----------
    phys : array, shape (9,)
        Its true ``(r, l, J, M, m, J_z, k_T, k_R, k_e)`` (a row of :func:`run_chunk`'s
        ``phys``; :data:`agvsmc.plant.PHYSICAL`).
    T : float
        The hold, s.
    node_tau, node_w : array
        Quadrature nodes of the position over one hold: the nominal vehicle's
        (:func:`agvsmc.plant.quadrature_nodes`), the same for every vehicle of a batch.

    Returns
    -------
    phi_v, gam_v, phi_a, gam_a, nodes : ndarray
        As :func:`agvsmc.plant.discrete.plant_coefficients` returns them; the record is
        :func:`plant_record`.
    """
    coef = model_coefficients(
        phys[0], phys[1], phys[2], phys[3], phys[4], phys[5], phys[6], phys[7], phys[8]
    )
    return plant_coefficients(coef, T, node_tau, node_w)


@_jit.twin
def plant_record(T, phi_v, gam_v, phi_a, gam_a, nodes):
    """The :class:`~agvsmc.plant.DiscretePlant` of a vehicle's coefficient arrays.

    Parameters
    ----------
    T : float
        The hold, s.
    phi_v, gam_v, phi_a, gam_a : array
        What :func:`vehicle_coefficients` returns (or views of the same shapes).
    nodes : array or tuple
        Its nodes, or ``()`` where the loop is given them apart (:func:`run_vehicle`).

    Returns
    -------
    DiscretePlant
        The matrices as tuples of floats, ``nodes`` as given.
    """
    return DiscretePlant(
        T,
        matrix2(phi_v),
        (float(gam_v[0]), float(gam_v[1])),
        matrix3(phi_a),
        (float(gam_a[0]), float(gam_a[1]), float(gam_a[2])),
        nodes,
    )


def run_vehicle(
    spec,
    design,
    memory,
    plant,
    truth,
    x,
    ref,
    seed,
    series,
    acc,
    stop,
    estimator,
    work,
    pending,
    plant_first,
    plant_rest,
    floor,
    nodes,
    n_hold,
    n_first,
):
    """One vehicle over one run.

    Parameters
    ----------
    spec : LoopSpec
        Length, period, limit, recording, load and noise.
    design, memory
        The controller's design and initial memory.
    plant : DiscretePlant
        The true vehicle's exact discretisation for ``spec.T`` (its ``nodes`` are not
        read: ``nodes``).
    truth : Truth
        The true vehicle's ``k_R``, geometry and inertias.
    x : State
        Initial state.
    ref : array or list, shape (n + 1, 15)
        Reference derivatives at the samples, ``X_d .. X_d'''', Y_d .. Y_d''''``, and the
        heading channel (:data:`agvsmc.paths.REF_WIDTH` columns).
    seed : int
        Seed of this vehicle's noise and random load.
    series : array, shape (rows, len(SERIES))
        Every ``decimate``-th sample is written here if ``rows > 0``.
    acc : array or list, length N_ACC
        The metrics accumulator (reset here).
    stop : array of int64, shape (1,)
        Looked at every :data:`STOP_EVERY` samples: non-zero (set by another thread on
        Ctrl-C) ends the run with status ``INTERRUPTED``.
    estimator : EstimatorDesign
        The state estimator (not used with exact sensors).
    work : EstimatorMemory
        Its memory (:func:`agvsmc.sensing.estimator_kernel.estimator_memory`, or
        ``estimator_memory_lists`` in Python).
    pending : array, shape (slots + 1, 5)
        The pose fixes in flight (:func:`agvsmc.sensing.sensors.fix_slots`).
    plant_first, plant_rest : DiscretePlant
        With a fractional input delay ``f``: the true vehicle's discretisations for the
        two parts of the hold, ``f T`` and ``(1 - f) T`` (otherwise not used).
    floor : float
        With wheel slip: the floor's friction coefficient for this vehicle.
    nodes : array or tuple of tuples, shape (m, 8)
        The position quadrature's nodes of ``plant`` (the first ``n_hold`` rows), then,
        with a fractional delay, of ``plant_first`` (``n_first`` rows) and of
        ``plant_rest`` (the rest; without one only the hold's, ``n_first = 0``), rows as
        :attr:`~agvsmc.plant.DiscretePlant.nodes`: one array (the compiled loop counts
        the references to every array a record holds, atomically, each time it is read).
    n_hold, n_first : int
        Their rows.

    Returns
    -------
    VehicleRun
    """
    n = spec.n
    T = spec.T
    noise = spec.state_noise
    noisy = spec.noisy
    decimate = spec.decimate
    volt_noise = spec.voltage_noise
    load_kind = spec.load_kind
    load_amp = spec.load_amplitude
    omega_load = 2.0 * math.pi * spec.load_frequency
    sensors = spec.sensors
    exact = sensors.exact
    effects = spec.effects
    drive_effects = (
        effects.delay_whole > 0
        or effects.delay_fraction > 0.0
        or effects.friction
        or effects.shaping
        or effects.slip
        or spec.current_max != math.inf
        or spec.speed_max != math.inf
    )
    # the motor drivers' limits on the true drive (the controllers hold them too): the
    # current limit is this motor's torque k_e current_max
    limits = VoltageLimits(spec.u_max, truth.k_e * spec.current_max, spec.speed_max,
                           truth.k_R, truth.k_e, truth.r, 0.5 * truth.l)  # fmt: skip
    wheel = np.zeros(4)  # with slip: the wheels' speeds and angles (plant.slip)
    overrun = effects.overrun
    history = np.zeros((DELAY_SLOTS, 2))  # the commanded voltages (with a delay)
    skipped = 0
    n_slots = len(pending) - 1
    if not exact and sensors.timing:
        fix_queue_reset(pending, n_slots)
    k_R = truth.k_R
    theta0 = x.theta
    s_true = 0.0
    load_l = 0.0
    load_r = 0.0
    hold_l = 0.0  # the loads of the last hold, friction included (the current sensors)
    hold_r = 0.0
    u_l = 0.0
    u_r = 0.0
    if noisy:
        np.random.seed(seed)
    record = len(series) > 0
    out = ControlOutput(
        0.0,
        0.0,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
        math.nan,
    )
    # the reference's phase (route metrics): whether it has moved, its last velocity
    moved = False
    last_vx = 1.0
    last_vy = 0.0
    for k in range(n + 1):
        if k % STOP_EVERY == 0 and stop[0] != 0:
            return VehicleRun(INTERRUPTED, k, x, out)
        t = k * T
        row = ref[k]
        xd = (row[0], row[1], row[2], row[3], row[4])
        yd = (row[5], row[6], row[7], row[8], row[9])
        hd = (row[10], row[11], row[12], row[13], row[14])
        m = x
        skip = overrun > 0.0 and k > 0 and np.random.random_sample() < overrun
        if not exact:
            enc_s = s_true
            enc_theta0 = theta0
            if effects.slip:  # the encoders count the wheels, not the floor
                enc_s = 0.5 * truth.r * (wheel[2] + wheel[3])
                enc_theta0 = x.theta - truth.r * (wheel[3] - wheel[2]) / truth.l
            meas = measure(
                sensors,
                k,
                x,
                enc_theta0,
                enc_s,
                truth.r,
                truth.l,
                truth.S_v,
                truth.S_theta,
                hold_l,
                hold_r,
                pending,
                n_slots,
                not skip,
            )
            if k == 0:
                m = estimator_start(estimator, work, x.X, x.Y, x.theta, meas)
            elif skip:  # nobody reads this sample: a fix delivered now is lost
                m = estimator_coast(estimator, work, k, u_l, u_r)
                if meas.fix:
                    work.state[0].faults[F_DROPPED] += 1.0
            else:
                m = estimator_step(estimator, work, k, meas, u_l, u_r)
        elif noisy:  # draw only for the entries that have noise
            m = State(
                x.X + noise[0] * np.random.standard_normal() if noise[0] > 0.0 else x.X,
                x.Y + noise[1] * np.random.standard_normal() if noise[1] > 0.0 else x.Y,
                x.theta + noise[2] * np.random.standard_normal() if noise[2] > 0.0 else x.theta,
                x.v + noise[3] * np.random.standard_normal() if noise[3] > 0.0 else x.v,
                x.dv_dt + noise[4] * np.random.standard_normal() if noise[4] > 0.0 else x.dv_dt,
                x.omega + noise[5] * np.random.standard_normal() if noise[5] > 0.0 else x.omega,
                x.domega_dt + noise[6] * np.random.standard_normal()
                if noise[6] > 0.0
                else x.domega_dt,
            )
        # (computed even at a skipped sample, and then dropped: a branch around the
        # controller costs the common path 12 % of its speed)
        step_out, step_memory = controller_step(design, memory, t, m, xd, yd, hd)
        if skip:  # the last voltages stay on; the errors against this sample's reference
            skipped += 1
            out = _skipped_output(out, row, spec.has_position)
        else:
            out = step_out
            memory = step_memory
        if not (math.isfinite(out.u_left) and math.isfinite(out.u_right)):
            return VehicleRun(CONTROL_NON_FINITE, k, x, out)
        # tracking errors of the true vehicle
        e_x = x.X - out.x_d
        e_y = x.Y - out.y_d
        e_th = wrap_angle_scalar(x.theta - out.theta_d)
        e_v = x.v - out.v_d
        if k == 0:
            metrics_start(acc, 0.0, T, 0.5 * n * T, e_v, e_th, spec.u_max, spec.has_position)
        metrics_step(acc, t, e_x, e_y, e_th, e_v, out.s3, out.s4, out.u_left, out.u_right)
        if spec.has_position:
            # the true errors against the reference (a controller's own x_d may differ)
            e_p = math.hypot(x.X - row[0], x.Y - row[5])
            moving = row[1] * row[1] + row[6] * row[6] >= _REST2
            if moving:
                moved = True
                last_vx = row[1]
                last_vy = row[6]
            parked = moved and not moving and row[11] == 0.0 and row[12] == 0.0
            e_h = 0.0
            if parked:  # against the path's heading: given, or the last one it moved along
                theta_p = row[10] if row[10] == row[10] else math.atan2(last_vy, last_vx)
                e_h = wrap_angle_scalar(x.theta - theta_p)
            metrics_path(
                acc,
                t,
                moving,
                parked,
                parked and t >= spec.route_end,
                e_p,
                e_h,
                x.v,
                out.u_left,
                out.u_right,
            )
        if record and k % decimate == 0:
            rec = series[k // decimate]
            rec[0] = t
            rec[1] = x.X
            rec[2] = x.Y
            rec[3] = wrap_angle_scalar(x.theta)
            rec[4] = x.v
            rec[5] = x.omega
            rec[6] = out.x_d
            rec[7] = out.y_d
            rec[8] = wrap_angle_scalar(out.theta_d)
            rec[9] = out.v_d
            rec[10] = e_x
            rec[11] = e_y
            rec[12] = e_th
            rec[13] = e_v
            rec[14] = out.s3
            rec[15] = out.s4
            rec[16] = out.u_left
            rec[17] = out.u_right
            rec[18] = m.X
            rec[19] = m.Y
            rec[20] = wrap_angle_scalar(m.theta)
            rec[21] = m.v
            rec[22] = m.omega
        if k < n:
            u_l, u_r = out.u_left, out.u_right  # what the estimator is told next
            a_l, a_r = u_l, u_r
            e_l = 0.0
            e_r = 0.0
            if volt_noise > 0.0:
                e_l = volt_noise * np.random.standard_normal()
                e_r = volt_noise * np.random.standard_normal()
                a_l += e_l
                a_r += e_r
            if load_kind == LOAD_CONSTANT:
                load_l = load_amp
                load_r = load_amp
            elif load_kind == LOAD_SINE:
                load_l = load_amp * math.sin(omega_load * t)
                load_r = load_l
            elif load_kind == LOAD_RANDOM:
                load_l = load_amp * np.random.standard_normal()
                load_r = load_amp * np.random.standard_normal()
            hold_l = load_l  # the loads over this hold (with friction: _effects_hold)
            hold_r = load_r
            if drive_effects:  # a delay or friction: out of the common path
                new, ds, hold_l, hold_r, e_first, e_rest = _effects_hold(
                    effects,
                    history,
                    k,
                    u_l,
                    u_r,
                    e_l,
                    e_r,
                    load_l,
                    load_r,
                    plant,
                    plant_first,
                    plant_rest,
                    truth,
                    x,
                    T,
                    not exact,
                    limits,
                    wheel,
                    floor,
                    nodes,
                    n_hold,
                    n_first,
                )
                s_true += ds
                metrics_energy(acc, e_first)  # (in turn, as the two parts were run)
                metrics_energy(acc, e_rest)
            else:
                g_l = a_l - k_R * load_l
                g_r = a_r - k_R * load_r
                if not exact:
                    s_true += nodes_distance(nodes, 0, n_hold, x, g_l, g_r)
                new = nodes_step(plant, nodes, 0, n_hold, x, g_l, g_r)
                metrics_energy(acc, _hold_energy(truth, x, new, a_l, a_r, load_l, load_r, T))
            X, Y, th, v, dv, w, dw = new
            if not math.isfinite(X + Y + th + v + dv + w + dw):
                return VehicleRun(STATE_NON_FINITE, k + 1, x, out)
            x = new
    _fault_metrics(acc, work, exact, skipped)
    return VehicleRun(OK, n, x, out)


@_jit.inlined_twin
def _effects_hold(
    effects,
    history,
    k,
    u_left,
    u_right,
    noise_left,
    noise_right,
    load_left,
    load_right,
    plant,
    plant_first,
    plant_rest,
    truth,
    x,
    T,
    count,
    limits,
    wheel,
    floor,
    nodes,
    n_hold,
    n_first,
):
    """One hold with the plant effects on (:mod:`agvsmc.plant.effects`): the commands of
    sample ``k`` into the ``history``, the delayed voltages (split at the delay's fraction
    ``f``: ``f T`` on the older command), the drive's supply and PWM
    (:func:`~agvsmc.plant.effects.drive_voltages`, the supply's sag from the currents at
    the start of the hold), the friction as a load, the energy of each part.

    Returns
    -------
    new : State
        The state after the hold.
    distance : float
        The distance travelled (when ``count``; else 0).
    hold_left, hold_right : float
        The loads of the hold, friction included (the current sensors read them).
    energy_first, energy_rest : float
        The electrical energy of the hold's first part (0 without one) and of the rest, J.
    """
    f_l, f_r, a_l, a_r = u_left, u_right, u_left, u_right
    if effects.delay_whole > 0 or effects.delay_fraction > 0.0:
        history[k % DELAY_SLOTS, 0] = u_left
        history[k % DELAY_SLOTS, 1] = u_right
        f_l, f_r, a_l, a_r = delayed_voltages(
            history, k, effects.delay_whole, effects.delay_fraction
        )
    xw = x
    if effects.slip:  # the wheels' own speeds (the bearings, the drivers' limits)
        xw = State(x.X, x.Y, x.theta, 0.5 * truth.r * (wheel[0] + wheel[1]), x.dv_dt,
                   truth.r * (wheel[1] - wheel[0]) / truth.l, x.domega_dt)  # fmt: skip
    split = effects.delay_fraction > 0.0  # (without, the first part is the hold's)
    if limits.torque_max != math.inf or limits.speed_max != math.inf:
        a_l, a_r = limit_voltages(limits, a_l, a_r, xw)
        if split:
            f_l, f_r = limit_voltages(limits, f_l, f_r, xw)
    if effects.shaping:
        supply = effects.battery_voltage if effects.battery_voltage > 0.0 else limits.u_max
        if effects.battery_resistance > 0.0:
            q_sum = 0.5 * truth.S_v * x.dv_dt
            q_dif = 0.5 * truth.S_theta * x.domega_dt
            i_l = (q_sum - q_dif + load_left) / truth.k_e
            i_r = (q_sum + q_dif + load_right) / truth.k_e
            supply = supply_voltage(supply, effects.battery_resistance, a_l, a_r, i_l, i_r)
        a_l, a_r = drive_voltages(supply, effects.pwm_levels, a_l, a_r)
        if split:
            f_l, f_r = drive_voltages(supply, effects.pwm_levels, f_l, f_r)
    a_l += noise_left
    a_r += noise_right
    f_l += noise_left
    f_r += noise_right
    k_R = truth.k_R
    hold_l = load_left
    hold_r = load_right
    if effects.friction:
        fr_l, fr_r = friction_loads(
            effects, plant, k_R, truth.k_e, truth.r, truth.l, xw, a_l, a_r, load_left, load_right
        )
        hold_l += fr_l
        hold_r += fr_r
    if effects.slip:
        ds = 0.0
        e1 = 0.0
        start = x
        t_rest = T
        if effects.delay_fraction > 0.0:
            t_first = effects.delay_fraction * T
            start, ds, e1 = slip_hold(
                effects, truth, x, wheel, f_l - k_R * hold_l, f_r - k_R * hold_r, f_l, f_r,
                hold_l, hold_r, t_first, floor,
            )  # fmt: skip
            t_rest = T - t_first
        new, d2, e2 = slip_hold(
            effects, truth, start, wheel, a_l - k_R * hold_l, a_r - k_R * hold_r, a_l, a_r,
            hold_l, hold_r, t_rest, floor,
        )  # fmt: skip
        return new, ds + d2, hold_l, hold_r, e1, e2
    ds = 0.0
    e_first = 0.0
    start = x
    rest = plant
    lo = 0  # the rows of the (rest of the) hold's nodes
    rows = n_hold
    t_rest = T
    if effects.delay_fraction > 0.0:  # the first part of the hold, f T, on the old voltages
        t_first = effects.delay_fraction * T
        g_l = f_l - k_R * hold_l
        g_r = f_r - k_R * hold_r
        if count:
            ds += nodes_distance(nodes, n_hold, n_first, x, g_l, g_r)
        start = nodes_step(plant_first, nodes, n_hold, n_first, x, g_l, g_r)
        e_first = _hold_energy(truth, x, start, f_l, f_r, hold_l, hold_r, t_first)
        rest = plant_rest
        lo = n_hold + n_first
        rows = len(nodes) - lo
        t_rest = T - t_first
    g_l = a_l - k_R * hold_l
    g_r = a_r - k_R * hold_r
    if count:
        ds += nodes_distance(nodes, lo, rows, start, g_l, g_r)
    new = nodes_step(rest, nodes, lo, rows, start, g_l, g_r)
    e_rest = _hold_energy(truth, start, new, a_l, a_r, hold_l, hold_r, t_rest)
    return new, ds, hold_l, hold_r, e_first, e_rest


@_jit.inlined_twin
def _hold_energy(truth, x, new, u_left, u_right, load_left, load_right, dt) -> float:
    """The electrical energy (J) of a hold of ``dt`` from ``x`` to ``new``, exactly: the
    motor torques drive the vehicle (``T_L + T_R = S_v dv/dt``, ``T_R - T_L = S_theta
    domega/dt``) and carry the load, ``i = T / k_e``, so ``int i dt`` follows from the
    change of ``v`` and ``omega``."""
    q_sum = truth.S_v * (new.v - x.v)
    q_dif = truth.S_theta * (new.omega - x.omega)
    return (
        u_left * (0.5 * (q_sum - q_dif) + dt * load_left)
        + u_right * (0.5 * (q_sum + q_dif) + dt * load_right)
    ) / truth.k_e


@_jit.twin
def _skipped_output(out, row, has_position: bool):
    """A skipped sample's output: the last voltages, the reference of this sample (its
    position, speed and, where it moves or gives one, heading) for the errors."""
    if not has_position:
        return out
    vx = row[1]
    vy = row[6]
    theta_d = out.theta_d
    if row[10] == row[10]:
        theta_d = row[10]
    elif vx * vx + vy * vy >= _REST2:
        theta_d = math.atan2(vy, vx)
    return ControlOutput(
        out.u_left,
        out.u_right,
        row[0],
        row[5],
        theta_d,
        math.hypot(vx, vy),
        out.e_x,
        out.e_y,
        out.e_theta,
        out.e_v,
        out.s3,
        out.s4,
    )


@_jit.twin
def _fault_metrics(acc, work, exact: bool, skipped: int) -> None:
    """The run's timing faults into the metrics: samples skipped, pose fixes dropped."""
    acc[A_SKIPPED] = float(skipped)
    if not exact:
        acc[A_DROPPED] = work.state[0].faults[F_DROPPED]


def run_chunk(
    lo,
    hi,
    spec,
    design,
    memory,
    ref,
    x0,
    phys,
    seeds,
    node_tau,
    node_w,
    series,
    metrics,
    final,
    status,
    stop,
    estimator,
    pending_slots,
    split_tau,
    split_w,
    rest_tau,
    rest_w,
    floors,
):
    """Vehicles ``lo .. hi-1`` of a batch (each with its own plant, pose and seed).

    Parameters
    ----------
    lo, hi : int
        The block of vehicles.
    spec, design, memory, ref
        As for :func:`run_vehicle` (``memory``: the controller's initial memory).
    x0 : array, shape (N, 3)
        Initial poses; every vehicle starts at rest.
    phys : array, shape (N, 9)
        True ``(r, l, J, M, m, J_z, k_T, k_R, k_e)`` of each vehicle.
    seeds : array of int64, shape (N,)
        Per-vehicle seeds.
    node_tau, node_w : array
        Quadrature nodes of the position over one hold
        (:func:`agvsmc.plant.quadrature_nodes`).
    series : array, shape (n_recorded, rows, len(SERIES))
        Recorded series of the vehicles ``0 .. n_recorded-1``.
    metrics : array, shape (N, len(METRIC_NAMES))
        Output: the metrics (NaN for a vehicle whose run diverged).
    final : array, shape (N, 7)
        Output: the final (or last finite) state.
    status : array of int64, shape (N,)
        Output: :attr:`VehicleRun.status`.
    stop : array of int64, shape (1,)
        Set to non-zero by another thread to stop (Ctrl-C): the vehicle running ends
        within :data:`STOP_EVERY` samples (status ``INTERRUPTED``), no other starts (their
        outputs are left as they were).
    estimator : EstimatorDesign
        The state estimator (the same for every vehicle: it is designed on the nominal
        one).
    pending_slots : int
        Size of the ring of pose fixes in flight.
    split_tau, split_w, rest_tau, rest_w : array
        With a fractional input delay ``f``: the quadrature nodes of the two parts of
        the hold, ``f T`` and ``(1 - f) T`` (otherwise not used).
    floors : array, shape (N,)
        With wheel slip: each vehicle's floor friction coefficient
        (:func:`agvsmc.plant.slip.vehicle_floors`).
    """
    acc = np.zeros(N_ACC)
    work = estimator_memory(estimator.slots)  # (Python: lists, loop_for)
    pending = np.zeros((pending_slots + 1, 5))
    nothing = np.zeros((0, series.shape[2]))
    T = spec.T
    for i in range(lo, hi):
        if stop[0] != 0:
            return
        # the records without their nodes, which go to run_vehicle in one array
        phi_v, gam_v, phi_a, gam_a, nodes = vehicle_coefficients(phys[i], T, node_tau, node_w)
        plant = plant_record(T, phi_v, gam_v, phi_a, gam_a, ())
        first = plant
        rest = plant
        n_first = 0
        f = spec.effects.delay_fraction
        if f > 0.0:
            p_v, g_v, p_a, g_a, nd1 = vehicle_coefficients(phys[i], f * T, split_tau, split_w)
            first = plant_record(f * T, p_v, g_v, p_a, g_a, ())
            p_v, g_v, p_a, g_a, nd2 = vehicle_coefficients(phys[i], T - f * T, rest_tau, rest_w)
            rest = plant_record(T - f * T, p_v, g_v, p_a, g_a, ())
            n_first = len(nd1)
            nodes = np.concatenate((nodes, nd1, nd2))
        x = State(x0[i, 0], x0[i, 1], x0[i, 2], 0.0, 0.0, 0.0, 0.0)
        rec = series[i] if i < series.shape[0] else nothing
        truth = Truth(
            phys[i, PHYS_K_R],
            phys[i, 0],
            phys[i, 1],
            speed_inertia(phys[i, 0], phys[i, 2], phys[i, 3], phys[i, 4]),
            attitude_inertia(phys[i, 0], phys[i, 1], phys[i, 2], phys[i, 4], phys[i, 5]),
            phys[i, PHYS_K_E],
            phys[i, 6],
            phys[i, 2],
            phys[i, 3] + 2.0 * phys[i, 4],
            phys[i, 5] + 0.5 * phys[i, 4] * phys[i, 1] * phys[i, 1],
        )
        res = run_vehicle(
            spec,
            design,
            memory,
            plant,
            truth,
            x,
            ref,
            seeds[i],
            rec,
            acc,
            stop,
            estimator,
            work,
            pending,
            first,
            rest,
            floors[i],
            nodes,
            len(node_tau),
            n_first,
        )
        if res.status == INTERRUPTED:
            status[i] = INTERRUPTED
            return
        if res.status == OK:
            values = metrics_result(acc)
            for j in range(metrics.shape[1]):
                metrics[i, j] = values[j]
        else:
            for j in range(metrics.shape[1]):
                metrics[i, j] = math.nan
        s = res.state
        final[i, 0] = s.X
        final[i, 1] = s.Y
        final[i, 2] = s.theta
        final[i, 3] = s.v
        final[i, 4] = s.dv_dt
        final[i, 5] = s.omega
        final[i, 6] = s.domega_dt
        status[i] = res.status


def _safe_python_step(kernel):
    """The Python kernel step with numba's floating-point semantics: an overflow or a
    division by zero gives non-finite voltages (which the loop reports), not an exception."""

    def step(design, memory, t, x, xd, yd, hd):
        try:
            return kernel(design, memory, t, x, xd, yd, hd)
        except (OverflowError, ZeroDivisionError):
            nan = math.nan
            return ControlOutput(nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan), memory

    step.__name__ = kernel.__name__
    return step


_PYTHON_STEPS: dict = {}


def python_step(kernel):
    """The (memoised) Python kernel step with numba's floating-point semantics: an
    overflow or a division by zero gives non-finite voltages (which the loop reports), not
    an exception.

    Parameters
    ----------
    kernel : callable
        A controller's ``kernel_step``.

    Returns
    -------
    callable
    """
    step = _PYTHON_STEPS.get(kernel)
    if step is None:
        step = _PYTHON_STEPS[kernel] = _safe_python_step(kernel)
    return step


def loop_for(controller_cls: type[Controller], *, compiled: bool, kernel=None):
    """:func:`run_vehicle` and :func:`run_chunk` for a controller class.

    Parameters
    ----------
    controller_cls : type
        A :class:`~agvsmc.control.Controller` subclass (its ``kernel_step`` is bound).
    compiled : bool
        numba-compiled (cached on disk) or plain Python.
    kernel : callable, optional
        The kernel step to bind (default the class's ``kernel_step``; an instance's own,
        ``ctrl.kernel_step``, where its design chooses one: the SMC with a known delay).

    Returns
    -------
    types.SimpleNamespace
        ``run_vehicle`` and ``run_chunk``.
    """
    if kernel is None:
        kernel = controller_cls.kernel_step
    step = kernel if compiled else python_step(kernel)
    tag = _jit.kernel_tag(controller_cls.__name__, kernel) if compiled else "python"
    # the estimator's memory: numpy records compiled, Python lists (fastest there) in Python
    memory = estimator_memory if compiled else estimator_memory_lists
    return _jit.bound(
        (run_vehicle, run_chunk),
        {"controller_step": step, "estimator_memory": memory},
        tag=tag,
        compiled=compiled,
    )
