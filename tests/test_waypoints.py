"""Waypoint routes (agvsmc.paths.waypoints, docs/paths.md): exact derivatives, C^4 at every
knot, the limits, the corners, the CSV format and its errors, and arriving at rest."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from agvsmc import Trajectory, WaypointPath, make_trajectory, run_batch, simulate
from agvsmc.paths import ROUTES, WaypointError, from_waypoints, read_waypoints, route_from_csv
from agvsmc.paths.waypoints import MAX_WAYPOINTS

DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture(scope="module", params=[*ROUTES, "csv", "dock-csv"])
def route(request):
    if request.param == "csv":
        return route_from_csv(DATA / "route.csv")
    if request.param == "dock-csv":  # a stop with a dwell and a turn, a reverse leg
        return route_from_csv(DATA / "dock.csv")
    return make_trajectory(request.param)


def _knots(r: WaypointPath) -> np.ndarray:
    return np.append(r._tt, r.end_time)


def test_each_derivative_is_the_time_derivative_of_the_one_before(route):
    """Central differences (h = 1e-4 s, error O(h^2) of the next derivative) at 400 times
    inside the phases, corners included."""
    rng = np.random.default_rng(1)
    knots = _knots(route)
    j = rng.integers(0, len(knots) - 1, 400)
    t = knots[j] + rng.uniform(0.05, 0.95, 400) * (knots[j + 1] - knots[j])
    h = 1e-4
    d = route.evaluate(t)
    dp, dm = route.evaluate(t + h), route.evaluate(t - h)
    numeric = (dp - dm) / (2 * h)
    for order in range(4):
        scale = max(1.0, np.max(np.abs(d[:, order + 1])))
        np.testing.assert_allclose(
            numeric[:, order],
            d[:, order + 1],
            rtol=0,
            atol=2e-5 * scale,
            err_msg=f"order {order + 1}",
        )


def test_every_derivative_is_continuous_at_every_knot(route):
    """C^4 in time: each of the five values jumps by no more than the next derivative
    allows over +-1e-7 s (the 4th: its own slope, bounded by j_max-like terms)."""
    knots = _knots(route)[1:-1]
    eps = 1e-7
    left, right = route.evaluate(knots - eps), route.evaluate(knots + eps)
    scale = np.max(np.abs(route.evaluate(np.linspace(0, route.end_time, 4001))), axis=2)
    jump = np.max(np.abs(right - left), axis=2)
    assert np.all(jump <= 1e-4 * np.maximum(scale, 1.0)), jump


def test_the_limits_hold_and_the_route_starts_and_ends_at_rest(route):
    t = np.linspace(0.0, route.end_time, 50_001)
    d = route.evaluate(t)
    speed, acc, jerk = (np.hypot(d[0, k], d[1, k]) for k in (1, 2, 3))
    assert speed.max() <= route.v_max * (1 + 1e-12)
    assert acc.max() <= route.a_max * (1 + 1e-9)
    assert jerk.max() <= route.j_max * (1 + 1e-9)
    assert speed.max() > 0.5 * route.v_max  # and it is not crawling
    for tk, (x, y) in ((0.0, route.points[0]), (route.end_time, route.points[-1])):
        (X, *dX), (Y, *dY) = route.derivatives(tk)
        assert (X, Y) == pytest.approx((x, y), abs=1e-12)
        assert max(map(abs, dX + dY)) <= 1e-12
    # after the end it rests at the last waypoint
    assert route.derivatives(route.end_time + 5.0) == (
        (route.points[-1][0], 0.0, 0.0, 0.0, 0.0),
        (route.points[-1][1], 0.0, 0.0, 0.0, 0.0),
    )


def test_the_path_passes_within_the_tolerance_of_each_corner(route):
    """Sampled every 2 mm or less of path: the sampled gap overstates the true one by
    less than 1e-5 m (half a step squared times the curvature, below 7 1/m)."""
    d = route.evaluate(np.linspace(0.0, route.end_time, 60_001))
    for p in route.points[1:-1]:
        gap = np.min(np.hypot(d[0, 0] - p[0], d[1, 0] - p[1]))
        assert gap <= route.corner_tolerance + 1e-5


def test_the_l_turn_uses_its_whole_tolerance_and_its_blend_is_symmetric():
    r = make_trajectory("l-turn")
    d = r.evaluate(np.linspace(0.0, r.end_time, 100_001))
    gap = np.hypot(d[0, 0] - 10.0, d[1, 0])
    assert np.min(gap) == pytest.approx(0.1, rel=1e-4)
    # the blend leaves the first straight at (10 - a, 0) and meets the second at (10, a)
    i = np.flatnonzero(r._pturn != 0.0)[0]
    a = 10.0 - r._px[i]
    end = r._ps[i] + r._pl[i]
    j = np.searchsorted(r._ps, end)
    assert r._py[i] == 0.0 and (r._px[j], r._py[j]) == pytest.approx((10.0, a), abs=1e-12)


def test_scalar_and_vector_paths_are_the_same_numbers(route):
    t = np.linspace(-1.0, route.end_time + 1.0, 997)
    d = route.evaluate(t)
    for k in range(0, len(t), 37):
        assert route.derivatives(t[k]) == (tuple(d[0, :, k]), tuple(d[1, :, k]))


def test_a_route_pickles_and_follows_the_reference_protocol(route):
    from agvsmc import Reference

    again = pickle.loads(pickle.dumps(route))
    assert again.derivatives(3.3) == route.derivatives(3.3)
    assert isinstance(route, Reference)
    assert route.describe()["waypoints"] == route.points.tolist()


def test_the_end_pose_is_the_last_waypoint_with_the_last_segment_heading():
    r = make_trajectory("l-turn")
    assert r.end_pose == (10.0, 8.0, math.pi / 2)
    assert Trajectory.from_waypoints([(0, 0), (-3, 0)]).end_pose == (-3.0, 0.0, math.pi)


def test_per_segment_speed_limits():
    r = route_from_csv(DATA / "route.csv", v_max=1.0)
    assert r.segment_v_max == (1.0, 0.6, 1.0)
    d = r.evaluate(np.linspace(0.0, r.end_time, 100_001))
    speed = np.hypot(d[0, 1], d[1, 1])
    on_second = (np.abs(d[0, 0] - 6.0) < 1e-9) & (d[1, 0] > 0.5) & (d[1, 0] < 2.5)
    assert on_second.any() and speed[on_second].max() <= 0.6 * (1 + 1e-12)
    assert speed.max() > 0.9


def test_a_thousand_waypoints_build():
    rng = np.random.default_rng(0)
    heading = np.cumsum(rng.uniform(-1.5, 1.5, 1000))
    steps = rng.uniform(1.0, 5.0, 1000)[:, None] * np.c_[np.cos(heading), np.sin(heading)]
    r = from_waypoints(np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]))
    assert len(r.points) == 1001 and r.end_time > r.length / r.v_max


# --- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "points,kwargs,message",
    [
        ([(0, 0)], {}, "waypoints: a route needs at least 2 waypoints, got 1"),
        ([(0, 0), (1, 0), (1, 0)], {}, "waypoints: waypoint 3 repeats waypoint 2 (1, 0)"),
        ([(0, 0), (math.nan, 1)], {}, "waypoints: waypoint 2 is not finite: (nan, 1)"),
        (
            [(0, 0), (1, 0), (0, 0.01)],
            {},
            "waypoints: the corner at waypoint 2 turns 179.4 degrees, more than 170: a symmetric "
            "corner blend cannot round it (split the turn with a waypoint in between, or stop "
            "there with a dwell to turn on the spot)",
        ),
        ([(0, 0), (1, 0)], {"a_max": 0}, "a_max must be positive and finite, got 0"),
        ([(0, 0), (1, 0)], {"v_max": 1e-300}, "v_max must be in [0.001, 100], got 1e-300"),
        ([(0, 0), (1, 0)], {"v_max": 1e100}, "v_max must be in [0.001, 100], got 1e+100"),
        (
            [(0, 0), (1, 0)],
            {"corner_tolerance": 1e-300},
            "corner_tolerance must be in [1e-06, 1000], got 1e-300",
        ),
        ([(0, 0), (2e7, 0)], {}, "waypoints: waypoint 2 is beyond 1e+07 m: (2e+07, 0)"),
        ([(0, 0), (1, 0)], {"j_max": math.inf}, "j_max must be positive and finite, got inf"),
        ([(0, 0), (1, 0)], {"v_max": "fast"}, "v_max must be a number, got 'fast'"),
        (
            [(0, 0), (1, 0), (2, 1)],
            {"v_max": [1.0]},
            "waypoints: v_max needs one value per segment (2), got 1",
        ),
        (
            [(0, 0, 0), (1, 0, 0)],
            {},
            "waypoints: waypoints must be pairs of numbers (x, y), got shape (2, 3)",
        ),
    ],
)
def test_bad_routes_are_named(points, kwargs, message):
    with pytest.raises(WaypointError) as exc:
        from_waypoints(points, **kwargs)
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "text,message",
    [
        ("x,z\n0,0\n1,1\n", "line 1: missing column 'y' (the header must name x and y)"),
        ("x,y\n0,0\n1,abc\n", "line 3, column y: not a number: 'abc'"),
        ("x,y\n0,0\n1,inf\n", "line 3, column y: must be finite, got 'inf'"),
        ("x,y\n0,0\n\u0661,1\n", "line 3, column x: not a number: '\u0661'"),
        (
            "x,y,v_max\n0,0,-1\n1,1,\n",
            "line 2, column v_max: must be positive and finite, got '-1'",
        ),
        ("x,y\n0,0\n", "a route needs at least 2 waypoints, got 1"),
        ("x,y\n0,0\n1,1\n1,1\n", "line 4: repeats the waypoint before it (1, 1)"),
        ("", "empty (a header x,y and at least 2 waypoints)"),
        ("x,x,y\n0,0,0\n1,1,1\n", "line 1: column 'x' appears twice"),
        ("x,y\n0,0\n5,0,7\n", "line 3: 3 fields, the header has 2"),
        ("x,y\n-1e308,0\n1e308,0\n", "line 2, column x: beyond 1e+07 m, got '-1e308'"),
        (
            "x,y,v_max\n0,0,1e-300\n5,0,\n",
            "line 2, column v_max: must be in [0.001, 100], got '1e-300'",
        ),
    ],
)
def test_bad_csv_files_name_the_file_line_and_column(tmp_path, text, message):
    f = tmp_path / "route.csv"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(WaypointError) as exc:
        read_waypoints(f)
    assert str(exc.value) == f"{f}: {message}"


def test_too_many_rows_are_refused_without_reading_on(tmp_path):
    f = tmp_path / "big.csv"
    f.write_text("x,y\n" + "".join(f"{i},0\n" for i in range(MAX_WAYPOINTS + 5)))
    with pytest.raises(WaypointError) as exc:
        read_waypoints(f)
    assert str(exc.value) == f"{f}: more than {MAX_WAYPOINTS} waypoints"


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(WaypointError) as exc:
        read_waypoints(tmp_path / "nope.csv")
    assert str(exc.value).startswith(f"{tmp_path / 'nope.csv'}: cannot read (")


def test_limits_belong_to_routes_only():
    from agvsmc import ParameterError

    with pytest.raises(ParameterError) as exc:
        make_trajectory("sine", v_max=2.0)
    assert str(exc.value) == "trajectory sine: v_max apply to waypoint routes only"
    assert make_trajectory("l-turn", v_max=0.5).v_max == 0.5


# --- in the loop: arriving and stopping --------------------------------------------------------


@pytest.mark.parametrize("name", ["l-turn", "lane-change", "csv"])
@pytest.mark.parametrize("rate", [1000.0, 100.0])
def test_the_vehicle_stops_at_the_goal(name, rate):
    """Nominal vehicle, default (discrete) design, from rest at the start: final error
    <= 5 mm, heading within 2 degrees of the last segment, speed below 1 mm/s from 1 s after
    the reference stops, heading within 10 degrees of the last segment's from the end of
    the last corner on, never at the voltage limit; while moving, the error after the
    first 2 s is <= 2e-3 m at 1 kHz."""
    r = route_from_csv(DATA / "route.csv") if name == "csv" else make_trajectory(name)
    res = simulate(r, duration=r.end_time + 5.0, rate_hz=rate)
    X, Y, goal_heading = r.end_pose
    t, x, y, th, v = (np.asarray(getattr(res, k)) for k in ("t", "x", "y", "theta", "v"))
    assert math.hypot(x[-1] - X, y[-1] - Y) <= 5e-3
    off = np.degrees(np.abs(np.remainder(th - goal_heading + np.pi, 2 * np.pi) - np.pi))
    assert off[-1] <= 2.0
    assert np.max(np.abs(v[t >= r.end_time + 1.0])) < 1e-3
    s_last = r._ps[-1]  # the last piece is the last straight
    ref = r.evaluate(t)
    # distance travelled along the reference (it never backs up): the times on the last
    # straight, and from then on
    along = np.cumsum(np.r_[0.0, np.hypot(np.diff(ref[0, 0]), np.diff(ref[1, 0]))])
    assert r._pturn[-1] == 0.0 and 0.0 < s_last < r.length
    assert np.max(off[along >= s_last]) <= 10.0
    m = res.metrics
    assert m["saturation_time_left"] == m["saturation_time_right"] == 0.0
    if rate == 1000.0:
        moving = (t >= 2.0) & (t <= r.end_time)
        assert np.max(np.hypot(res.e_x, res.e_y)[moving]) <= 2e-3


def test_batch_equals_the_single_run_on_a_route():
    r = make_trajectory("lane-change")
    one = simulate(r, duration=10.0)
    batch = run_batch(r, np.zeros((1, 3)), duration=10.0)
    for key, value in one.metrics.items():
        if value is not None:
            assert batch.metrics[key][0] == pytest.approx(value, rel=1e-12, abs=1e-300), key


# --- the command line ---------------------------------------------------------------------------


def test_cli_runs_a_csv_route_with_its_limits(cli, tmp_path):
    import json

    out = tmp_path / "o"
    code, stdout, err = cli(
        "simulate",
        "--waypoints",
        DATA / "route.csv",
        "--v-max",
        "0.8",
        "--rate",
        "100",
        "--duration",
        "30",
        "--out",
        out,
        "--json",
    )
    assert (code, err) == (0, "")
    summary = json.loads((out / "summary.json").read_text())
    ref = summary["config"]["reference"]
    assert ref["name"] == "route" and ref["waypoints"][1] == [6.0, 0.0]
    assert ref["v_max"] == [0.8, 0.6, 0.8]
    expected = simulate(
        route_from_csv(DATA / "route.csv", v_max=0.8), rate_hz=100.0, duration=30.0
    ).metrics
    assert summary["metrics"]["position_error_final"] == pytest.approx(
        expected["position_error_final"], rel=1e-12
    )


def test_a_long_route_is_recorded_whole_and_reruns_without_its_file(cli, tmp_path):
    # docs/paths.md, "Cost of a long route": summary.json holds the route itself (about
    # 72 bytes a waypoint), so that --config summary.json reruns it when the CSV is gone
    import json

    n = 2000
    x = np.arange(n) * 0.5
    csv = tmp_path / "long.csv"
    csv.write_text("x,y\n" + "".join(f"{a:.6f},{3 * np.sin(0.05 * a):.6f}\n" for a in x))
    code, _, _ = cli(
        "simulate",
        "--waypoints",
        csv,
        "--duration",
        "2",
        "--rate",
        "100",
        "--out",
        tmp_path / "a",
        "--quiet",
    )
    assert code == 0
    text = (tmp_path / "a" / "summary.json").read_text()
    empty = len(json.dumps({**json.loads(text), "config": {}}, indent=2))
    assert len(json.loads(text)["config"]["reference"]["waypoints"]) == n
    assert len(text) - empty < 80 * n
    csv.unlink()
    code, _, _ = cli(
        "simulate", "--config", tmp_path / "a" / "summary.json", "--out", tmp_path / "b", "--quiet"
    )
    assert code == 0
    again = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert again["metrics"] == json.loads(text)["metrics"]


@pytest.mark.parametrize(
    "argv,message",
    [
        (
            ["--trajectory", "sine", "--v-max", "2"],
            "--v-max: for waypoint routes only (--waypoints or a route name)",
        ),
        (["--waypoints", "{bad}"], "{bad}: line 3, column y: not a number: 'zz'"),
        (
            ["--trajectory", "l-turn", "--corner-tolerance", "-1"],
            "corner_tolerance must be positive and finite, got -1",
        ),
        (["--waypoints", "{bad}", "--y", "t"], "--y goes with --x, not with --waypoints"),
    ],
)
def test_cli_bad_routes(cli, tmp_path, argv, message):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,0\n1,zz\n")
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    code, out, err = cli("simulate", *argv, "--out", tmp_path / "o")
    assert (code, out) == (2, "")
    assert err == f"agvsmc: error: {message.replace('{bad}', str(bad))}\n"
    assert not (tmp_path / "o").exists()


# --- what the command line says after a run ------------------------------------------------------


def test_cli_prints_a_short_summary_and_nothing_with_quiet(cli, tmp_path):
    code, out, err = cli(
        "simulate",
        "--trajectory",
        "l-turn",
        "--rate",
        "100",
        "--duration",
        "30",
        "--out",
        tmp_path / "a",
    )
    m = simulate(make_trajectory("l-turn"), rate_hz=100.0, duration=30.0).metrics
    assert (code, err) == (0, "")
    deg = 180 / math.pi
    assert out.splitlines() == [
        f"route end    {make_trajectory('l-turn').end_time:.6g} s (the run: 30 s)",
        f"late error   {m['position_error_late_max']:.3g} m",
        f"final error  {m['position_error_final']:.3g} m",
        f"peak voltage {m['peak_voltage']:.3g} V",
        "at the limit 0 s",
        f"moving error {m['moving_error_max']:.3g} m",
        f"heading goal {m['final_heading_error'] * deg:.3g} deg",
        "settled in   0 s (5 mm, 2 deg)",
        f"parked pos   {m['parked_position_max']:.3g} m",
        f"parked head  {m['parked_heading_max'] * deg:.3g} deg",
        f"parked volt  {m['parked_peak_voltage']:.3g} V",
        "parked limit 0 s",
        f"parked speed {m['parked_speed_max']:.3g} m/s",
    ]
    code, out, err = cli(
        "simulate",
        "--trajectory",
        "l-turn",
        "--rate",
        "100",
        "--duration",
        "30",
        "--out",
        tmp_path / "b",
        "--quiet",
    )
    assert (code, out, err) == (0, "", "")


def test_cli_warns_and_strict_fails(cli, tmp_path):
    """x = sin(t), y = 0 reverses at t = pi/2, 3 pi/2: a singularity of Eq 15; the vehicle
    cannot follow it at the limit (warnings computed from the run itself)."""
    from agvsmc.paths import singular_times

    argv = ["simulate", "--x", "sin(t)", "--y", "0", "--duration", "5", "--out"]
    code, out, err = cli(*argv, tmp_path / "a")
    run = simulate(Trajectory.from_expressions("sin(t)", "0"), duration=5.0)
    times = singular_times(Trajectory.from_expressions("sin(t)", "0"), np.arange(5001) * 1e-3)
    assert times[0] == pytest.approx(math.pi / 2, abs=1e-3) and len(times) == 2
    singular = (
        f"the reference is near a singularity of Eq 15 at 2 samples (first at t = "
        f"{times[0]:g} s): it reverses, or turns faster than 10 rad/s"
    )
    assert singular in run.warnings()  # the Python result says it too, not only the CLI
    assert len(run.warnings()) > 1  # (the vehicle cannot follow the reversal either)
    expected = [f"agvsmc: warning: {w}" for w in run.warnings()]
    assert code == 0 and err.splitlines() == expected
    code, _, err2 = cli(*argv, tmp_path / "b", "--strict")
    assert (code, err2) == (1, err) and (tmp_path / "b" / "summary.json").exists()


def test_no_singularity_on_the_built_in_paths_and_routes():
    from agvsmc.paths import TRAJECTORIES, singular_times

    for name in [*TRAJECTORIES, *ROUTES]:
        r = make_trajectory(name)
        t = np.arange(int(1000 * (getattr(r, "end_time", 20.0) + 2.0))) * 1e-3
        assert singular_times(r, t).size == 0, name


def test_warnings_name_saturation_and_lost_tracking():
    from agvsmc import Disturbance, VehicleParams

    # the fixed +-20 % vehicle of test_robust with a 0.1 N m load, under the plain design
    plant = VehicleParams(
        r=0.12, l=0.64, J=0.006, M=16.0, m=1.2, J_z=7.68, k_T=0.0016, k_R=2.4, k_e=0.4
    )
    run = simulate(
        make_trajectory("sine"),
        plant=plant,
        disturbance=Disturbance("constant", 0.1),
        controller="discrete-nominal",
    )
    m = run.metrics
    sat = max(m["saturation_time_left"], m["saturation_time_right"])
    assert sat > 1.0 and m["position_error_late_max"] > 0.1
    assert run.warnings() == [
        f"the voltage was at the limit for {sat:.3g} s ({100 * sat / 20.0:.0f} % of the run)",
        f"tracking was lost: late error {m['position_error_late_max']:.3g} m (above 0.1 m)",
    ]
    assert simulate(make_trajectory("sine")).warnings() == []


def test_figures_state_the_scenario():
    from agvsmc import Disturbance, Noise
    from agvsmc.report.plots import scenario

    run = simulate(
        make_trajectory("l-turn"),
        rate_hz=100.0,
        duration=1.0,
        disturbance=Disturbance("sine", 0.05, 2.0),
        noise=Noise(voltage=0.05),
        x0=(0.0, 0.1, 0.0),
    )
    text = (
        "l-turn, discrete, improved law, 100 Hz, sine load 0.05 N m at 2 Hz, "
        "noise voltage 0.05 V, from (0, 0.1, 0)"
    )
    assert scenario(run.config) == text
    assert run.plot()._suptitle.get_text() == text
    assert scenario(simulate(make_trajectory("sine"), duration=0.1).config) == (
        "sine, discrete, improved law, 1000 Hz"
    )


def test_a_corner_that_cannot_be_rounded_is_named_by_its_line(tmp_path):
    f = tmp_path / "hairpin.csv"
    f.write_text("x,y\n# start\n0,0\n5,0\n\n0,0.05\n")
    with pytest.raises(WaypointError) as exc:
        route_from_csv(f)
    assert str(exc.value) == (
        f"{f}: line 4: the corner at waypoint 2 turns 179.4 degrees, "
        f"more than 170: a symmetric corner blend cannot round it "
        f"(split the turn with a waypoint in between, or stop there "
        f"with a dwell to turn on the spot)"
    )


def test_a_byte_order_mark_is_fine_and_a_device_is_refused(tmp_path):
    f = tmp_path / "excel.csv"
    f.write_bytes("\ufeffx,y\r\n0,0\r\n3,4\r\n".encode("utf-8"))
    assert read_waypoints(f)[0].tolist() == [[0.0, 0.0], [3.0, 4.0]]
    with pytest.raises(WaypointError) as exc:
        read_waypoints("/dev/zero")
    assert str(exc.value) == "'/dev/zero': not a regular file"


# ------------------------------------------ stops, dwells, reverse and turns on the spot


def test_the_heading_channel_is_the_vehicle_heading_and_its_rates(route):
    """Moving: the velocity's direction (plus pi backwards); each rate the central
    difference of the value before (h = 1e-4 s at 400 times inside the phases, the turns
    on the spot included); no jump anywhere (at the stops and turns too)."""
    t = np.linspace(0.0, route.end_time, 40_001)
    h = route.evaluate_heading(t)
    d = route.evaluate(t)
    moving = np.hypot(d[0, 1], d[1, 1]) > 1e-6
    tangent = np.arctan2(d[1, 1], d[0, 1]) + np.where(h[4] < 0, np.pi, 0.0)
    assert np.max(np.abs(np.angle(np.exp(1j * (tangent - h[0])))[moving])) < 1e-9
    assert set(np.unique(h[4])) <= {1.0, -1.0}
    assert np.max(np.abs(np.diff(np.unwrap(h[0])))) < 0.01  # no jump: 10 mrad a step at most
    rng = np.random.default_rng(2)
    knots = _knots(route)
    j = rng.integers(0, len(knots) - 1, 400)
    tk = knots[j] + rng.uniform(0.05, 0.95, 400) * (knots[j + 1] - knots[j])
    step = 1e-4
    plus, minus, mid = (route.evaluate_heading(tk + x) for x in (step, -step, 0.0))
    for k in range(1, 4):
        a, b = plus[k - 1], minus[k - 1]
        if k == 1:  # the heading itself: across the wrap
            a, b = np.angle(np.exp(1j * (a - b))), 0.0
        numeric = (a - b) / (2 * step)
        scale = max(1.0, np.max(np.abs(mid[k])))
        np.testing.assert_allclose(numeric, mid[k], atol=1e-5 * scale, err_msg=f"rate {k}")


def test_a_csv_route_stops_dwells_turns_on_the_spot_and_reverses():
    r = route_from_csv(DATA / "dock.csv")
    assert r.dwell == (0.0, 0.0, 5.0, 0.0) and r.direction == (1, 1, -1)
    assert r.end_pose == (11.0, -8.0, pytest.approx(math.pi / 2))  # facing out of the dock
    ((arrive, depart, x, y, heading),) = r.stops
    assert (x, y) == (11.0, -4.0) and heading == pytest.approx(math.atan2(-4.0, 3.0))
    # at rest: the arrival heading through the dwell, then a turn of 143.1 degrees timed by
    # the yaw limits (the smoothstep's peak rate 630/256 and acceleration, on a grid)
    turn = math.pi / 2 - math.atan2(-4.0, 3.0)
    u = np.linspace(0.0, 1.0, 200_001)
    h1 = 630.0 / 256.0
    h2 = np.max(np.abs(np.gradient(630.0 * u**4 * (1 - u) ** 4, u)))
    expected = max(turn * h1 / r.omega_max, math.sqrt(turn * h2 / r.alpha_max))
    assert depart - arrive == pytest.approx(5.0 + expected, rel=1e-6)
    during = np.linspace(arrive, depart, 2001)[1:-1]
    h = r.evaluate_heading(during)
    d = r.evaluate(during)
    assert np.all(d[:, 1:] == 0.0) and np.all(d[0, 0] == 11.0) and np.all(d[1, 0] == -4.0)
    assert np.all(h[0][during < arrive + 5.0] == heading)
    assert np.max(np.abs(h[1])) <= r.omega_max * (1 + 1e-6)
    assert np.max(np.abs(h[2])) <= r.alpha_max * (1 + 1e-6)


def test_the_compiled_table_is_the_scalar_path_to_the_bit(route):
    """evaluate() runs the compiled twin of the scalar path that derivatives() and
    heading() run as Python (a controller object at its own time); at times before, in
    and after the route, at the knots and between them, the two are equal to the bit."""
    knots = _knots(route)
    t = np.concatenate([[-1.0, 0.0], knots, np.linspace(0.0, route.end_time + 1.0, 997)])
    t = np.concatenate([t, knots[:-1] + 0.37 * np.diff(knots)])
    d, h = route.evaluate(t), route.evaluate_heading(t)
    for k, tk in enumerate(t.tolist()):
        xd, yd = route.derivatives(tk)
        assert (xd, yd) == (tuple(d[0, :, k]), tuple(d[1, :, k])), tk
        assert route.heading(tk) == tuple(h[:, k]), tk


def test_a_route_rerun_from_its_description_is_the_same_route():
    from agvsmc.sim import RunConfig

    r = route_from_csv(DATA / "dock.csv")
    again = RunConfig.from_dict({"reference": r.describe()}).reference
    t = np.linspace(-1.0, r.end_time + 1.0, 3001)
    assert np.array_equal(again.evaluate(t), r.evaluate(t))
    assert np.array_equal(again.evaluate_heading(t), r.evaluate_heading(t))


@pytest.mark.parametrize(
    "text,message",
    [
        (
            "x,y,direction\n0,0,backwards\n1,0,\n",
            "line 2, column direction: must be forward or reverse, got 'backwards'",
        ),
        (
            "x,y,dwell\n0,0,\n1,0,-1\n2,0,\n",
            "line 3, column dwell: must be in [0, 1e+06] s, got '-1'",
        ),
        (
            "x,y,dwell\n0,0,\n1,0,nan\n2,0,\n",
            "line 3, column dwell: must be in [0, 1e+06] s, got 'nan'",
        ),
        ("x,y,dwell\n0,0,\n1,0,soon\n2,0,\n", "line 3, column dwell: not a number: 'soon'"),
        (
            "x,y,dwell\n0,0,\n1,0,3\n",
            "line 3, column dwell: the last waypoint ends the route at "
            "rest (the run's duration sets how long it holds), so its dwell must be 0 or empty, got 3",
        ),
        ("x,y,dwell,dwell\n0,0,,\n1,0,,\n", "line 1: column 'dwell' appears twice"),
        (
            "x,y,dwel\n0,0,\n1,0,5\n2,0,\n",
            "line 1: unknown column 'dwel'; the columns are x, y, v_max, dwell, direction",
        ),
        (
            "x;y\n0;0\n1;0\n",
            "line 1: missing column 'x' (the header must name x and y; the "
            "columns must be separated by commas, not ';')",
        ),
    ],
)
def test_bad_dwell_and_direction_cells_are_named(tmp_path, text, message):
    f = tmp_path / "r.csv"
    f.write_text(text)
    with pytest.raises(WaypointError) as exc:
        route_from_csv(f)
    assert str(exc.value) == f"{f}: {message}"


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"dwell": [0, 1]}, "waypoints: dwell needs one value per waypoint (3), got 2"),
        (
            {"dwell": [0, 1, 2]},
            "waypoints: dwell of the last waypoint must be 0 (the route ends "
            "there at rest; the run's duration sets how long it holds), got 2",
        ),
        ({"dwell": [0, -1, 0]}, "dwell of waypoint 2 must be in [0, 1e+06] s, got -1"),
        ({"dwell": math.inf}, "dwell must be in [0, 1e+06] s, got inf"),
        ({"direction": "up"}, "direction must be 'forward' or 'reverse', got 'up'"),
        ({"direction": ["forward"]}, "waypoints: direction needs one value per segment (2), got 1"),
        (
            {"direction": None},
            "direction must be 'forward', 'reverse' or one of them per segment, got None",
        ),
        (
            {"direction": b"reverse"},
            "direction must be 'forward', 'reverse' or one of them per segment, got b'reverse'",
        ),
        ({"omega_max": 0.0}, "omega_max must be positive and finite, got 0"),
        ({"alpha_max": 1e9}, "alpha_max must be in [0.001, 10000], got 1e+09"),
    ],
)
def test_bad_stops_are_named(kwargs, message):
    with pytest.raises(WaypointError) as exc:
        from_waypoints([(0, 0), (2, 0), (2, 3)], **kwargs)
    assert str(exc.value) == message


def test_a_direction_change_stops_and_a_stop_rounds_any_corner():
    """Forwards then straight back (a 180 degree reversal: no corner blend could round
    it, a stop does), and a U-turn with a dwell turning on the spot."""
    back = from_waypoints([(0, 0), (6, 0), (2, 0)], direction=["forward", "reverse"])
    ((arrive, depart, x, y, heading),) = back.stops
    assert (x, y, heading, depart - arrive) == (6.0, 0.0, 0.0, 0.0)  # no turn: it reverses
    assert back.end_pose == (2.0, 0.0, 0.0)
    u_turn = from_waypoints([(0, 0), (6, 0), (6, 1), (0, 1)], dwell=[0, 1, 1, 0])
    assert len(u_turn.stops) == 2 and u_turn.end_pose[2] == pytest.approx(math.pi)


def test_a_planned_reversal_is_not_a_singularity_and_a_time_must_be_finite():
    """A change of direction at a stop keeps the vehicle's heading: no singularity of
    Eq 15 to warn about (the velocity flips, the heading channel's direction with it);
    the same reversal by an expression (sin t) is one."""
    from agvsmc.paths import singular_times

    back = from_waypoints([(0, 0), (5, 0), (0, 0)], direction=["forward", "reverse"])
    for rate in (100.0, 1000.0):
        assert singular_times(back, np.arange(0.0, back.end_time, 1 / rate)).size == 0
    wobble = Trajectory.from_expressions("sin(t)", "0")
    assert singular_times(wobble, np.arange(0.0, 5.0, 0.01)).size > 0
    for t in (math.nan, math.inf):
        for method in (back.derivatives, back.heading):
            with pytest.raises(WaypointError, match="the time must be finite"):
                method(t)


def _sampled(path, n=20001):
    """Speed, centripetal acceleration, jerk and position on ``n`` times of the route."""
    t = np.linspace(0.0, path.end_time, n)
    d = [path.derivatives(x) for x in t]
    X = np.array([a for a, _ in d])
    Y = np.array([b for _, b in d])
    v = np.hypot(X[:, 1], Y[:, 1])
    kappa = np.abs(X[:, 1] * Y[:, 2] - Y[:, 1] * X[:, 2]) / np.maximum(v, 1e-12) ** 3
    return v, v**2 * kappa, np.hypot(X[:, 3], Y[:, 3]), kappa, X[:, 0]


@pytest.mark.parametrize(
    "turn, tolerance, v_max",
    [
        (30.0, 0.05, 1.0),
        (30.0, 0.5, 0.3),
        (90.0, 0.05, 1.0),
        (90.0, 0.5, 1.0),
        (150.0, 0.05, 0.3),
        (150.0, 0.5, 1.0),
    ],
)
def test_a_corner_is_driven_as_fast_as_its_limits_allow(turn, tolerance, v_max):
    """In a corner blend the speed is the largest that keeps v^2 kappa <= a_max, the jerk
    <= j_max and v <= v_max: none is exceeded (from above), and one of them is reached
    (from below: a plan slower than the limits fails)."""
    a = math.radians(turn)
    path = from_waypoints(
        [(0.0, 0.0), (10.0, 0.0), (10.0 + 8 * math.cos(a), 8 * math.sin(a))],
        v_max=v_max,
        a_max=0.5,
        j_max=1.0,
        corner_tolerance=tolerance,
    )
    v, lateral, jerk, kappa, _ = _sampled(path)
    corner = kappa > 1e-3
    ratios = (v[corner].max() / v_max, lateral[corner].max() / 0.5, jerk[corner].max() / 1.0)
    assert max(ratios) <= 1.0 + 1e-6
    assert max(ratios) >= 0.99, ratios


def test_collinear_segments_keep_each_their_own_speed_limit():
    """Entering a 0.3 m/s segment is done at 0.3 m/s at most, and each segment reaches its
    own limit (from below too)."""
    path = from_waypoints(
        [(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)], v_max=[1.0, 0.3], a_max=0.5, j_max=1.0
    )
    v, _, _, _, x = _sampled(path)
    first, second = x < 5.0, x >= 5.0
    assert v[second].max() <= 0.3 + 1e-9
    assert v[second].max() == pytest.approx(0.3, rel=1e-6)
    assert v[first].max() == pytest.approx(1.0, rel=1e-3)
    assert v[first].max() <= 1.0 + 1e-9
