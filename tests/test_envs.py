"""The Gymnasium environments (agvsmc.envs): the API contract (gymnasium's checker), the
observation, reward and termination as documented, seeding, the SMC as a policy against
agvsmc.simulate, and the compiled vector environment against the single one.

The compiled kernel is built once (module fixture ``compiled``) and shared by every test
of the vector environment: all of them use the SMC base controller and the same array
types, so there is exactly one numba compilation (about 10 s in a fresh cache).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from agvsmc import ParameterError, Setpoint, Trajectory, VehicleParams, make_controller, simulate
from agvsmc.envs import ENV_ID, STATUS_NAMES, AGVTrackingEnv, AGVTrackingVectorEnv
from agvsmc.plant.frames import wrap_angle
from agvsmc.sim.loop import SERIES

TOL = 1e-12
COLUMNS = [SERIES.index(n) for n in ("x", "y", "theta", "v", "omega", "u_left", "u_right")]


@pytest.fixture(scope="module")
def compiled():
    """The compiled vector kernel, built (or loaded from the cache) once for the module."""
    env = AGVTrackingVectorEnv(2, "sine", residual=True, episode_duration=0.05)
    env.reset(seed=0)
    env.step(np.zeros((2, 2)))
    return env


def run_episode(env, policy, seed):
    """Observations, rewards, flags, infos of one whole episode."""
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "rewards": [], "terminated": [], "truncated": [], "infos": [info]}
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        out["obs"].append(obs)
        out["rewards"].append(reward)
        out["terminated"].append(terminated)
        out["truncated"].append(truncated)
        out["infos"].append(info)
        if terminated or truncated:
            return out


def against_simulate(episode, reference, controller, duration):
    """Largest difference of the episode's states and voltages from agvsmc.simulate of
    the same case (pose, rate 100 Hz, duration)."""
    infos = episode["infos"]
    x0 = tuple(float(v) for v in infos[0]["state"][:3])
    res = simulate(reference, controller=controller, rate_hz=100.0, duration=duration, x0=x0)
    ref = res.data[0][:, COLUMNS]
    st = np.array([i["state"] for i in infos])
    mine = np.c_[st[:, 0], st[:, 1], wrap_angle(st[:, 2]), st[:, 3], st[:, 5]]
    u = np.array([i["voltages"] for i in infos[1:]])
    assert len(st) == len(ref)
    return max(np.abs(mine - ref[:, :5]).max(), np.abs(u - ref[:-1, 5:]).max())


# ----------------------------------------------------------------------------------------
# the package and the registration


def test_package_imports_without_gymnasium():
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"
        "import agvsmc, agvsmc.cli, agvsmc.sim, agvsmc.report\n"
        "try:\n"
        "    import agvsmc.envs\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == "agvsmc.envs needs gymnasium: pip install agvsmc[gym]\n"


def test_registered_with_gymnasium(compiled):
    env = gym.make(ENV_ID, episode_duration=1.0)
    assert isinstance(env.unwrapped, AGVTrackingEnv)
    assert env.unwrapped.max_steps == 100
    venv = gym.make_vec(ENV_ID, num_envs=3, episode_duration=1.0)
    assert isinstance(venv, AGVTrackingVectorEnv) and venv.num_envs == 3
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (3, 15) and obs in venv.observation_space


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"reference": "l-turn", "residual": True, "randomize_vehicle": 0.2, "preview": ()},
        {
            "reference": Trajectory.from_expressions("2*t", "0.5*t"),
            "residual": True,
            "controller": "kanayama",
            "rate_hz": 50.0,
        },
    ],
    ids=["voltages", "residual-route-randomized", "custom-path-kanayama"],
)
@pytest.mark.filterwarnings("ignore:.*recommend using a symmetric and normalized space")
def test_passes_the_gymnasium_checker(kwargs):
    # (the action is in volts, +-u_max, as a drive takes it; gymnasium's checker only
    # recommends [-1, 1] for learning algorithms)
    # through make, so that the checker also builds the "ansi" render mode from the spec
    check_env(gym.make(ENV_ID, **kwargs).unwrapped)


# ----------------------------------------------------------------------------------------
# the observation, reward, termination and truncation


def test_observation_layout():
    env = AGVTrackingEnv("sine", start_spread=(0.0, 0.0), preview=(0.5, 2.0))
    assert env.observation_names == (
        "e_along",
        "e_lateral",
        "e_theta",
        "v",
        "omega",
        "dv_dt",
        "domega_dt",
        "v_ref",
        "omega_ref",
        "preview0_along",
        "preview0_lateral",
        "preview1_along",
        "preview1_lateral",
    )
    obs, info = env.reset(seed=0)
    # at rest at the reference's pose: (0, 0) heading pi/4, speed sqrt(2) m/s
    assert np.allclose(info["state"], [0.0, 0.0, math.pi / 4, 0, 0, 0, 0], atol=1e-15)
    assert np.allclose(obs[:9], [0, 0, 0, 0, 0, 0, 0, math.sqrt(2), 0.0], atol=1e-15)
    for j, tau in enumerate((0.5, 2.0)):  # the reference (tau, sin tau) in the vehicle frame
        c = s = math.sqrt(0.5)
        X, Y = tau, math.sin(tau)
        assert obs[9 + 2 * j] == pytest.approx(c * X + s * Y, abs=1e-14)
        assert obs[10 + 2 * j] == pytest.approx(c * Y - s * X, abs=1e-14)
    res = AGVTrackingEnv("sine", residual=True, preview=())
    assert res.observation_names[-2:] == ("base_left", "base_right")
    obs, _ = res.reset(seed=0)
    assert obs.shape == (11,) and np.all(np.abs(obs[-2:]) <= 1.0)
    # one step of full voltage: the reward is the documented formula at the new sample
    obs, reward, *_, info = env.step(np.array([24.0, 12.0]))
    e2 = obs[0] ** 2 + obs[1] ** 2
    expected = -0.01 * (1.0 * e2 + 0.1 * obs[2] ** 2 + 0.01 * (1.0 + 0.25))
    assert reward == pytest.approx(expected, rel=1e-14)
    assert np.array_equal(info["voltages"], [24.0, 12.0]) and info["t"] == 0.01


def test_lost_tracking_terminates():
    env = AGVTrackingEnv("circle", max_error=0.5, start_spread=(0.0, 0.0))
    obs, _ = env.reset(seed=0)
    k = 0
    while True:  # full voltage straight ahead: the vehicle leaves the circle
        obs, reward, terminated, truncated, info = env.step(np.array([24.0, 24.0]))
        k += 1
        if terminated:
            break
        assert info["status"] == "ok" and math.hypot(obs[0], obs[1]) <= 0.5
    assert k < env.max_steps and not truncated
    assert info["status"] == STATUS_NAMES[1] == "lost tracking"
    assert math.hypot(obs[0], obs[1]) > 0.5
    # the rest of the episode at max_error is charged
    assert reward < -0.01 * 0.25 * (env.max_steps - k)
    with pytest.raises(RuntimeError, match=r"^AGVTrackingEnv: the episode has ended"):
        env.step(np.zeros(2))


def test_truncated_at_the_end_of_the_episode():
    env = AGVTrackingEnv("sine", residual=True, episode_duration=0.5)
    assert env.max_steps == 50
    ep = run_episode(env, lambda obs, info: np.zeros(2), seed=3)
    assert len(ep["rewards"]) == 50 and ep["truncated"][-1] and not any(ep["truncated"][:-1])
    assert not any(ep["terminated"]) and ep["infos"][-1]["t"] == pytest.approx(0.5)
    route = AGVTrackingEnv("l-turn")  # a route ends with its path
    assert route.max_steps == round(route.reference.end_time * 100)


# ----------------------------------------------------------------------------------------
# seeding


def test_same_seed_same_episode():
    def episode(seed):
        env = AGVTrackingEnv("lane-change", randomize_vehicle=0.3, episode_duration=1.0)
        rng = np.random.default_rng(7)
        return run_episode(env, lambda obs, info: rng.uniform(-12.0, 12.0, 2), seed)

    a, b, c = episode(11), episode(11), episode(12)
    for key in ("obs", "rewards", "terminated", "truncated"):
        assert np.array_equal(np.array(a[key]), np.array(b[key]))
    assert all(np.array_equal(x["state"], y["state"]) for x, y in zip(a["infos"], b["infos"]))
    assert not np.array_equal(a["obs"][0], c["obs"][0])
    assert not np.array_equal(a["infos"][0]["vehicle"], c["infos"][0]["vehicle"])
    drawn = a["infos"][0]["vehicle"] / np.array(VehicleParams().physical)
    assert np.all(np.abs(drawn - 1.0) <= 0.3) and np.ptp(drawn) > 0.05


# ----------------------------------------------------------------------------------------
# a controller as the policy, or as the base of a residual: agvsmc.simulate


@pytest.mark.parametrize(
    "reference,controller",
    [
        ("sine", "discrete"),
        ("l-turn", "discrete"),
        ("sine", "continuous"),
        ("lane-change", "kanayama"),
    ],
)
def test_residual_with_zero_action_is_simulate(reference, controller):
    env = AGVTrackingEnv(
        reference,
        residual=True,
        controller=controller,
        episode_duration=8.0,
        start_spread=(0.3, 0.3),
    )
    ep = run_episode(env, lambda obs, info: np.zeros(2), seed=5)
    assert ep["truncated"][-1] and not any(ep["terminated"])
    assert against_simulate(ep, env.reference, controller, 8.0) <= TOL


def test_the_smc_as_policy_is_simulate():
    env = AGVTrackingEnv("sine", episode_duration=8.0, start_spread=(0.3, 0.3))
    smc = make_controller("discrete", env.reference, rate_hz=100.0)

    def policy(obs, info):
        return np.array(smc.step(info["t"], info["state"]))

    smc.reset()
    ep = run_episode(env, policy, seed=5)
    assert against_simulate(ep, env.reference, "discrete", 8.0) == 0.0  # bit for bit


# ----------------------------------------------------------------------------------------
# invalid input


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (
            {"reference": "nowhere"},
            "unknown trajectory 'nowhere'; choose from line, sine, "
            "function, circle, figure-eight, l-turn, lane-change, warehouse-loop",
        ),
        (
            {"reference": 3.0},
            "reference must be a path with a derivatives(t) method or a Setpoint, got 3.0",
        ),
        (
            {"reference": Setpoint()},
            "reference must be a path, not a Setpoint (the environment tracks positions)",
        ),
        ({"rate_hz": 5.0}, "rate_hz must be in [10, 100000], got 5"),
        ({"episode_duration": -1.0}, "episode_duration must be > 0, got -1"),
        (
            {"episode_duration": 0.001},
            "episode_duration must cover at least one sample period (0.01 s), got 0.001",
        ),
        (
            {"episode_duration": 20_000.0},
            "episode_duration * rate_hz must be at most 1e+06 samples, got 2e+06",
        ),
        ({"residual": 1}, "residual must be True or False, got 1"),
        ({"controller": "pid"}, "unknown controller 'pid'; choose from "),
        (
            {"controller_options": 3},
            "controller_options must be a mapping of the controller's options, got 3",
        ),
        ({"vehicle": "big"}, "vehicle must be a VehicleParams, got 'big'"),
        ({"randomize_vehicle": 0.6}, "randomize_vehicle must be in [0, 0.5], got 0.6"),
        (
            {"randomize_vehicle": 0.5, "vehicle": VehicleParams(r=1.5e-3)},
            "randomize_vehicle: 0.5 can draw r = 0.00075, which must be in [0.001, 10]",
        ),
        (
            {"start_spread": 0.5},
            "start_spread must be (position m, heading rad): two numbers >= 0, got 0.5",
        ),
        ({"start_spread": (0.5, -1.0)}, "start_spread[1] must be in [0, 1000], got -1"),
        ({"preview": (0.5, -0.1)}, "preview[1] must be in [0, 3600], got -0.1"),
        ({"preview": tuple(range(17))}, "preview must have at most 16 times, got 17"),
        ({"max_error": 0.0}, "max_error must be > 0, got 0"),
        (
            {"reward_weights": (1.0, 0.1)},
            "reward_weights must be (position 1/m^2, heading "
            "1/rad^2, voltage) weights: three numbers >= 0, got (1.0, 0.1)",
        ),
        ({"reward_weights": (1.0, 0.1, -1.0)}, "reward_weights[2] must be in [0, 1e+06], got -1"),
        (
            {"reward_weights": (1e308, 0.1, 1.0)},
            "reward_weights[0] must be in [0, 1e+06], got 1e+308",
        ),
        ({"start_spread": (1e300, 0.1)}, "start_spread[0] must be in [0, 1000], got 1e+300"),
        (
            {"controller_options": {"foo": 1}},
            "controller_options: SMCController.__init__() got an unexpected keyword argument 'foo'",
        ),
        ({"render_mode": "human"}, "render_mode must be None or 'ansi', got 'human'"),
    ],
)
def test_invalid_arguments(kwargs, message):
    with pytest.raises(ParameterError, match="^" + re.escape(message)):
        AGVTrackingEnv(**kwargs)


@pytest.mark.parametrize("seed", [2**63, 2**64, 10**30, np.uint64(2**64 - 1)])
def test_the_single_and_the_vector_env_take_the_same_seeds(seed):
    # gymnasium's convention: any integer >= 0 (the vector env wanted seeds below 2**63)
    env = AGVTrackingEnv(episode_duration=0.1, randomize_vehicle=0.1)
    venv = AGVTrackingVectorEnv(2, episode_duration=0.1, randomize_vehicle=0.1, compiled=False)
    obs, _ = venv.reset(seed=seed)
    assert np.array_equal(obs[0], env.reset(seed=seed)[0])
    assert np.array_equal(obs[1], env.reset(seed=int(seed) + 1)[0])
    obs, _ = venv.reset(seed=[int(seed) + 1, None])
    assert np.array_equal(obs[0], env.reset(seed=int(seed) + 1)[0])


@pytest.mark.parametrize(
    "seed,single,vector",
    [
        (-1, "seed must be >= 0, got -1", "seed must be >= 0, got -1"),
        (
            True,
            "seed must be an integer, got True",
            "seed must be an integer >= 0, a sequence of them (or None) or None, got True",
        ),
        (
            "1",
            "seed must be an integer, got '1'",
            "seed must be an integer >= 0, a sequence of them (or None) or None, got '1'",
        ),
        (
            1.0,
            "seed must be an integer, got 1.0",
            "seed must be an integer >= 0, a sequence of them (or None) or None, got 1.0",
        ),
    ],
)
def test_the_single_and_the_vector_env_refuse_the_same_seeds(seed, single, vector):
    env = AGVTrackingEnv(episode_duration=0.1)
    venv = AGVTrackingVectorEnv(2, episode_duration=0.1, compiled=False)
    with pytest.raises(ParameterError) as exc:
        env.reset(seed=seed)
    assert str(exc.value) == single
    with pytest.raises(ParameterError) as exc:
        venv.reset(seed=seed)
    assert str(exc.value) == vector
    with pytest.raises(ParameterError) as exc:
        venv.reset(seed=[0, seed])
    assert str(exc.value) == single.replace("seed", "seed[1]", 1)


@pytest.mark.parametrize(
    "action,message",
    [
        (["1", "2"], "must be numbers of shape {shape}, got {action!r}"),
        ([True, False], "must be numbers of shape {shape}, got {action!r}"),
        (np.array(["1.5", "2"]), "must be numbers of shape {shape}, got {action!r}"),
        ([10**400, 0], "must be finite"),
        ([0, -(2**1100)], "must be finite"),
        (None, "must be numbers of shape {shape}, got None"),
    ],
)
def test_an_action_that_is_not_two_real_numbers_is_named(action, message):
    env = AGVTrackingEnv(episode_duration=0.1)
    env.reset(seed=0)
    with pytest.raises(ParameterError) as exc:
        env.step(action)
    assert str(exc.value) == "action " + message.format(shape=(2,), action=action)
    venv = AGVTrackingVectorEnv(1, episode_duration=0.1, compiled=False)
    venv.reset(seed=0)
    actions = None if action is None else [action]
    with pytest.raises(ParameterError) as exc:
        venv.step(actions)
    assert str(exc.value) == "actions " + message.format(shape=(1, 2), action=actions)
    # integers (of any size within the float range) and numpy floats are numbers
    obs = env.step([2**64, np.float32(1.0)])[0]
    again = AGVTrackingEnv(episode_duration=0.1)
    again.reset(seed=0)
    assert np.array_equal(obs, again.step([float(2**64), 1.0])[0])


def test_invalid_actions_and_calls():
    env = AGVTrackingEnv(episode_duration=0.1)
    with pytest.raises(RuntimeError, match=r"^AGVTrackingEnv: call reset\(\) before step"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    for action, message in (
        (np.zeros(3), "action must have shape (2,), got (3,)"),
        ([0.0, math.nan], "action must be finite"),
        ("go", "action must be numbers of shape (2,), got 'go'"),
        (np.array([1j, 0.0]), "action must be real numbers, got a complex array"),
    ):
        with pytest.raises(ParameterError, match="^" + re.escape(message) + "$"):
            env.step(action)
    with pytest.raises(ParameterError, match=r"^options: AGVTrackingEnv takes none"):
        env.reset(options={"x0": (0, 0, 0)})
    with pytest.raises(ParameterError, match=r"^options must be a dict or None, got 3$"):
        env.reset(options=3)
    with pytest.raises(ParameterError, match=r"^num_envs: 1000000 sub-environments need "):
        AGVTrackingVectorEnv(1_000_000, randomize_vehicle=0.1, rate_hz=10.0)
    venv = AGVTrackingVectorEnv(2, episode_duration=0.1, compiled=False)
    with pytest.raises(RuntimeError, match=r"^AGVTrackingVectorEnv: call reset\(\)"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ParameterError, match=r"^actions must have shape \(2, 2\), got \(2,\)$"):
        venv.step(np.zeros(2))
    with pytest.raises(ParameterError, match=r"^num_envs must be in \[1, 1e\+06\], got 0$"):
        AGVTrackingVectorEnv(0)
    with pytest.raises(ParameterError, match=r"^options\['reset_mask'\] must be a boolean"):
        venv.reset(options={"reset_mask": np.ones(3, dtype=bool)})
    with pytest.raises(
        ParameterError,
        match=r"^seed: a sequence of seeds must have "
        r"num_envs = 2 entries, got 3$",
    ):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ParameterError, match=r"^seed\[1\] must be an integer, got 2.5$"):
        venv.reset(seed=[1, 2.5])


# ----------------------------------------------------------------------------------------
# the vector environment


def vector_vs_single(kwargs, n_envs, steps, seed, action_scale):
    """Step a vector env and ``n_envs`` single envs (seeds ``seed + i``, next-step
    autoreset emulated) with the same actions; the largest difference of anything."""
    venv = AGVTrackingVectorEnv(n_envs, **kwargs)
    singles = [AGVTrackingEnv(**kwargs) for _ in range(n_envs)]
    obs, _ = venv.reset(seed=seed)
    worst = 0.0
    first = [e.reset(seed=seed + i) for i, e in enumerate(singles)]
    worst = max(worst, np.abs(obs - np.array([o for o, _ in first])).max())
    vehicles = [info["vehicle"] for _, info in first]
    done = [False] * n_envs
    rng = np.random.default_rng(seed)
    counts = {"terminated": 0, "truncated": 0, "resets": 0}
    for _ in range(steps):
        actions = rng.uniform(-action_scale, action_scale, (n_envs, 2))
        obs, rewards, terms, truncs, _ = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: reset, reward 0, flags False
                o, info = env.reset()
                r, te, tr = 0.0, False, False
                vehicles[i] = info["vehicle"]
                counts["resets"] += 1
                assert np.array_equal(venv.voltages[i], [0.0, 0.0])
            else:
                o, r, te, tr, info = env.step(actions[i])
                assert np.abs(venv.voltages[i] - info["voltages"]).max() <= TOL
            done[i] = te or tr
            counts["terminated"] += te
            counts["truncated"] += tr
            assert (terms[i], truncs[i]) == (te, tr)
            worst = max(
                worst,
                np.abs(obs[i] - o).max(),
                abs(rewards[i] - r),
                np.abs(venv.states[i] - np.array(env.state)).max(),
            )
            assert np.array_equal(venv.vehicles[i], vehicles[i])
    return worst, counts


@pytest.mark.parametrize("residual", [False, True])
def test_vector_env_is_single_envs(compiled, residual):
    kwargs = dict(
        reference="sine",
        residual=residual,
        randomize_vehicle=0.2,
        episode_duration=0.4,
        max_error=0.45,
        start_spread=(0.4, 0.5),
    )
    worst, counts = vector_vs_single(
        kwargs, 3, 110, seed=21, action_scale=14.4 if residual else 24.0
    )
    assert worst <= TOL
    # the run covers lost tracking, the end of episodes and the resets after both
    assert counts["terminated"] >= 1 and counts["truncated"] >= 1 and counts["resets"] >= 4


def test_vector_env_is_gymnasium_sync_vector_env(compiled):
    kwargs = dict(
        reference="l-turn",
        residual=True,
        randomize_vehicle=0.1,
        episode_duration=0.2,
        max_error=0.3,
    )
    mine = gym.make_vec(ENV_ID, num_envs=3, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync", **kwargs)
    assert isinstance(mine, AGVTrackingVectorEnv) and not isinstance(sync, AGVTrackingVectorEnv)
    assert np.array_equal(mine.reset(seed=4)[0], sync.reset(seed=4)[0])
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(50):
        actions = rng.uniform(-12.0, 12.0, (3, 2))
        a, b = mine.step(actions), sync.step(actions)
        for x, y in zip(a[:4], b[:4]):
            assert np.abs(x.astype(float) - y.astype(float)).max() <= TOL
        ended += int(np.sum(a[2] | a[3]))
    assert ended >= 6


def test_vector_compiled_is_python(compiled):
    kwargs = dict(reference="l-turn", residual=True, randomize_vehicle=0.1, episode_duration=0.3)
    a = AGVTrackingVectorEnv(4, **kwargs)
    b = AGVTrackingVectorEnv(4, compiled=False, **kwargs)
    oa, _ = a.reset(seed=[3, 1, 4, 1])
    ob, _ = b.reset(seed=[3, 1, 4, 1])
    assert np.array_equal(oa[1], oa[3]) and not np.array_equal(oa[0], oa[1])
    rng = np.random.default_rng(0)
    worst = np.abs(oa - ob).max()
    for _ in range(40):
        actions = rng.uniform(-7.2, 7.2, (4, 2))
        ra, rb = a.step(actions), b.step(actions)
        for x, y in zip(ra[:4], rb[:4]):
            worst = max(worst, np.abs(x.astype(float) - y.astype(float)).max())
        worst = max(worst, np.abs(a.states - b.states).max())
    assert worst <= TOL


def test_vector_seeding_autoreset_and_masks(compiled):
    kwargs = dict(reference="sine", residual=True, episode_duration=0.05)
    a, b = AGVTrackingVectorEnv(5, **kwargs), AGVTrackingVectorEnv(5, **kwargs)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    assert np.array_equal(oa, ob) and len({tuple(o) for o in oa}) == 5
    assert not np.array_equal(oa, AGVTrackingVectorEnv(5, **kwargs).reset(seed=10)[0])
    for k in range(5):
        o, r, te, tr, infos = a.step(np.zeros((5, 2)))
        assert infos == {} and np.all(tr == (k == 4)) and not te.any()
    # next step: every sub-environment starts again (action ignored, reward 0)
    o, r, te, tr, _ = a.step(np.ones((5, 2)))
    assert np.all(r == 0.0) and not te.any() and not tr.any()
    assert np.all(a.times == 0.0) and np.all(a.states[:, 3:] == 0.0)
    # its second episode is the second reset of each seeded stream
    single = AGVTrackingEnv(**kwargs)
    single.reset(seed=9 + 2)
    assert np.array_equal(o[2], single.reset()[0])
    # a masked reset leaves the others alone
    a.step(np.zeros((5, 2)))
    before = a.states
    mask = np.array([True, False, False, True, False])
    o2, _ = a.reset(options={"reset_mask": mask})
    assert np.array_equal(a.states[~mask], before[~mask])
    assert np.all(a.times[mask] == 0.0) and np.all(a.times[~mask] == 0.01)


def test_an_episode_duration_that_overflows_is_a_parameter_error():
    """Issue 21, item 14: 1e308 s at the default rate is inf samples."""
    from agvsmc.errors import ParameterError

    with pytest.raises(ParameterError) as info:
        AGVTrackingEnv(episode_duration=1e308)
    assert str(info.value) == ("episode_duration * rate_hz must be at most 1e+06 samples, got inf")
