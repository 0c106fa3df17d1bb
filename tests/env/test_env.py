"""uavsim.env: the PettingZoo ParallelEnv on the engine's own SimPy processes.

* PettingZoo's own API and seed tests, on the default scenario and on the two dynamic
  scenarios with a short schedule;
* the two paths are one simulator: the built-in Q-learning agent, driven from outside
  through the env with the run's mobility stream, reproduces ``uavsim run --mode 0``'s
  ``episodes.csv`` (and ``events.csv``, ``allocations.csv``) byte for byte;
* the env's rules: out-of-region actions are Stay, terminations on depletion and failure,
  truncation after ``steps`` slots, joiners and re-allocations in the observations.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pettingzoo.test import parallel_api_test, parallel_seed_test

from conftest import run_cli
from uavsim import ScenarioError
from uavsim.env import FIELDS, NO_TASK, RELAY, parallel_env
from uavsim.physics import rng
from uavsim.plugin.protocol import DOWN, STAY, UP, MobilitySpec
from uavsim_plugins.qlearning import QLearning

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
WILDFIRE = SCENARIOS / "dynamic-wildfire.toml"
RELAY_FAILURE = SCENARIOS / "dynamic-relay-failure.toml"
# The relay-failure scenario's events moved into a short schedule (3 episodes x 40 slots): the relay
# fails at slot 50 (episode 1) and is replaced at once, a random UAV fails at 65 and one joins at 70;
# the episode start at 80 re-allocates.
SHORT_EVENTS = [{"kind": "uav_failure", "time": 50, "uav": "relay"},
                {"kind": "uav_failure", "time": 65, "uav": "random"},
                {"kind": "uav_join", "time": 70, "cell": [13, 13], "energy": 4500.0}]
CASES = {
    "static": (None, {}),
    "wildfire": (WILDFIRE, {"dynamics.check_every": 20}),
    "relay-failure": (RELAY_FAILURE, {"events": SHORT_EVENTS}),
}
# The equivalence also with an observer of every slot (the engine's unfused path) and a plugin's column.
OBSERVED = ("slot_trace", "energy_used")


def toml_value(v) -> str:
    """A value of ``--set`` as TOML (inline tables for the events)."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return f'"{v}"' if isinstance(v, str) else repr(v)


@pytest.mark.parametrize("case", list(CASES))
def test_pettingzoo_api_and_seed_tests(case):
    scenario, sets = CASES[case]
    short = {"steps": 50} if scenario is None else {"steps": 40, "episodes": 3, "sets": sets}
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        parallel_api_test(parallel_env(scenario, **short), num_cycles=200)
        parallel_seed_test(lambda: parallel_env(scenario, **short))
    messages = {str(w.message) for w in seen}
    # After the relay failed for good (episode 1), it is no agent of the later episodes; PettingZoo
    # warns then that not every possible agent ended. Nothing else is warned about.
    allowed = {"No agents present but not all possible_agents are terminated or truncated"} \
        if case == "relay-failure" else set()
    assert messages <= allowed


def drive_with_q_learning(env) -> None:
    """Every run and episode of ``env``'s scenario, each UAV moved by the built-in Q-learning agent from outside.

    The agent gets what it gets inside the engine: its run's mobility stream, the regions after each
    (re-)allocation, the states before and after each slot, the rewards and which UAVs learn (``infos``).
    """
    s = env.scenario
    names, learning = env.possible_agents, s.learning
    for run in range(s.runs):
        streams = rng.LaneStreams(s.seed, [run], rng.MOBILITY)
        agent = None
        for e in range(s.episodes):
            env.reset()
            v = env.view
            if agent is None:
                spec = MobilitySpec(1, len(names), v.regions.shape, v.available.copy(), v.next_state.copy())
                agent = QLearning(spec, learning.alpha, learning.gamma, learning.epsilon,
                                  learning.epsilon_decay, learning.epsilon_min)
            agent.allocate(v.region.copy())
            agent.begin_episode(e, streams, s.steps)
            state = v.state.copy()
            actions = agent.act(0, state, v.alive).copy()
            for t in range(s.steps):
                # Every UAV column gets its action: the engine ignores those of UAVs that are not alive.
                _, rewards, _, _, infos = env.step(dict(zip(names, actions[0].tolist())))
                reward = np.array([[rewards.get(a, 0.0) for a in names]])
                learns = np.array([[infos.get(a, {}).get("learns", False) for a in names]])
                after = env.view.state.copy()
                # A re-allocation during the slot: the engine gave the agent its new regions before it learnt
                # (and nobody learns from that slot: learns is false).
                agent.allocate(env.view.region.copy())
                agent.learn(t, state, actions, reward, after, learns)
                if t + 1 < s.steps:
                    actions = agent.act(t + 1, after, env.view.alive).copy()
                state = after


@pytest.mark.slow
@pytest.mark.parametrize("case", [*CASES, "static-observed"])
def test_the_env_driven_by_q_learning_is_uavsim_run_mode_0(case, tmp_path):
    scenario, sets = CASES[case.removesuffix("-observed")]
    plugins = OBSERVED if case.endswith("-observed") else ()
    schedule = {"runs": 2, "episodes": 3, "steps": 40}
    env = parallel_env(scenario, mode=0, sets=sets, plugins=plugins, **schedule)
    drive_with_q_learning(env)
    res = env.results()
    args = [scenario] if scenario is not None else []
    for key, value in schedule.items():
        args += [f"--{key}", value]
    for key, value in sets.items():
        args += ["--set", f"{key}={toml_value(value)}"]
    for name in plugins:
        args += ["-p", name]
    r = run_cli("run", *args, "--mode", "0", "--out", tmp_path / "run", "--quiet")
    assert r.returncode == 0, r.stderr
    assert res.csv_text() == (tmp_path / "run" / "episodes.csv").read_text()
    for table in ("events", "allocations"):
        res.save_table(tmp_path / f"{table}.csv", table)
        assert (tmp_path / f"{table}.csv").read_bytes() == (tmp_path / "run" / f"{table}.csv").read_bytes()
    if plugins:
        assert res.columns[-1] == "energy_used"
    if case == "relay-failure":  # the dynamic world did happen: a relay replaced, a UAV joined
        assert "relay_replaced" in (tmp_path / "events.csv").read_text()
        assert len(res.rows) == 2 * 3 * 6


def test_an_action_that_leaves_the_region_is_stay():
    env = parallel_env(steps=20, uavs=2, grid=9, regions=9)  # 3x3 cells per region, the UAVs start at the centre
    obs, _ = env.reset(seed=3)
    a = env.agents[0]
    assert obs[a]["observation"][FIELDS.index("y")] == 1 and obs[a]["action_mask"].tolist() == [1, 1, 1, 1, 1]
    obs, rewards, *_ = env.step({a: UP})  # UP: y + 1
    assert obs[a]["observation"][FIELDS.index("y")] == 2 and obs[a]["action_mask"][UP] == 0
    cell = obs[a]["observation"][FIELDS.index("cell")]
    obs, rewards, _, _, infos = env.step({a: UP})  # leaves the region: taken as Stay
    assert obs[a]["observation"][FIELDS.index("cell")] == cell
    assert infos[a]["learns"] and rewards[a] == 0.0  # beta2: the reward of staying
    env.step({a: DOWN})
    env.step({a: STAY})
    assert env.results().rows == {}  # no episode has ended
    with pytest.raises(ValueError, match="uav_1: action 5 is outside Discrete"):
        env.step({a: STAY, "uav_1": 5})
    for _ in range(16):
        obs, _, term, trunc, _ = env.step({x: STAY for x in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    (row,) = [r for k, r in env.results().rows.items() if k[3] == 0]
    assert row[env.results().columns.index("moves")] == 2  # up, (up taken as Stay), down


def test_depleted_uavs_terminate_and_leave():
    env = parallel_env(steps=200, sets={"uav.energy_min": 30.0, "uav.energy_max": 60.0, "energy.flight_j": 0.0})
    obs, _ = env.reset(seed=2)
    space = env.observation_space(env.agents[0])
    ended, t = {}, 0
    while env.agents:
        live = list(env.agents)
        obs, rewards, term, trunc, infos = env.step({a: UP if t % 2 else DOWN for a in live})
        t += 1
        assert set(obs) == set(rewards) == set(term) == set(trunc) == set(infos) == set(live)
        for a in live:
            assert space.contains(obs[a])
            if term[a]:
                ended[a] = t
                assert obs[a]["observation"][FIELDS.index("energy")] < 1.0 + 0.5  # could not pay a move and a send
                assert a not in env.agents
    assert len(ended) == 5 and max(ended.values()) < 200  # every UAV ran out before the episode's end
    # The episode was played out to its end and recorded, as uavsim run records it.
    energy_end = env.results().column("energy_end")
    assert energy_end.shape == (1, 1, 5) and (energy_end < 1.5).all()


def test_failures_joiners_and_reallocations_in_the_observations():
    env = parallel_env(RELAY_FAILURE, steps=40, episodes=3, sets={"events": SHORT_EVENTS})
    assert env.possible_agents == [f"uav_{u}" for u in range(6)]  # the joiner is an agent from the start
    obs, _ = env.reset(seed=1)
    role, region = FIELDS.index("role"), FIELDS.index("region")
    joiner = obs["uav_5"]
    assert joiner["observation"][role] == NO_TASK and joiner["observation"][region] == -1
    assert joiner["action_mask"].tolist() == [0, 0, 0, 0, 1]  # not there yet: it can only stay
    relay = next(a for a in env.agents if obs[a]["observation"][role] == RELAY)
    for _ in range(40):
        env.step({a: STAY for a in env.agents})
    obs, _ = env.reset()
    before = {a: obs[a]["observation"][region] for a in env.agents}
    for t in range(11):  # slots 40 .. 50: the relay fails at the start of slot 50, after the slot's moves
        obs, _, term, _, _ = env.step({a: STAY for a in env.agents})
        assert term[relay] == (t == 10)
    assert relay not in env.agents
    new_relay = [a for a in env.agents if obs[a]["observation"][role] == RELAY]
    assert len(new_relay) == 1 and new_relay[0] != relay
    after = {a: obs[a]["observation"][region] for a in env.agents}
    assert any(after[a] != before[a] for a in after)  # re-allocated: the observations show the new regions
    assert [after[a] for a in sorted(after)] == [env.view.region[0, int(a[4:])] for a in sorted(after)]
    while env.agents:
        env.step({a: STAY for a in env.agents})
    obs, _ = env.reset()  # episode 2: the joiner (slot 70) was allocated at the episode's start (slot 80)
    assert "uav_5" in env.agents and obs["uav_5"]["observation"][region] >= 0
    assert relay not in env.agents  # failed for good


def test_reset_with_a_seed_starts_afresh_and_runs_follow_each_other():
    env = parallel_env(steps=5, episodes=2)
    first, _ = env.reset(seed=7)
    again, _ = env.reset(seed=7)
    assert all((first[a]["observation"] == again[a]["observation"]).all() for a in first)
    for _ in range(3):  # run 0: episodes 0 and 1; then run 1
        while env.agents:
            env.step({})
        env.reset()
    assert sorted({(k[1], k[2]) for k in env.results().rows}) == [(0, 0), (0, 1), (1, 0)]
    env.reset(seed=7)
    assert env.results().rows == {}


def test_bad_overrides_are_scenario_errors():
    with pytest.raises(ScenarioError, match="steps: must be > 0"):
        parallel_env(steps=0)
    with pytest.raises(ScenarioError, match="mode 9 is not defined"):
        parallel_env(mode=9)


@pytest.mark.slow
def test_bench_env_reports_the_env_the_vector_env_and_supersuit():
    import json

    r = run_cli("bench", "--env", "--quick", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert [row["uavs"] for row in d["env"]] == [5, 50]
    assert all(row["us_per_step"] > 0 and row["slots"] == 2000 for row in d["env"])
    # The vector env at 1, 16 and 64 runs, and SuperSuit's concatenation where it is installed, per agent-step.
    assert [(row["lanes"], row["uavs"]) for row in d["vector"]] == [(1, 5), (16, 5), (64, 5)]
    assert all(row["us_per_agent_step"] > 0 for row in d["vector"])
    # gymnasium.make_vec on the same lanes: the vector env with one sub-env per UAV, not SyncVectorEnv.
    assert [(row["lanes"], row["uavs"], row["class"]) for row in d["make_vec"]] == \
        [(1, 5, "AgentVectorEnv"), (16, 5, "AgentVectorEnv"), (64, 5, "AgentVectorEnv")]
    assert all(row["us_per_agent_step"] > 0 for row in d["make_vec"])
    try:
        import supersuit  # noqa: F401
        assert d["supersuit"]["envs"] == 4 and d["supersuit"]["us_per_agent_step"] > 0
    except ImportError:
        assert d["supersuit"] is None and "SuperSuit: not installed" in run_cli("bench", "--env", "--quick").stdout
    assert 0 < d["host_reference_s"] < 10


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31), plan=st.lists(st.lists(st.integers(0, 4), min_size=4, max_size=4), min_size=30,
                                                   max_size=30))
def test_what_the_steps_report_adds_up_to_the_episode_rows(seed, plan):
    """Any actions: observations in their spaces, energy never rising, and the rewards and rates the steps
    report sum to the episode's ``reward`` and ``throughput`` in ``results()``."""
    env = parallel_env(steps=30, uavs=4, grid=12, regions=4, sets={"uav.energy_min": 10.0, "uav.energy_max": 40.0,
                                                                      "energy.flight_j": 0.5})
    obs, _ = env.reset(seed=seed)
    reward = dict.fromkeys(env.possible_agents, 0.0)
    rate = dict.fromkeys(env.possible_agents, 0.0)
    energy = {a: obs[a]["observation"][FIELDS.index("energy")] for a in env.agents}
    term, trunc = {}, {}
    for row in plan:
        if not env.agents:  # every UAV died before the end: the episode was played out and recorded
            break
        obs, rewards, term, trunc, infos = env.step(dict(zip(env.possible_agents, row)))
        for a in obs:
            assert env.observation_space(a).contains(obs[a])
            assert obs[a]["observation"][FIELDS.index("energy")] <= energy[a]
            energy[a] = obs[a]["observation"][FIELDS.index("energy")]
            reward[a] += rewards[a]
            rate[a] += float(obs[a]["observation"][FIELDS.index("rate")])
    assert env.agents == [] and all(trunc[a] or term[a] for a in trunc)
    res = env.results()
    assert len(res.rows) == 4
    for u, a in enumerate(env.possible_agents):
        assert reward[a] == res.column("reward")[0, 0, u]
        # The observation's rate is float32; the episode's throughput sums float64 rates.
        assert rate[a] == pytest.approx(res.column("throughput")[0, 0, u], rel=1e-6)


def test_a_closed_env_refuses_reset_and_step_in_one_line():
    """``close()`` is final for every env: ``reset`` and ``step`` raise uavsim's UsageError, not an AttributeError on
    the freed run; a second ``close`` does nothing (Gymnasium's checker asks for that)."""
    from uavsim import UsageError
    from uavsim.env import black_death, single_env, vector_env

    par, single, vec = parallel_env(steps=5), single_env(steps=5), vector_env(num_envs=2, steps=5)
    dead = black_death(parallel_env(steps=5))
    calls = [(par, lambda: par.step({a: STAY for a in par.possible_agents}), lambda: par.reset(seed=1)),
             (single, lambda: single.step(STAY), lambda: single.reset(seed=1)),
             (vec, lambda: vec.step(np.full((2, vec.uavs), STAY)), lambda: vec.reset(seed=1)),
             (dead, lambda: dead.step({a: STAY for a in dead.possible_agents}), lambda: dead.reset(seed=1))]
    for env, step, reset in calls:
        reset()
        step()
        env.close()
        env.close()
        for call, name in ((step, "step"), (reset, "reset")):
            with pytest.raises(UsageError) as info:
                call()
            assert str(info.value) == f"{name}: the env is closed; make a new one", type(env).__name__


def test_the_vector_env_pickles_and_deep_copies_before_its_first_reset():
    """Python's own pickle and copy.deepcopy (not only cloudpickle): the copies run the same episodes; a running
    env is refused in one line (its SimPy processes are generators)."""
    import copy
    import pickle

    from uavsim import UsageError
    from uavsim.env import vector_env

    env = vector_env(num_envs=2, steps=20, episodes=2, observation="box", normalize=True)
    copies = [env, pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    assert copies[1].session is not env.session and copies[1].session.scenario == env.session.scenario
    trails = []
    for e in copies:
        g = np.random.default_rng(5)
        obs, _ = e.reset(seed=3)
        trail = [obs]
        for _ in range(25):  # past the first episode's end
            obs, rewards, *_ = e.step(g.integers(0, 5, (2, e.uavs)))
            trail += [obs, rewards]
        trails.append(trail)
    assert all(np.array_equal(a, b) for t in trails[1:] for a, b in zip(trails[0], t))
    assert copies[1].results().rows == env.results().rows
    for copier in (copy.deepcopy, pickle.dumps):
        with pytest.raises(UsageError, match=r"^a vector env copies \(pickle, copy.deepcopy\) only before its first "
                                             r"reset\(\): a running one holds SimPy processes"):
            copier(env)
    par = parallel_env(steps=5)
    twin = copy.deepcopy(par)
    assert all((twin.reset(seed=2)[0][a]["observation"] == par.reset(seed=2)[0][a]["observation"]).all()
               for a in par.agents)


def test_single_env_takes_a_uav_that_joins_later():
    """Every UAV of ``possible_agents`` can be the learner, a joiner included (uav_5 joins at slot 70)."""
    from uavsim import UsageError
    from uavsim.env import single_env

    env = single_env(RELAY_FAILURE, agent=5, steps=40, episodes=3, sets={"events": SHORT_EVENTS})
    assert env.agent == "uav_5"
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert env.step(STAY)[0] is not None
    with pytest.raises(UsageError) as info:
        single_env(RELAY_FAILURE, agent=6, steps=40, episodes=3, sets={"events": SHORT_EVENTS})
    assert str(info.value) == "single_env: agent must be 0..5, got 6"
